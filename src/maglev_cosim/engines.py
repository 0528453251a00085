"""Run an SSP with one of the engines: the internal orchestrator, libcosim or ecos.

All three take the same arguments and return the same Result.  For libcosim and
ecos the effective system (overrides, step sizes, replacements applied) is written
to a temporary SSP folder, checked like the internal engine's, and run in a child
process (see third_party.py).
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import tempfile
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path

import numpy as np

from . import ssp
from .orchestrator import CosimError, Result, Simulation

ENGINES = ("internal", "libcosim", "ecos")


def run_engine(engine: str, ssp_path: str | Path, stop_time: float | None = None,
               record: Iterable[str] | None = None, output_interval: float | None = None,
               parameters: Mapping[str, float] | None = None,
               step_sizes: Mapping[str, float] | None = None, base_step: float | None = None,
               replace: Mapping[str, str | Path] | None = None, mode: str = "default",
               progress: Callable[[float, float], None] | None = None) -> Result:
    if engine not in ENGINES:
        raise CosimError(f"engine {engine!r} unknown (one of {', '.join(ENGINES)})")
    sim = Simulation(ssp_path, parameters=parameters, step_sizes=step_sizes,
                     base_step=base_step, replace=replace, mode=mode)
    if engine == "internal":
        return sim.run(stop_time, record=record, output_interval=output_interval,
                       progress=progress)
    return _run_external(engine, sim, ssp_path, stop_time, record, output_interval,
                         dict(parameters or {}), dict(step_sizes or {}), dict(replace or {}))


def _run_external(engine: str, sim: Simulation, ssp_path: str | Path, stop_time: float | None,
                  record: Iterable[str] | None, output_interval: float | None,
                  parameters: dict, step_sizes: dict, replace: dict) -> Result:
    system, base = sim.system, sim.base_step
    stop = stop_time if stop_time is not None else system.stop_time
    if stop is None or not stop > system.start_time:
        raise CosimError(f"stop time {stop!r} s must be after the start time")
    if system.start_time != 0.0:
        raise CosimError(f"{engine}: only systems starting at t = 0 are run")
    n_ticks = round(stop / base)
    every = 1 if output_interval is None else round(output_interval / base)
    names = list(record) if record is not None else [
        f"{c}.{v.name}" for c, comp in sim.comps.items()
        for v in comp.fmu.md.modelVariables if v.causality == "output"]
    pairs = []
    for key in names:
        comp, _, var = key.partition(".")
        if comp not in sim.comps or var not in sim.comps[comp].fmu.variables:
            raise CosimError(f"record {key}: no such component variable")
        pairs.append([key, sim.comps[comp].fmu.variables[var].type])
    with tempfile.TemporaryDirectory(prefix=f"{engine}_") as tmp:
        folder = ssp.materialize(ssp_path, Path(tmp) / "system", parameters=parameters,
                                 step_sizes={n: c.ticks * base for n, c in sim.comps.items()},
                                 base_step=base, replace=replace,
                                 parameter_set_name=ssp.PARAMETER_SET_NAME)
        out = Path(tmp) / "rows.npy"
        cmd = [sys.executable, "-m", "maglev_cosim.third_party", engine, str(folder),
               "--base-step", repr(base), "--ticks", str(n_ticks), "--every", str(every),
               "--record", json.dumps(pairs), "--out", str(out)]
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode != 0 or not out.exists():
            tail = "\n".join((proc.stderr or proc.stdout).strip().splitlines()[-8:])
            raise CosimError(f"{engine} failed (exit {proc.returncode}): {tail}")
        rows = np.load(out)
        meta = json.loads(out.with_suffix(".json").read_text())
    dtype = [("time", "f8")] + [(k, "i8" if t in ("Integer", "Enumeration") else "f8")
                                for k, t in pairs]
    data = np.empty(len(rows), dtype=dtype)
    # engines report time as accumulated floats: put it back on the tick grid
    data["time"] = np.round(rows[:, 0] / base) * base
    for c, (key, _) in enumerate(pairs):
        data[key] = rows[:, c + 1]
    if not math.isclose(data["time"][-1], n_ticks * base, rel_tol=1e-9):
        raise CosimError(f"{engine}: ran to t = {data['time'][-1]!r} s, not {stop!r} s")
    return Result(data, {k: int(v) for k, v in meta["steps"].items()}, meta["wall"])
