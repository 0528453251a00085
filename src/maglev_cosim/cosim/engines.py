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
from .signals import Event, InputSignal
from .signals import to_events as signals_to_events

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
               progress: Progress | None = None, sim: Simulation | None = None,
               events: Iterable[Event] = (), signals: Iterable[InputSignal] = ()) -> Result:
    """Run `system` in `engine`.  `sim` is a Simulation already made from these
    settings (it is made here otherwise).  `events` and `signals` as for
    `Simulation.run`; libcosim runs them through its own scenario manager, ecos refuses
    them."""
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
    events, signals = list(events), list(signals)
    if engine == "internal":
        return sim.run(stop_time, record=record, output_interval=output_interval,
                       progress=progress, events=events, signals=signals)
    if engine == "ecos" and (events or signals):
        raise SettingsError("ecos cannot run this scenario's events and signals: ecospy's "
                            "scenario loading from a file is broken (it opens the literal "
                            "path 'utf-8') and an action off its step grid never fires; "
                            "run it with --engine internal or --engine libcosim")
    return _run_external(engine, sim, stop_time, record, output_interval,
                         dict(parameters or {}), dict(replace or {}), events, signals)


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


def export_package(sim: Simulation, dest: Path, name: str, stop_time: float | None,
                   parameters: dict, replace: dict, events: list[Event],
                   signals: list[InputSignal], description: str = "",
                   folder: Path | None = None) -> tuple[Path, Path | None]:
    """A self-contained package that libcosim runs without this project: `dest/name.ssp`
    (the system with the overrides, step sizes and replacements written in) and, when
    there are events or signals, `dest/name.json` in libcosim's scenario format (signals
    as events at their component's step rate).  With `folder`, the unpacked system is
    also left there.  Returns the two paths."""
    import zipfile

    from . import libcosim_scenario

    plan = settings.run_ticks(sim.system, sim.base_step,
                              {n: c.ticks for n, c in sim.comps.items()}, stop_time, None)
    dest = Path(dest)
    dest.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="export_") as tmp:
        unpacked = folder or Path(tmp) / "system"
        materialize(sim.system, unpacked, parameters=parameters, step_sizes=sim.step_sizes,
                    base_step=sim.base_step, replace=replace,
                    parameter_set_name=_SET_NAME)
        archive = dest / f"{name}.ssp"
        with zipfile.ZipFile(archive, "w", zipfile.ZIP_DEFLATED) as z:
            for f in sorted(unpacked.rglob("*")):
                if f.is_file():
                    z.write(f, f.relative_to(unpacked).as_posix())
    scenario = None
    if events or signals:
        steps = sim.step_sizes
        all_events = [(e.time, e.component, e.variable, e.value) for e in events]
        for s in signals:
            all_events += [(e.time, e.component, e.variable, e.value) for e in
                           signals_to_events(s, plan.start_time, plan.stop_time,
                                             steps[s.component])]
        types = {(e[1], e[2]): _scenario_type(sim.comps[e[1]].fmu.var(e[2]).type)
                 for e in all_events}
        scenario = libcosim_scenario.write(
            dest / f"{name}.json", all_events, plan.stop_time, description, types, steps,
            base_step=sim.base_step, start_time=plan.start_time)
    return archive, scenario


def _scenario_type(fmi_type: str) -> str:
    return {"Enumeration": "Integer"}.get(fmi_type, fmi_type)


def _run_external(engine: str, sim: Simulation, stop_time: float | None,
                  record: Iterable[str] | None, output_interval: float | None,
                  parameters: dict, replace: dict, events: list[Event] | None = None,
                  signals: list[InputSignal] | None = None) -> Result:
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
        folder = Path(tmp) / "system"
        # the same package `maglev-cosim export` writes, run from its unpacked system
        _, scenario = export_package(sim, Path(tmp) / "package", "run", stop_time,
                                     parameters, replace, events or [], signals or [],
                                     folder=folder)
        out = Path(tmp) / "rows.npy"
        cmd = [sys.executable, "-m", "maglev_cosim.cosim.third_party", engine, str(folder),
               "--base-step", repr(base), "--ticks", str(plan.n_ticks),
               "--every", str(plan.every), "--record", json.dumps(pairs),
               "--components", json.dumps(list(sim.comps)), "--parameter-set", _SET_NAME,
               "--out", str(out)] + (["--scenario", str(scenario)] if scenario else [])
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
