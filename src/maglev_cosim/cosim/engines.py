"""Run an SSP with one of the engines: the internal master, libcosim or ecos.

All three take the same arguments, are checked by the same validator
(`settings`) and return the same Result.  For libcosim and ecos the effective
system (overrides, step sizes, replacements applied) is written to a temporary
SSP folder and run in a child process (see third_party.py).  The SSP is read
once per run.

Generic: imports nothing of any model.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import tempfile
from collections.abc import Iterable, Mapping
from pathlib import Path

import numpy as np

from ..errors import CosimError, SettingsError
from . import settings, ssp
from .master import MODES, Progress, Simulation
from .materialize import materialize
from .result import Result, structured

ENGINES = ("internal", "libcosim", "ecos")
# the name of the parameter sets in the copy an external engine runs (ecos applies
# the sets of one name only)
_SET_NAME = "parameters"
_INSTALL = {"libcosim": ("libcosimpy", 'pip install -e ".[engines]"'),
            "ecos": ("ecospy", 'pip install -e ".[engines]" (and the system library '
                               "libtbb12: apt-get install libtbb12)")}


def run_engine(engine: str, system: ssp.System | str | Path, stop_time: float | None = None,
               record: Iterable[str] | None = None, output_interval: float | None = None,
               parameters: Mapping[str, float] | None = None,
               step_sizes: Mapping[str, float] | None = None, base_step: float | None = None,
               replace: Mapping[str, str | Path] | None = None, mode: str = "default",
               progress: Progress | None = None, sim: Simulation | None = None) -> Result:
    """Run `system` in `engine`.  `sim` is a Simulation already made from these
    settings (it is made here otherwise)."""
    if engine not in ENGINES:
        raise SettingsError(f"engine {engine!r} unknown (one of {', '.join(ENGINES)})")
    if engine != "internal" and mode != "default":
        raise SettingsError(f"--mode {mode} is a transfer rule of the internal engine; "
                            f"{engine} has its own (run the internal engine with --mode "
                            f"{engine} to reproduce it)")
    if mode not in MODES:
        raise SettingsError(f"transfer mode {mode!r} unknown (one of {', '.join(MODES)})")
    if sim is None:
        sim = Simulation(system, parameters=parameters, step_sizes=step_sizes,
                         base_step=base_step, replace=replace, mode=mode)
    if engine == "internal":
        return sim.run(stop_time, record=record, output_interval=output_interval,
                       progress=progress)
    return _run_external(engine, sim, stop_time, record, output_interval,
                         dict(parameters or {}), dict(replace or {}))


def engine_available(engine: str) -> str | None:
    """None if the engine's Python package imports here, else how to install it."""
    if engine == "internal":
        return None
    module, how = _INSTALL[engine]
    try:
        __import__(module)
    except ImportError as exc:
        return f"{engine} needs the package {module} ({exc}): {how}"
    return None


def _run_external(engine: str, sim: Simulation, stop_time: float | None,
                  record: Iterable[str] | None, output_interval: float | None,
                  parameters: dict, replace: dict) -> Result:
    missing = engine_available(engine)
    if missing:
        raise SettingsError(missing)
    system, base = sim.system, sim.base_step
    plan = settings.run_ticks(system, base, {n: c.ticks for n, c in sim.comps.items()},
                              stop_time, output_interval)
    if system.start_time != 0.0:
        raise SettingsError(f"{engine}: only systems starting at t = 0 are run")
    names = list(record) if record is not None else sim.outputs()
    pairs = []
    for key in names:
        comp, _, var = key.partition(".")
        if comp not in sim.comps or var not in sim.comps[comp].fmu.variables:
            raise SettingsError(f"record {key}: no such component variable")
        pairs.append([key, sim.comps[comp].fmu.variables[var].type])
    with tempfile.TemporaryDirectory(prefix=f"{engine}_") as tmp:
        folder = materialize(system, Path(tmp) / "system", parameters=parameters,
                             step_sizes=sim.step_sizes, base_step=base, replace=replace,
                             parameter_set_name=_SET_NAME)
        out = Path(tmp) / "rows.npy"
        cmd = [sys.executable, "-m", "maglev_cosim.cosim.third_party", engine, str(folder),
               "--base-step", repr(base), "--ticks", str(plan.n_ticks),
               "--every", str(plan.every), "--record", json.dumps(pairs),
               "--components", json.dumps(list(sim.comps)), "--parameter-set", _SET_NAME,
               "--out", str(out)]
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode != 0 or not out.exists():
            tail = "\n".join((proc.stderr or proc.stdout).strip().splitlines()[-8:])
            raise CosimError(f"{engine} failed (exit {proc.returncode}): {tail}")
        rows = np.load(out)
        meta = json.loads(out.with_suffix(".json").read_text())
    # engines report time as accumulated floats: put it back on the tick grid
    rows[:, 0] = np.round(rows[:, 0] / base) * base
    ints = {k for k, t in pairs if t in ("Integer", "Enumeration")}
    data = structured([k for k, _ in pairs], ints, rows)
    if not math.isclose(data["time"][-1], plan.n_ticks * base, rel_tol=1e-9):
        raise CosimError(f"{engine}: ran to t = {data['time'][-1]!r} s, not "
                         f"{plan.stop_time!r} s")
    return Result(data, {k: int(v) for k, v in meta["steps"].items()}, meta["wall"])
