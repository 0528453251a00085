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
                         dict(parameters or {}), dict(replace or {}), events, signals,
                         progress)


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
    from ..archive import folder_entries, write_zip
    from . import libcosim_scenario

    plan = settings.run_ticks(sim.system, sim.base_step,
                              {n: c.ticks for n, c in sim.comps.items()}, stop_time, None)
    dest = Path(dest)
    dest.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="export_") as tmp:
        unpacked = folder or Path(tmp) / "system"
        materialize(sim.system, unpacked, parameters=parameters, step_sizes=sim.step_sizes,
                    base_step=sim.base_step, replace=replace,
                    parameter_set_name=_SET_NAME, rename=renames(sim))
        # deterministic: the same export gives the same bytes
        archive = write_zip(dest / f"{name}.ssp", folder_entries(unpacked))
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


def renames(sim: Simulation) -> dict[str, dict[str, str]]:
    """The mappings a Simulation uses, as {component: {system name: FMU name}}."""
    return {c: {k: v for k, (v, _) in m.items()} for c, m in sim.mappings.items()}


def _scenario_type(fmi_type: str) -> str:
    return {"Enumeration": "Integer"}.get(fmi_type, fmi_type)


def _run_external(engine: str, sim: Simulation, stop_time: float | None,
                  record: Iterable[str] | None, output_interval: float | None,
                  parameters: dict, replace: dict, events: list[Event] | None = None,
                  signals: list[InputSignal] | None = None,
                  progress: Progress | None = None) -> Result:
    """The same checks, stop time and output instants as the internal master (the last
    row is the stop time; ecos, which records every `every` steps only, records at the
    greatest common divisor of the interval and the run, and the rows between are
    dropped).  `progress` is told the start and the end.  Ctrl-C raises RunInterrupted
    and a failing engine RunFailed, each with no rows (the child keeps its rows until
    it ends)."""
    from .master import RunFailed, RunInterrupted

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
    every = plan.every
    if engine == "ecos" and plan.n_ticks % every:
        every = math.gcd(every, plan.n_ticks)
    child_rows = plan.n_ticks // every + 1
    settings.check_record(plan.rows, len(pairs) + 1)
    # the child keeps its rows as Python lists of floats until it ends
    settings.check_record(child_rows, len(pairs) + 1, bytes_per_value=40,
                          who=f"the {engine} process's record")
    ints = {k for k, t in pairs if t in ("Integer", "Enumeration")}

    def no_rows() -> Result:
        return Result(structured([k for k, _ in pairs], ints, np.empty((0, len(pairs) + 1))),
                      {}, 0.0, complete=False, time_reached=plan.start_time)

    stop = plan.stop_time
    if progress is not None:
        progress(0.0, stop)
    try:
        with tempfile.TemporaryDirectory(prefix=f"{engine}_") as tmp:
            folder = Path(tmp) / "system"
            # the same package `maglev-cosim export` writes, run from its unpacked system
            _, scenario = export_package(sim, Path(tmp) / "package", "run", stop_time,
                                         parameters, replace, events or [], signals or [],
                                         folder=folder)
            out = Path(tmp) / "rows.npy"
            cmd = [sys.executable, "-m", "maglev_cosim.cosim.third_party", engine,
                   str(folder), "--base-step", repr(base), "--ticks", str(plan.n_ticks),
                   "--every", str(every), "--record", json.dumps(pairs),
                   "--components", json.dumps(list(sim.comps)), "--parameter-set",
                   _SET_NAME, "--out", str(out)] + (["--scenario", str(scenario)]
                                                    if scenario else [])
            proc = subprocess.run(cmd, capture_output=True, text=True)
            if proc.returncode != 0 or not out.exists():
                # the child's last word (a traceback's last line is its exception)
                lines = [x.strip() for x in (proc.stderr or proc.stdout or "").splitlines()]
                tail = next((x for x in reversed(lines) if x), "no message")
                raise RunFailed(f"{engine} failed (exit {proc.returncode}): {tail}", no_rows(),
                                plan.start_time, f"{engine} failed")
            rows = np.load(out)
            meta = json.loads(out.with_suffix(".json").read_text())
    except KeyboardInterrupt:
        raise RunInterrupted(f"interrupted by the user (the {engine} run keeps no rows "
                             "until it ends)", no_rows(), plan.start_time,
                             "interrupted by the user") from None
    if rows.ndim != 2 or rows.shape[0] == 0:
        raise RunFailed(f"{engine} recorded no rows", no_rows(), plan.start_time,
                        f"{engine} failed")
    # engines report time as accumulated floats: put it back on the tick grid
    ticks = np.round(rows[:, 0] / base)
    rows[:, 0] = ticks * base
    if every != plan.every:  # ecos: only the record instants and the stop time
        rows = rows[(ticks % plan.every == 0) | (ticks == plan.n_ticks)]
    data = structured([k for k, _ in pairs], ints, rows)
    if not math.isclose(data["time"][-1], plan.n_ticks * base, rel_tol=1e-9):
        raise CosimError(f"{engine}: ran to t = {data['time'][-1]!r} s, not "
                         f"{plan.stop_time!r} s")
    if progress is not None:
        progress(stop, stop)
    return Result(data, {k: int(v) for k, v in meta["steps"].items()}, meta["wall"])
