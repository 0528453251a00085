"""Drivers shared by the tests: the project root, input sequences, one FMU or one plain
model stepped with them."""

from __future__ import annotations

import random
from pathlib import Path

from maglev_cosim.cosim.fmu import Fmu
from maglev_cosim.ems.closed_loop import MODELS
from maglev_cosim.ems.system import INTERFACES

ROOT = Path(__file__).resolve().parents[1]


def input_sequence(block: str, n: int, seed: int) -> list[dict[str, float]]:
    """Plausible, varied inputs for `block`, one dict per step."""
    rnd = random.Random(seed)
    seq = []
    for _ in range(n):
        if block == "Plant":
            u = {f"v[{k}]": rnd.uniform(0.0, 80.0) for k in range(1, 5)}
            u.update({"F_ext": rnd.uniform(-50, 50), "T_alpha": rnd.uniform(-5, 5),
                      "T_beta": rnd.uniform(-5, 5)})
            u.update({f"rail[{k}]": rnd.uniform(-1e-5, 1e-5) for k in range(1, 5)})
        elif block == "Controller":
            u = {f"gap[{k}]": 6e-3 + rnd.uniform(-1e-4, 1e-4) for k in range(1, 5)}
            u.update({"z_cmd": 5e-3, "alpha_cmd": rnd.uniform(-1e-4, 1e-4), "beta_cmd": 0.0})
        else:
            u = {f"i_ref[{k}]": rnd.uniform(0, 15) for k in range(1, 5)}
            u.update({f"i[{k}]": rnd.uniform(0, 15) for k in range(1, 5)})
        seq.append(u)
    return seq


def bits(values):
    """An FMU's values as compared bit for bit: each Real as its hex form, Integers as is."""
    return [float(x).hex() if isinstance(x, float) else x for x in values]


def run_fmu(path, block, seq, dt, start_values, names=None, t0=0.0):
    """Drive an FMU with one input dict per step; the listed outputs (default all) after
    each step."""
    fmu = Fmu(path)
    inst = fmu.instantiate(block.lower())
    names = names or [v.name for v in INTERFACES[block].outputs]
    try:
        inst.setup(start_time=t0, start_values=start_values, inputs=seq[0])
        out = []
        for k, u in enumerate(seq):
            inst.set(u)
            inst.step(t0 + k * dt, dt)
            out.append(inst.get(names))
    finally:
        inst.free()
    return out


def run_module(block, seq, dt, start_values, model_class=None):
    """The plain model driven like `run_fmu` (outputs by name, in declared order, with
    the FMU's step counter)."""
    model = (model_class or MODELS[block])(start_values)
    itf = model.interface
    names = [v.name for v in itf.inputs]
    for name, value in seq[0].items():
        model.u[names.index(name)] = value
    model.reset()
    out = []
    steps = [v.name for v in itf.outputs].index("steps")
    for k, u in enumerate(seq):
        for name, value in u.items():
            model.u[names.index(name)] = value
        model.step(k * dt, dt)
        y = list(model.outputs())
        y[steps] = k + 1  # the FMU's step counter
        out.append(y)
    return out
