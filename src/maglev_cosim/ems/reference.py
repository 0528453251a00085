"""Reference results of the three blocks (the Reference-FMUs convention).

Each block has one short experiment with stated inputs, run on the plain model and
written to ``fmus/<block>/<Block>_ref.csv``: `time`, the inputs, then every output
but the FMU's step counter.  An input column holds from its row's time until the
next row (the experiment changes inputs only at output instants), so the file says
everything needed to rerun it.  The FMUs ship it in ``documentation/``, and a test
runs each FMU with those inputs and compares it with a tolerance band.

  python build_fmus.py --write-references     # regenerate after a model change
"""

from __future__ import annotations

import csv
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from .closed_loop import MODELS
from .system import BLOCKS, INTERFACES

# the band a rerun must stay in: |x - x_ref| <= RTOL * max(|column|) + ATOL
RTOL, ATOL = 1e-9, 1e-15


@dataclass(frozen=True)
class Experiment:
    """`stop` seconds in steps of `step`, a row every `every` steps, inputs from `inputs(t)`
    (evaluated at the row times and held)."""

    description: str
    stop: float
    step: float
    every: int
    inputs: Callable[[float], dict[str, float]]
    parameters: dict[str, float]


def _plant_inputs(t: float) -> dict[str, float]:
    # energise the coils unevenly: lift-off, the catcher, then demagnetise: fall, landing
    on = t < 0.3
    volts = (27.0, 26.0, 26.0, 25.0) if on else (-150.0,) * 4
    return {f"v[{n}]": volts[n - 1] for n in range(1, 5)}


def _controller_inputs(t: float) -> dict[str, float]:
    gaps = (6.0e-3, 6.1e-3, 5.9e-3, 6.0e-3)  # 1 mm above the command, a little rolled
    u = {f"gap[{n}]": gaps[n - 1] for n in range(1, 5)}
    u.update({"z_cmd": 5e-3, "alpha_cmd": 1e-4 if t >= 0.02 else 0.0, "beta_cmd": 0.0})
    u.update({f"i[{n}]": 6.0 for n in range(1, 5)})  # coils that carry current: no fault
    return u


def _current_loop_inputs(t: float) -> dict[str, float]:
    k = math.floor(t / 1e-3 + 1e-9)  # a new measurement every millisecond
    refs = (5.0, 10.0, 15.0, 25.0)  # the last one beyond I_max: clipped
    u = {f"i_ref[{n}]": refs[n - 1] for n in range(1, 5)}
    u.update({f"i[{n}]": min(refs[n - 1], 20.0) * min(1.0, 0.05 * k) for n in range(1, 5)})
    return u


EXPERIMENTS: dict[str, Experiment] = {
    "Plant": Experiment(
        "Coils at 27/26/26/25 V from rest on the skids: lift-off, rise onto the catcher; at "
        "0.3 s -150 V on all coils: the currents decay, the vehicle falls back onto the skids",
        0.5, 5e-5, 20, _plant_inputs, {}),
    "Controller": Experiment(
        "Gaps held 1 mm above the 5 mm command, slightly rolled, measured currents 6 A; a "
        "roll command of 0.1 mrad at 0.02 s: prefilter, PID with anti-windup, allocation",
        0.05, 5e-5, 4, _controller_inputs, {}),
    "CurrentLoop": Experiment(
        "References 5/10/15/25 A, measured currents rising in 1 ms steps to the (clipped) "
        "references: proportional voltage, chopper limit, reference clip",
        0.025, 5e-5, 2, _current_loop_inputs, {}),
}


def run_plain(block: str) -> tuple[list[str], list[list[float]]]:
    """The experiment on the plain model: column names and rows."""
    exp, itf = EXPERIMENTS[block], INTERFACES[block]
    model = MODELS[block](exp.parameters)
    in_names = [v.name for v in itf.inputs]
    out_names = [v.name for v in itf.outputs if v.name != "steps"]
    out_slots = [k for k, v in enumerate(itf.outputs) if v.name != "steps"]
    n_steps = round(exp.stop / exp.step)
    rows = []
    held: dict[str, float] = {}
    for k in range(n_steps + 1):
        t = k * exp.step
        if k % exp.every == 0:
            held = {**{v.name: v.start for v in itf.inputs}, **exp.inputs(t)}
            for name, value in held.items():
                model.u[in_names.index(name)] = value
            if k == 0:
                model.reset()  # the initial outputs follow the initial inputs
            y = model.outputs()
            rows.append([t] + [held[n] for n in in_names] + [y[j] for j in out_slots])
        if k < n_steps:
            model.step(t, exp.step)
    return ["time"] + in_names + out_names, rows


def run_fmu(fmu_path: Path, block: str, header: list[str],
            rows: list[list[float]]) -> list[list[float]]:
    """The experiment of a reference file on an FMU, its inputs taken from the file."""
    from ..cosim.fmu import Fmu

    exp, itf = EXPERIMENTS[block], INTERFACES[block]
    n_in = len(itf.inputs)
    in_names, out_names = header[1:1 + n_in], header[1 + n_in:]
    inst = Fmu(fmu_path).instantiate(f"{block}_ref")
    got = []
    try:
        n_steps = round(exp.stop / exp.step)
        for k in range(n_steps + 1):
            t = k * exp.step
            if k % exp.every == 0:
                inputs = dict(zip(in_names, rows[k // exp.every][1:1 + n_in], strict=True))
                if k == 0:
                    inst.setup(start_values=exp.parameters, inputs=inputs)
                else:
                    inst.set(inputs)
                got.append([t] + list(inputs.values()) + inst.get(out_names))
            if k < n_steps:
                inst.step(t, exp.step)
    finally:
        inst.free()
    return got


def write(fmus_root: Path) -> list[Path]:
    """Write every block's <Block>_ref.csv; returns the paths."""
    out = []
    for name, block in BLOCKS.items():
        header, rows = run_plain(name)
        path = block.reference_csv(fmus_root)
        with path.open("w", newline="") as f:
            w = csv.writer(f)
            w.writerow(header)
            for r in rows:
                w.writerow([repr(float(x)) for x in r])
        out.append(path)
    return out


def read(path: Path) -> tuple[list[str], list[list[float]]]:
    with Path(path).open(newline="") as f:
        rows = list(csv.reader(f))
    return rows[0], [[float(x) for x in r] for r in rows[1:]]


def deviations(header: list[str], expected: list[list[float]],
               got: list[list[float]]) -> dict[str, float]:
    """Per column: how far `got` is outside the band around `expected` (<= 0 inside)."""
    out = {}
    for c, name in enumerate(header[1:], 1):
        scale = max(abs(r[c]) for r in expected)
        band = RTOL * scale + ATOL
        out[name] = max(abs(g[c] - e[c]) for g, e in zip(got, expected, strict=True)) - band
    return out
