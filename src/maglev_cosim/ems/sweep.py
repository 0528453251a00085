"""Parameter sweeps and Monte Carlo runs of a scenario on Dask.

  maglev-cosim sweep lift --vary Plant.M=180:260:9 --vary Controller.structure=0:1:2
  maglev-cosim sweep lift --sample 'Plant.x_cg=normal(0,0.02)' --samples 200 --seed 1 --lhs
  maglev-cosim sweep lift ... --out DIR --workers 2 | --scheduler tcp://HOST:PORT
  maglev-cosim sweep lift ... --out DIR --resume     # continue an interrupted sweep

What runs: a full grid over every ``--vary`` (``START:STOP:COUNT``, both ends
included, or a list ``V1,V2,...``), crossed with ``--samples`` draws of every
``--sample`` (``normal(MU,SIGMA)``, ``uniform(A,B)``, ``table(FILE.csv[,COLUMN])``: a
column of values drawn from with equal weight).  Run ``k`` is grid point ``k //
samples``, draw ``k % samples``; the last ``--vary`` changes fastest.  Every draw is
made up front in the client from ``numpy.random.default_rng(seed)`` (with ``--lhs``
the uniform and normal ones on a Latin hypercube, ``scipy.stats.qmc``), so a seed
gives the same runs whatever the workers.  Every name and number is checked against
the system (the variable must be a parameter or an unconnected input; a value within
its declared range; an Integer one a whole number) before any run starts, and a
sweep of more than `MAX_RUNS` runs, or one that would need more disk than is free, is
refused.

Where: a `dask.distributed.LocalCluster` of one single-threaded worker process per
core (``--workers N``), or an existing cluster (``--scheduler``).  Each worker process
builds the system (`Simulation`: the SSP read, the FMUs loaded) once and keeps it
(`_SIMS`); a run sets its parameters, instantiates the FMUs, runs and frees them
(the reset).  Runs travel in batches of a few per task.  A progress line on stderr
shows done/total, the rate and the time left.

What comes out, in DIR:

- ``runs.csv``: one row per run: ``run`` (its id), its parameters, every metric of
  the scenario with ``<label>_pass`` (pass/fail) beside each limited one, ``result``
  (pass, fail or error), ``wall_s`` (the run in its worker), ``sim_s`` (its stepping
  loop), ``worker`` and ``error``.  Rows are appended (and flushed) as they arrive and
  sorted by run id at the end.  A run that fails (an FMU error, a non-finite state) is
  a row with its error.  ``--resume`` keeps the rows there (checked against the plan:
  same id, same parameters) and runs only the others;
- ``sweep.json``: what was swept (for the record and for ``--resume``);
- figures: ``metrics_vs_<NAME>.png`` (one parameter varied), ``pass_map.png`` (two or
  more: the first two span the map, further ones make panels), ``histograms.png``
  (sampled sweeps, with the limits);
- ``summary.txt``: the pass rate, the worst case of each limited metric with its
  parameters and the ``maglev-cosim run`` command that reproduces it.

Fault tolerance: a worker that dies has its batch run again elsewhere (Dask's
reassignment, and ``retries``); rows are deduplicated by run id.  A batch lost for good
leaves its runs out of the table (said at the end; ``--resume`` redoes them).
"""

from __future__ import annotations

import argparse
import csv
import difflib
import io
import itertools
import json
import math
import numbers
import os
import re
import shlex
import shutil
import sys
import tempfile
import threading
import time
import uuid
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from ..cosim.master import MODES, Simulation
from ..errors import MaglevError, UserError

MAX_RUNS = 100_000
MAX_WORKERS = 1024
DEFAULT_OUT = "sweep"
RUNS_CSV = "runs.csv"
MANIFEST = "sweep.json"
SUMMARY = "summary.txt"
DEFAULT_SAMPLES = 100
RETRIES = 2  # Dask retries of a batch that raised (a worker's death is retried anyway)
# columns after the parameters and metrics
TAIL = ("result", "wall_s", "sim_s", "worker", "error")


class SweepError(UserError):
    """A sweep that cannot be run as asked: names the option and the value."""


# --------------------------------------------------------------------- the plan
@dataclass
class Axis:
    """A grid axis: `name` takes each of `values` (ints for Integer variables)."""

    name: str
    values: list
    text: str  # as given


@dataclass
class Sampled:
    """A sampled parameter: `kind` normal (mu, sigma), uniform (a, b) or table
    (values)."""

    name: str
    kind: str
    args: tuple
    text: str  # as given


@dataclass
class RunTask:
    """What a worker needs to run any run of a sweep (sent with every batch)."""

    system: str  # absolute path of the .ssp (or SSP folder)
    scenario: object  # maglev_cosim.ems.scenario.Scenario
    sets: dict  # --set overrides, on top of the scenario's parameters
    stop_time: float | None = None
    output_interval: float | None = None
    mode: str = "default"
    step_sizes: dict | None = None
    base_step: float | None = None


@dataclass
class SweepPlan:
    """A checked sweep: every run's parameters (run id = index in `runs`)."""

    task: RunTask
    scenario_arg: str  # the scenario as the user named it (for the reproduce command)
    ssp_arg: str | None  # --ssp as given
    axes: list[Axis]
    sampled: list[Sampled]
    samples: int  # draws per grid point (1 without --sample)
    seed: int
    lhs: bool
    runs: list[dict]  # run id -> {name: value}
    labels: list[str]  # the scenario's metric labels
    units: dict[str, str]  # label -> unit; and parameter name -> unit
    limits: dict[str, dict]  # label -> {"min": .., "max": ..}
    integer: set[str] = field(default_factory=set)  # Integer parameters
    notes: list[str] = field(default_factory=list)

    @property
    def names(self) -> list[str]:
        return [a.name for a in self.axes] + [s.name for s in self.sampled]

    @property
    def columns(self) -> list[str]:
        cols = ["run", *self.names]
        for label in self.labels:
            cols.append(label)
            if label in self.limits:
                cols.append(f"{label}_pass")
        return cols + list(TAIL)

    def describe(self) -> str:
        parts = []
        if self.axes:
            parts.append("grid " + " x ".join(f"{a.name} ({len(a.values)})" for a in self.axes))
        if self.sampled:
            parts.append(f"{self.samples} draws of " + ", ".join(s.text for s in self.sampled)
                         + f" (seed {self.seed}{', Latin hypercube' if self.lhs else ''})")
        return f"{len(self.runs)} runs: " + "; ".join(parts)


def _finite(text: str, what: str) -> float:
    try:
        x = float(text)
    except (TypeError, ValueError):
        raise SweepError(f"{what}: {text!r} is not a number") from None
    if not math.isfinite(x):
        raise SweepError(f"{what}: {text!r} is not finite")
    return x


def _whole(text: str, what: str, lo: int, hi: int) -> int:
    try:
        n = int(str(text).strip())
    except ValueError:
        raise SweepError(f"{what}: {text!r} is not a whole number") from None
    if not lo <= n <= hi:
        raise SweepError(f"{what}: {n} must be between {lo} and {hi}")
    return n


def _split_assignment(item: str, option: str) -> tuple[str, str]:
    name, sep, spec = item.partition("=")
    name, spec = name.strip(), spec.strip()
    if not sep or not name or not spec:
        raise SweepError(f"{option} {item!r}: write COMPONENT.VARIABLE=...")
    if name.count(".") < 1 or name.startswith(".") or name.endswith("."):
        raise SweepError(f"{option} {item!r}: {name!r} is not COMPONENT.VARIABLE")
    return name, spec


def parse_vary(item: str) -> Axis:
    """``NAME=START:STOP:COUNT`` (both ends included) or ``NAME=V1,V2,...``."""
    name, spec = _split_assignment(item, "--vary")
    what = f"--vary {item}"
    if ":" in spec:
        parts = spec.split(":")
        if len(parts) != 3:
            raise SweepError(f"{what}: write START:STOP:COUNT (e.g. {name}=180:260:9)")
        start, stop = _finite(parts[0], what), _finite(parts[1], what)
        count = _whole(parts[2], f"{what}: COUNT", 1, MAX_RUNS)
        if count == 1 and start != stop:
            raise SweepError(f"{what}: COUNT 1 with START != STOP (use {name}={start!r}:"
                             f"{start!r}:1, or --set)")
        if count > 1 and start == stop:
            raise SweepError(f"{what}: START = STOP gives {count} identical values")
        if count == 1:
            values = [start]
        else:  # both ends exact; numpy.linspace's own points in between
            import numpy as np

            values = [float(v) for v in np.linspace(start, stop, count)]
            values[0], values[-1] = start, stop
    else:
        values = [_finite(v, what) for v in spec.split(",")]
        if len(set(values)) != len(values):
            raise SweepError(f"{what}: a value is listed twice")
    return Axis(name, values, item)


_DIST = re.compile(r"^\s*([A-Za-z_]+)\s*\((.*)\)\s*$")


def parse_sample(item: str) -> Sampled:
    """``NAME=normal(MU,SIGMA)``, ``NAME=uniform(A,B)`` or ``NAME=table(FILE[,COLUMN])``."""
    name, spec = _split_assignment(item, "--sample")
    what = f"--sample {item}"
    m = _DIST.match(spec)
    if not m:
        raise SweepError(f"{what}: write normal(MU,SIGMA), uniform(A,B) or table(FILE.csv)")
    kind, inner = m.group(1), m.group(2)
    if kind in ("normal", "uniform"):
        parts = [p.strip() for p in inner.split(",")]
        if len(parts) != 2:
            raise SweepError(f"{what}: {kind} takes two numbers, {kind}("
                             + ("MU,SIGMA" if kind == "normal" else "A,B") + ")")
        a, b = _finite(parts[0], what), _finite(parts[1], what)
        if kind == "normal" and not b > 0:
            raise SweepError(f"{what}: SIGMA = {b!r} must be > 0")
        if kind == "uniform" and not b > a:
            raise SweepError(f"{what}: uniform(A,B) needs A < B (got {a!r}, {b!r})")
        return Sampled(name, kind, (a, b), item)
    if kind == "table":
        path, _, column = inner.partition(",")
        values = read_table(path.strip(), column.strip() or None, what)
        return Sampled(name, "table", tuple(values), item)
    raise SweepError(f"{what}: unknown distribution {kind!r} (normal, uniform or table)")


def read_table(path: str, column: str | None, what: str) -> list[float]:
    """A column of numbers from a CSV file (the first, or the one headed `column`);
    blank lines and lines starting with # are skipped, a header row is allowed."""
    if not path:
        raise SweepError(f"{what}: table() needs a file name")
    try:
        with open(path, newline="") as f:
            rows = [r for r in csv.reader(f) if r and any(c.strip() for c in r)
                    and not r[0].lstrip().startswith("#")]
    except OSError as exc:
        raise SweepError(f"{what}: cannot read {path}: {exc.strerror}") from None
    col = 0
    if column is not None:  # a header row names the column
        header = [c.strip() for c in rows[0]] if rows else []
        if column not in header:
            raise SweepError(f"{what}: {path} has no column {column!r} (header: "
                             f"{', '.join(header) or 'none'})")
        col = header.index(column)
        rows = rows[1:]
    elif rows and not _is_number(rows[0][0].strip()):
        rows = rows[1:]  # a header
    values = []
    for k, r in enumerate(rows):
        cell = r[col].strip() if col < len(r) else ""
        if not _is_number(cell) or not math.isfinite(float(cell)):
            raise SweepError(f"{what}: {path}, data row {k + 1}: {cell!r} is not a finite "
                             "number")
        values.append(float(cell))
    if not values:
        raise SweepError(f"{what}: {path} holds no values")
    return values


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def draw(sampled: Sequence[Sampled], n: int, seed: int, lhs: bool) -> dict[str, list[float]]:
    """`n` draws of each sampled parameter from ``default_rng(seed)``: with `lhs` the
    normal and uniform ones on one Latin hypercube (in the order given), then the
    tables; without, each in the order given."""
    import numpy as np

    rng = np.random.default_rng(seed)
    out: dict[str, list[float]] = {}
    continuous = [s for s in sampled if s.kind in ("normal", "uniform")]
    if lhs and continuous:
        from scipy.stats import norm, qmc

        try:
            sampler = qmc.LatinHypercube(d=len(continuous), rng=rng)
        except TypeError:  # scipy < 1.15
            sampler = qmc.LatinHypercube(d=len(continuous), seed=rng)
        u = np.clip(sampler.random(n), 1e-12, 1.0 - 1e-12)
        for k, s in enumerate(continuous):
            a, b = s.args
            x = a + (b - a) * u[:, k] if s.kind == "uniform" else a + b * norm.ppf(u[:, k])
            out[s.name] = [float(v) for v in x]
    for s in sampled:
        if s.name in out:
            continue
        if s.kind == "normal":
            out[s.name] = [float(v) for v in rng.normal(s.args[0], s.args[1], n)]
        elif s.kind == "uniform":
            out[s.name] = [float(v) for v in rng.uniform(s.args[0], s.args[1], n)]
        else:
            idx = rng.integers(0, len(s.args), n)
            out[s.name] = [float(s.args[i]) for i in idx]
    return {s.name: out[s.name] for s in sampled}


def _system_path(scn: object, ssp: str | Path | None) -> Path:
    system = Path(ssp) if ssp is not None else (scn.system or Path("build") / "EMSVehicle.ssp")
    if not system.exists():
        raise SweepError(f"{system} not found; build it first: python build_fmus.py")
    return system.resolve()


def _variable(sim: Simulation, name: str, what: str) -> tuple[object, object]:
    """The FMU variable `name` names, and its declaration where the block is one of
    this project's; it must be a parameter or an unconnected input."""
    from .system import INTERFACES

    comp, _, var = name.partition(".")
    if comp not in sim.comps:
        raise SweepError(f"{what}: no component {comp!r} in the system (components: "
                         f"{', '.join(sim.comps)})")
    fmu = sim.comps[comp].fmu
    v = fmu.variables.get(var)
    if v is None:
        close = difflib.get_close_matches(var, list(fmu.variables), n=3)
        raise SweepError(f"{what}: component {comp} has no variable {var!r}"
                         + (f" (did you mean {', '.join(f'{comp}.{c}' for c in close)}?)"
                            if close else ""))
    if v.causality not in ("parameter", "input"):
        raise SweepError(f"{what}: {name} is an {v.causality}; only parameters and "
                         "unconnected inputs can be swept")
    if v.variability == "constant":
        raise SweepError(f"{what}: {name} is a constant")
    con = sim.connected_inputs.get((comp, var))
    if con is not None:
        raise SweepError(f"{what}: {name} is a connected input (fed by {con.start_element}."
                         f"{con.start_connector}); only parameters and unconnected inputs "
                         "can be swept")
    if v.type not in ("Real", "Integer", "Enumeration"):
        raise SweepError(f"{what}: {name} is a {v.type} variable; only Real and Integer "
                         "ones can be swept")
    iface = INTERFACES.get(fmu.md.modelName)
    decl = iface[var] if iface is not None and var in iface else None
    return v, decl


def _check_value(name: str, v: object, decl: object, value: float, what: str) -> object:
    """`value` as the variable takes it (an int for an Integer), or SweepError."""
    if not math.isfinite(value):
        raise SweepError(f"{what}: {name} = {value!r} is not finite")
    if v.type in ("Integer", "Enumeration"):
        if value != round(value):
            raise SweepError(f"{what}: {name} is an Integer parameter; {value!r} is not a "
                             "whole number")
        value = int(round(value))
    if decl is not None:
        why = decl.check(value)
        if why:
            raise SweepError(f"{what}: {name} {why}")
    else:  # another FMU: the model description's range
        lo = None if v.min is None else float(v.min)
        hi = None if v.max is None else float(v.max)
        if lo is not None and value < lo or hi is not None and value > hi:
            raise SweepError(f"{what}: {name} = {value!r} is outside its range "
                             f"[{lo}, {hi}]")
    return value


def plan_sweep(scenario: str | object, ssp: str | Path | None = None,
               vary: Iterable[str | Axis] = (), sample: Iterable[str | Sampled] = (),
               samples: int | None = None, seed: int = 0, lhs: bool = False,
               sets: dict[str, float] | None = None, stop_time: float | None = None,
               output_interval: float | None = None, mode: str = "default",
               step_sizes: dict[str, float] | None = None,
               base_step: float | None = None) -> SweepPlan:
    """Check everything and list every run: `scenario` a library name, a .toml path or a
    Scenario; `vary` and `sample` as on the command line (or Axis / Sampled)."""
    from ..cosim import settings
    from ..errors import CosimError
    from . import scenario as sc
    from .metrics import METRICS
    from .system import MODEL_COPIES

    scn = sc.find(scenario) if isinstance(scenario, str) else scenario
    scenario_arg = scenario if isinstance(scenario, str) else (
        str(scn.path) if scn.path is not None else scn.name)
    axes = [a if isinstance(a, Axis) else parse_vary(a) for a in vary]
    sampled = [s if isinstance(s, Sampled) else parse_sample(s) for s in sample]
    if not axes and not sampled:
        raise SweepError("nothing to sweep: give --vary NAME=START:STOP:COUNT and/or "
                         "--sample NAME=DISTRIBUTION")
    if samples is not None and not sampled:
        raise SweepError(f"--samples {samples}: no --sample to draw")
    if lhs and not any(s.kind in ("normal", "uniform") for s in sampled):
        raise SweepError("--lhs: no normal or uniform --sample to draw on a Latin hypercube")
    n_draws = (DEFAULT_SAMPLES if samples is None else samples) if sampled else 1
    if isinstance(n_draws, bool) or not isinstance(n_draws, int) or n_draws < 1:
        raise SweepError(f"--samples {n_draws!r}: must be a whole number >= 1")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise SweepError(f"--seed {seed!r}: must be a whole number >= 0")
    sets = dict(sets or {})
    seen: dict[str, str] = {k: "--set" for k in sets}
    for opt, name in [("--vary", a.name) for a in axes] + [("--sample", s.name) for s in sampled]:
        if name in seen:
            raise SweepError(f"{opt} {name}: {name} is already given by {seen[name]}")
        seen[name] = opt
    count = n_draws * math.prod(len(a.values) for a in axes)
    if count > MAX_RUNS:
        raise SweepError(f"the sweep has {count} runs ("
                         + " x ".join([str(len(a.values)) for a in axes]
                                      + ([str(n_draws)] if sampled else []))
                         + f"): more than {MAX_RUNS}; use fewer points or samples")
    for label, value in (("--stop-time", stop_time), ("--output-interval", output_interval),
                         ("--base-step", base_step)):
        if value is not None and not (math.isfinite(value) and value > 0):
            raise SweepError(f"{label} {value!r}: must be a positive number of seconds")
    if mode not in MODES:
        raise SweepError(f"--mode {mode!r}: one of {', '.join(MODES)}")
    system = _system_path(scn, ssp)
    try:
        sim = Simulation(system, step_sizes=step_sizes, base_step=base_step, mode=mode)
    except CosimError as exc:
        raise SweepError(f"{system}: {exc}") from None
    for name, value in scn.parameters.items():
        v, decl = _variable(sim, name, f"{scn.where()}: parameters.{name}")
        _check_value(name, v, decl, float(value), f"{scn.where()}: parameters.{name}")
    # the scenario itself, as scenario.run checks it
    for e in scn.events:
        why = sim.check_drive(e.component, e.variable, "event", True)
        if why:
            raise SweepError(f"{scn.where()}: {why}")
    for s in scn.signals:
        comp, _, var = s.target.partition(".")
        why = sim.check_drive(comp, var, "signal", False)
        if why:
            raise SweepError(f"{scn.where()}: {why}")
    sc.record_list(scn, sim)
    scn.input_signals(sim)
    stop = scn.stop_time if stop_time is None else stop_time
    settings.run_ticks(sim.system, sim.base_step, {n: c.ticks for n, c in sim.comps.items()},
                       stop, scn.output_interval if output_interval is None else output_interval)
    late = [e for e in scn.events if e.time > stop]
    if late:
        raise SweepError(f"--stop-time {stop!r}: the scenario's event on {late[0].component}."
                         f"{late[0].variable} at {late[0].time!r} s is after it")
    # every name, and every value it will take
    units, integer, decls = {}, set(), {}
    for name, value in sets.items():
        v, decl = _variable(sim, name, f"--set {name}")
        sets[name] = _check_value(name, v, decl, float(value), f"--set {name}")
    for a in axes:
        v, decl = decls[a.name] = _variable(sim, a.name, f"--vary {a.text}")
        a.values = [_check_value(a.name, v, decl, float(x), f"--vary {a.text}")
                    for x in a.values]
        if len(set(a.values)) != len(a.values):
            raise SweepError(f"--vary {a.text}: the values {a.values} repeat")
    for s in sampled:
        v, decl = decls[s.name] = _variable(sim, s.name, f"--sample {s.text}")
        if v.type != "Real" and s.kind != "table":
            raise SweepError(f"--sample {s.text}: {s.name} is an Integer parameter; draw it "
                             "from a table() of whole numbers, or --vary it")
    for name, (v, _) in decls.items():
        units[name] = getattr(v, "unit", None) or ""
        if v.type != "Real":
            integer.add(name)
    draws = draw(sampled, n_draws, seed, lhs) if sampled else {}
    for s in sampled:  # every draw within the variable's range (a normal one may not be)
        v, decl = decls[s.name]
        vals = draws[s.name]
        for k, x in enumerate(vals):
            vals[k] = _check_value(s.name, v, decl, x, f"--sample {s.text} (draw {k + 1} of "
                                   f"{n_draws}, seed {seed})")
    grid = list(itertools.product(*[a.values for a in axes])) if axes else [()]
    runs = []
    for point in grid:
        for k in range(n_draws):
            p = {a.name: x for a, x in zip(axes, point, strict=True)}
            p.update({s.name: draws[s.name][k] for s in sampled})
            runs.append(p)
    labels = list(scn.metrics)
    reserved = {"run", *TAIL, *[a.name for a in axes], *[s.name for s in sampled]}
    for label in labels:
        if label in reserved or f"{label}_pass" in reserved:
            raise SweepError(f"{scn.where()}: metric label {label!r} clashes with a column of "
                             "runs.csv; rename it")
    for label in labels:
        units[label] = METRICS[scn.metrics[label]["metric"]].unit
    notes = []
    names = {a.name for a in axes} | {s.name for s in sampled}
    for e in scn.events:
        key = f"{e.component}.{e.variable}"
        if key in names:
            notes.append(f"note: the scenario sets {key} = {e.value!r} at {e.time:g} s: the "
                         "swept value holds until then")
    given = names | set(sets) | set(scn.parameters)
    for fact, copy in MODEL_COPIES.items():
        if fact in names and copy not in given:
            notes.append(f"note: {fact} changes the plant only; {copy} (the controller's own "
                         f"model of it) stays as it is")
    task = RunTask(system=str(system), scenario=scn, sets=sets, stop_time=stop_time,
                   output_interval=output_interval, mode=mode,
                   step_sizes=dict(step_sizes) if step_sizes else None, base_step=base_step)
    return SweepPlan(task=task, scenario_arg=scenario_arg,
                     ssp_arg=None if ssp is None else str(ssp), axes=axes, sampled=sampled,
                     samples=n_draws, seed=seed, lhs=lhs, runs=runs, labels=labels,
                     units=units, limits=dict(scn.limits), integer=integer, notes=notes)


# ------------------------------------------------------------------ in a worker
# one Simulation per system and settings per worker process, reused run after run
_SIMS: dict[tuple, tuple[Simulation, dict[str, dict]]] = {}
_LOCK = threading.Lock()  # one run at a time per process (the FMUs and the cache)
_STATS = {"builds": 0, "runs": 0}


def _cache_key(task: RunTask) -> tuple:
    try:
        st = os.stat(task.system)
        stamp = (st.st_mtime_ns, st.st_size)
    except OSError:
        stamp = None
    return (task.system, stamp, task.mode, tuple(sorted((task.step_sizes or {}).items())),
            task.base_step)


def _simulation(task: RunTask) -> tuple[Simulation, dict[str, dict]]:
    """This process's Simulation of the task's system (made on first use), and each
    component's own parameter bindings."""
    key = _cache_key(task)
    hit = _SIMS.get(key)
    if hit is None:
        if len(_SIMS) >= 4:
            _SIMS.clear()
        sim = Simulation(task.system, step_sizes=task.step_sizes, base_step=task.base_step,
                         mode=task.mode)
        _STATS["builds"] += 1
        hit = _SIMS[key] = (sim, {n: dict(c.parameters) for n, c in sim.comps.items()})
    return hit


def cache_info() -> dict[str, int]:
    """This process's Simulations built and runs made (`client.run(cache_info)` asks
    every worker)."""
    return {**_STATS, "cached": len(_SIMS), "pid": os.getpid()}


def _apply(sim: Simulation, bindings: dict[str, dict], overrides: dict) -> None:
    """The parameters of one run: the bindings, then the overrides in their order (as
    `Simulation(parameters=...)` applies them)."""
    from ..errors import CosimError

    for name, c in sim.comps.items():
        c.parameters = dict(bindings[name])
    for key, value in overrides.items():
        comp, _, var = key.partition(".")
        c = sim.comps.get(comp)
        v = c.fmu.variables.get(var) if c is not None else None
        if v is None or v.causality not in ("parameter", "input") \
                or (comp, var) in sim.connected_inputs:
            raise CosimError(f"override {key} = {value!r}: not a parameter or unconnected "
                             "input of this system")
        c.parameters[var] = value


def evaluate(scn: object, data: object) -> dict[str, dict]:
    """The scenario's metrics of a run and their limits, as `scenario.run` computes
    them: label -> value, unit, min, max, pass (and not_computed)."""
    from .metrics import METRICS, MetricError, check_limits, compute_all

    values, skipped = {}, {}
    for label, spec in scn.metrics.items():
        try:
            values.update(compute_all(data, {label: spec}))
        except MetricError as exc:
            skipped[label] = str(exc)
    checks = check_limits(values, {k: v for k, v in scn.limits.items() if k in values})
    out = {}
    for label, spec in scn.metrics.items():
        lim = scn.limits.get(label, {})
        out[label] = {"metric": spec["metric"], "value": values.get(label),
                      "unit": METRICS[spec["metric"]].unit, "min": lim.get("min"),
                      "max": lim.get("max"), "pass": checks.get(label, {}).get("pass"),
                      **({"not_computed": skipped[label]} if label in skipped else {})}
    return out


def _worker_name() -> str:
    try:
        from distributed import get_worker

        return f"{get_worker().address} pid {os.getpid()}"
    except (ImportError, ValueError):
        return f"local pid {os.getpid()}"


def run_one(task: RunTask, run_id: int, params: dict) -> dict:
    """One run on this process's cached Simulation; never raises for a failed run (its
    row carries the error)."""
    from ..cosim.engines import run_engine
    from . import scenario as sc

    scn = task.scenario
    row = {"run": run_id, "params": params, "metrics": {}, "passed": None, "error": None,
           "sim_s": None, "worker": _worker_name()}
    t0 = time.perf_counter()
    try:
        with _LOCK:
            sim, bindings = _simulation(task)
            _STATS["runs"] += 1
            overrides = {**scn.parameters, **task.sets, **params}
            _apply(sim, bindings, overrides)
            for e in scn.events:
                why = sim.check_drive(e.component, e.variable, "event", True)
                if why:
                    raise sc.ScenarioError(f"{scn.where()}: {why}")
            stop = scn.stop_time if task.stop_time is None else task.stop_time
            interval = scn.output_interval if task.output_interval is None \
                else task.output_interval
            result = run_engine("internal", sim.system, stop_time=stop,
                                record=sc.record_list(scn, sim), output_interval=interval,
                                parameters=overrides, mode=task.mode, sim=sim,
                                events=scn.events, signals=scn.input_signals(sim))
            metrics = evaluate(scn, result.data)
        row["metrics"] = {k: {"value": m["value"], "pass": m["pass"]} for k, m in metrics.items()}
        row["passed"] = all(m["pass"] is not False for m in metrics.values())
        row["sim_s"] = result.wall_seconds
    except MaglevError as exc:
        row["error"] = f"{type(exc).__name__}: {exc}"
    except Exception as exc:  # a bug must not end the sweep: the row says what happened
        row["error"] = f"unexpected {type(exc).__name__}: {exc}"
    row["wall_s"] = time.perf_counter() - t0
    return row


def run_batch(task: RunTask, runs: Sequence[tuple[int, dict]]) -> list[dict]:
    """Several runs in a row (one Dask task)."""
    return [run_one(task, run_id, params) for run_id, params in runs]


def _worker_check(system: str) -> str | None:
    """On each worker before the sweep: why it cannot run it, or None."""
    if not os.path.exists(system):
        return f"{system} does not exist on this worker"
    return None


# ------------------------------------------------------------------- the table
def _fmt(value: object) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "pass" if value else "fail"
    if isinstance(value, numbers.Integral):
        return str(int(value))
    if isinstance(value, numbers.Real):  # numpy's floats too, as plain shortest text
        return repr(float(value))
    return str(value)


def row_cells(plan: SweepPlan, row: dict) -> list[str]:
    """A worker's row as the cells of runs.csv."""
    cells = [str(row["run"])] + [_fmt(row["params"][n]) for n in plan.names]
    for label in plan.labels:
        m = row["metrics"].get(label, {})
        cells.append(_fmt(m.get("value")))
        if label in plan.limits:
            cells.append(_fmt(m.get("pass")))
    result = "error" if row["error"] else ("pass" if row["passed"] else "fail")
    err = (row["error"] or "").replace("\r", " ").replace("\n", " | ")
    return cells + [result, f"{row['wall_s']:.4f}",
                    "" if row["sim_s"] is None else f"{row['sim_s']:.4f}", row["worker"], err]


def _csv_line(cells: list[str]) -> str:
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow(cells)
    return buf.getvalue()


class RunsTable:
    """DIR/runs.csv: rows appended and flushed as they come, one per run id."""

    def __init__(self, path: Path, columns: list[str]) -> None:
        self.path, self.columns = path, columns
        self.rows: dict[int, list[str]] = {}
        self._f = None

    def load(self, plan: SweepPlan, resume: bool) -> int:
        """The rows already there: refused without `resume`; with it, each checked
        against the plan (same run id, same parameters).  Returns how many are kept."""
        if self.path.exists():
            with self.path.open() as f:
                started = sum(1 for _ in itertools.islice(f, 2)) > 1  # a row past the header
            if started and not resume:
                raise SweepError(f"{self.path} exists: --resume continues that sweep; "
                                 "choose another --out, or delete it to start over")
            if resume:
                self._read(plan)
        return len(self.rows)

    def start(self) -> None:
        """Write the kept rows (sorted) and open the file for appending."""
        self._rewrite()
        self._f = self.path.open("a", newline="")

    def count(self, result: str) -> int:
        k = self.columns.index("result")
        return sum(1 for cells in self.rows.values() if cells[k] == result)

    def _read(self, plan: SweepPlan) -> None:
        text = self.path.read_text()
        lines = text.splitlines(keepends=True)
        if lines and not lines[-1].endswith("\n"):
            lines = lines[:-1]  # a row cut short when the sweep was killed
        rows = list(csv.reader(lines))
        if not rows:
            return
        if rows[0] != self.columns:
            raise SweepError(f"--resume: {self.path} has other columns than this sweep "
                             f"(there: {','.join(rows[0])[:200]}); it was made by another "
                             "sweep: choose another --out")
        names = plan.names
        for k, cells in enumerate(rows[1:], 2):
            if len(cells) != len(self.columns):
                continue  # not a whole row
            try:
                run_id = int(cells[0])
            except ValueError:
                raise SweepError(f"--resume: {self.path} line {k}: run id {cells[0]!r} is "
                                 "not a number") from None
            if not 0 <= run_id < len(plan.runs):
                raise SweepError(f"--resume: {self.path} line {k}: run {run_id} is not in "
                                 f"this sweep of {len(plan.runs)} runs (made by another "
                                 "sweep?)")
            want = plan.runs[run_id]
            for j, name in enumerate(names, 1):
                try:
                    same = float(cells[j]) == float(want[name])
                except ValueError:
                    same = False
                if not same:
                    raise SweepError(f"--resume: {self.path} line {k}: run {run_id} has "
                                     f"{name} = {cells[j]}, this sweep {_fmt(want[name])} "
                                     "(made by another sweep: same options and seed?)")
            self.rows.setdefault(run_id, cells)

    def _rewrite(self) -> None:
        """The table sorted by run id, replacing the file in one step."""
        tmp = self.path.with_name(self.path.name + ".tmp")
        with tmp.open("w", newline="") as f:
            f.write(_csv_line(self.columns))
            for run_id in sorted(self.rows):
                f.write(_csv_line(self.rows[run_id]))
        os.replace(tmp, self.path)

    def append(self, cells: list[str]) -> bool:
        """Write a row unless its run is there already; True if written."""
        run_id = int(cells[0])
        if run_id in self.rows:
            return False
        self.rows[run_id] = cells
        self._f.write(_csv_line(cells))
        self._f.flush()
        return True

    def close(self) -> None:
        """Close and write the rows sorted by run id."""
        if self._f is not None:
            self._f.close()
            self._f = None
        self._rewrite()


def read_runs(path: str | Path) -> list[dict[str, str]]:
    """runs.csv as a list of {column: text}."""
    with Path(path).open(newline="") as f:
        return list(csv.DictReader(f))


# ------------------------------------------------------------------- running it
@dataclass
class SweepReport:
    """What a sweep did."""

    out: Path
    total: int  # runs in the plan
    kept: int  # rows already there (--resume)
    done: int  # rows in runs.csv at the end
    errors: int  # runs that failed (rows with an error)
    passed: int  # runs that met every limit
    lost: list[int]  # runs whose batch was lost (not in the table)
    elapsed: float  # s, dispatching
    files: list[Path]

    @property
    def failed_limits(self) -> int:
        return self.done - self.errors - self.passed


class _Progress:
    """A line on stderr updated every second: done/total, rate, time left."""

    def __init__(self, total: int, kept: int, enabled: bool) -> None:
        self.total, self.kept, self.done, self.failed = total, kept, kept, 0
        self.enabled = enabled
        self.t0 = time.perf_counter()
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._tty = sys.stderr.isatty()
        self._last, self._when = kept, 0.0
        self._thread = threading.Thread(target=self._loop, daemon=True)

    def start(self) -> None:
        """The clock starts now (the cluster is up)."""
        self.t0 = time.perf_counter()
        if self.enabled:
            self._thread.start()

    def update(self, failed: bool) -> None:
        with self._lock:
            self.done += 1
            self.failed += failed

    def line(self) -> str:
        elapsed = time.perf_counter() - self.t0
        new = self.done - self.kept
        rate = new / elapsed if elapsed > 0 else 0.0
        left = self.total - self.done
        eta = _clock(left / rate) if rate > 0 else "?"
        pct = 100.0 * self.done / self.total if self.total else 100.0
        return (f"sweep: {self.done}/{self.total} runs ({pct:.0f} %), {self.failed} failed, "
                f"{rate * 3600:.0f} runs/h, elapsed {_clock(elapsed)}, left {eta}")

    def _print(self, final: bool = False) -> None:
        with self._lock:
            text, done = self.line(), self.done
        # on a terminal the line is redrawn every second; in a log, a line when a run
        # finished (at most every second) and every 30 s regardless
        now = time.perf_counter()
        if not (self._tty or done != self._last or (now - self._when >= 30.0 and not final)):
            return
        self._last, self._when = done, now
        end = "\n" if final or not self._tty else ""
        print(("\r" if self._tty else "") + text + end, file=sys.stderr, end="", flush=True)

    def _loop(self) -> None:
        while not self._stop.wait(1.0):
            self._print()

    def stop(self) -> None:
        if self.enabled:
            self._stop.set()
            if self._thread.is_alive():
                self._thread.join()
            self._print(final=True)


def _clock(seconds: float) -> str:
    s = int(round(seconds))
    return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}"


def _check_disk(out: Path, plan: SweepPlan, pending: int, workers: int) -> None:
    """Refuse a sweep whose table, figures and workers' FMU copies do not fit."""
    row = 12 + 24 * len(plan.names) + 30 * (len(plan.labels) + len(plan.limits)) + 200
    need = pending * row * 2 + 20e6  # the table (written twice at the end), figures
    free = shutil.disk_usage(_existing(out)).free
    if need > free:
        raise SweepError(f"--out {out}: the sweep needs about {need / 1e6:.0f} MB there "
                         f"({pending} rows) but {free / 1e6:.0f} MB are free")
    system = Path(plan.task.system)
    size = sum(p.stat().st_size for p in system.rglob("*") if p.is_file()) \
        if system.is_dir() else system.stat().st_size
    tmp_need = 5 * size * max(1, workers)  # each worker process extracts the FMUs once
    tmp = tempfile.gettempdir()
    tmp_free = shutil.disk_usage(tmp).free
    if tmp_need > tmp_free:
        raise SweepError(f"the {workers} workers need about {tmp_need / 1e6:.0f} MB in {tmp} "
                         f"for their FMUs but {tmp_free / 1e6:.0f} MB are free")


def _existing(path: Path) -> Path:
    path = path.resolve()
    while not path.exists():
        path = path.parent
    return path


def connect(workers: int | None = None, scheduler: str | None = None) -> tuple:
    """A Dask client: on an existing scheduler, or on a new LocalCluster of `workers`
    single-threaded processes (default one per core).  Returns (client, cluster or
    None)."""
    import logging

    from distributed import Client, LocalCluster

    if scheduler is not None:
        if workers is not None:
            raise SweepError("--workers and --scheduler: the cluster has its own workers")
        addr = check_address(scheduler)
        try:
            return Client(addr, timeout="5s"), None
        except (OSError, TimeoutError) as exc:
            raise SweepError(f"--scheduler {scheduler}: cannot reach it ({exc})") from None
    n = (os.cpu_count() or 1) if workers is None else workers
    if not 1 <= n <= MAX_WORKERS:
        raise SweepError(f"--workers {n}: must be between 1 and {MAX_WORKERS}")
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                           dashboard_address=None, silence_logs=logging.ERROR)
    try:
        client = Client(cluster)
        # Ctrl-C reaches the whole process group: this process stops the sweep and its
        # own workers, which need not print their tracebacks
        client.register_plugin(_make_sigint_plugin())
        return client, cluster
    except BaseException:
        cluster.close()
        raise


def _ignore_sigint() -> None:
    import signal

    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)


def _make_sigint_plugin() -> object:
    """A WorkerPlugin that makes the workers of our own LocalCluster (restarted ones
    too) ignore SIGINT."""
    from distributed.diagnostics.plugin import WorkerPlugin

    class IgnoreSigint(WorkerPlugin):
        name = "maglev-sweep-ignore-sigint"

        def setup(self, worker: object) -> None:
            _ignore_sigint()

    return IgnoreSigint()


_ADDRESS = re.compile(r"^(?:(tcp|tls)://)?(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.-]+):(\d+)$")


def check_address(text: str) -> str:
    """``tcp://HOST:PORT`` (``tls://`` too; ``HOST:PORT`` is read as tcp)."""
    m = _ADDRESS.match(text.strip())
    if not m or not 1 <= int(m.group(3)) <= 65535:
        raise SweepError(f"--scheduler {text!r}: write tcp://HOST:PORT")
    return f"{m.group(1) or 'tcp'}://{m.group(2)}:{m.group(3)}"


def _batch_size(pending: int, slots: int) -> int:
    """Runs per task: up to 8, while every worker thread still gets 32 tasks or more, so
    that the last tasks leave a worker idle for a small share of the sweep only (a run
    of a second costs the scheduler a few milliseconds: one run per task is cheap)."""
    return max(1, min(8, pending // (32 * max(1, slots))))


def execute(plan: SweepPlan, out: str | Path, client: object = None,
            workers: int | None = None, scheduler: str | None = None, resume: bool = False,
            batch: int | None = None, progress: bool = True, plots: bool = True,
            on_row: Callable[[dict], None] | None = None) -> SweepReport:
    """Run the plan into `out` on `client` (or a new one: `connect(workers,
    scheduler)`), then write the figures and the summary."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise SweepError(f"--out {out}: exists and is not a folder")
    if batch is not None and not 1 <= batch <= 10_000:
        raise SweepError(f"--batch {batch}: must be between 1 and 10000")
    table = RunsTable(out / RUNS_CSV, plan.columns)
    kept = table.load(plan, resume)
    pending = [k for k in range(len(plan.runs)) if k not in table.rows]
    n_local = (os.cpu_count() or 1) if workers is None else workers
    _check_disk(out, plan, len(pending), 1 if scheduler or client else n_local)
    own, cluster = client is None and bool(pending), None
    if own:  # before anything is written: a cluster that cannot be had leaves no trace
        client, cluster = connect(workers, scheduler)
    lost: list[int] = []
    elapsed = 0.0
    try:
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise SweepError(f"--out {out}: cannot make the folder ({exc.strerror})") from None
        table.start()
        _write_manifest(plan, out)
        bar = _Progress(len(plan.runs), kept, progress)
        bar.failed = table.count("error")
        t0 = time.perf_counter()
        try:
            if pending:
                lost = _dispatch(plan, client, pending, table, bar, batch, on_row)
            elapsed = time.perf_counter() - t0
        finally:
            bar.stop()
            table.close()
    finally:
        if own:
            client.close()
            if cluster is not None:
                cluster.close()
    rows = table.rows
    errors, passed = table.count("error"), table.count("pass")
    files = [out / RUNS_CSV, out / MANIFEST]
    parsed = parse_rows(plan, [dict(zip(plan.columns, c, strict=True))
                               for _, c in sorted(rows.items())])
    if plots and parsed:
        files += write_figures(plan, parsed, out)
    files.append(write_summary(plan, parsed, out, lost))
    return SweepReport(out, len(plan.runs), kept, len(rows), errors, passed, lost, elapsed,
                       files)


def _dispatch(plan: SweepPlan, client: object, pending: list[int], table: RunsTable,
              bar: _Progress, batch: int | None, on_row: Callable[[dict], None] | None
              ) -> list[int]:
    from distributed import as_completed

    slots = sum(client.nthreads().values())
    if not slots:
        raise SweepError("the cluster has no workers")
    try:
        checks = client.run(_worker_check, plan.task.system)
    except Exception as exc:  # e.g. maglev_cosim not importable there
        raise SweepError(f"the workers cannot run the sweep: {type(exc).__name__}: "
                         f"{exc}") from None
    problems = {w: why for w, why in checks.items() if why}
    if problems:
        w, why = next(iter(problems.items()))
        raise SweepError(f"worker {w}: {why} (the workers need the system at the same path)")
    size = batch or _batch_size(len(pending), slots)
    chunks = [pending[k:k + size] for k in range(0, len(pending), size)]
    token = uuid.uuid4().hex[:12]
    futures, chunk_of = {}, {}
    bar.start()
    try:
        for k, chunk in enumerate(chunks):
            f = client.submit(run_batch, plan.task, [(i, plan.runs[i]) for i in chunk],
                              key=f"maglev-sweep-{token}-{k}", retries=RETRIES, pure=False)
            futures[f.key], chunk_of[f.key] = f, chunk
        lost = []
        done = as_completed(list(futures.values()))
        for f in done:
            futures.pop(f.key, None)
            try:
                rows = f.result()
            except Exception as exc:  # the batch is lost for good (e.g. KilledWorker)
                chunk = chunk_of[f.key]
                lost += [i for i in chunk if i not in table.rows]
                print(f"sweep: runs {chunk[0]}..{chunk[-1]} lost: {type(exc).__name__}: "
                      f"{exc}", file=sys.stderr)
                continue
            finally:
                f.release()  # its rows need not stay in the cluster's memory
            for row in rows:
                if table.append(row_cells(plan, row)):
                    bar.update(bool(row["error"]))
                    if on_row is not None:
                        on_row(row)
        return sorted(set(lost) - set(table.rows))
    except BaseException:
        client.cancel(list(futures.values()), force=True)
        raise


def _write_manifest(plan: SweepPlan, out: Path) -> None:
    t = plan.task
    doc = {"scenario": plan.scenario_arg, "scenario_name": t.scenario.name,
           "system": t.system, "ssp": plan.ssp_arg, "sets": t.sets,
           "stop_time": t.stop_time, "output_interval": t.output_interval, "mode": t.mode,
           "step_sizes": t.step_sizes, "base_step": t.base_step,
           "vary": [{"name": a.name, "values": a.values, "given": a.text} for a in plan.axes],
           "sample": [{"name": s.name, "kind": s.kind, "given": s.text} for s in plan.sampled],
           "samples": plan.samples, "seed": plan.seed, "lhs": plan.lhs,
           "runs": len(plan.runs), "columns": plan.columns,
           "metrics": {k: {"unit": plan.units[k], **plan.limits.get(k, {})}
                       for k in plan.labels}}
    (out / MANIFEST).write_text(json.dumps(doc, indent=2) + "\n")


# --------------------------------------------------------- figures and summary
def parse_rows(plan: SweepPlan, rows: list[dict[str, str]]) -> list[dict]:
    """runs.csv rows as numbers: run, params, values (None: not computed), passes,
    result, error."""
    out = []
    for r in rows:
        values, passes = {}, {}
        for label in plan.labels:
            cell = r[label]
            values[label] = float(cell) if cell else None
            if label in plan.limits:
                passes[label] = {"pass": True, "fail": False}.get(r[f"{label}_pass"])
        out.append({"run": int(r["run"]),
                    "params": {n: (int(r[n]) if n in plan.integer else float(r[n]))
                               for n in plan.names},
                    "values": values, "passes": passes, "result": r["result"],
                    "error": r["error"], "wall_s": float(r["wall_s"])})
    return out


def _pyplot() -> object:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _label(plan: SweepPlan, name: str) -> str:
    unit = plan.units.get(name, "")
    return f"{name} [{unit}]" if unit else name


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name)


def write_figures(plan: SweepPlan, rows: list[dict], out: Path) -> list[Path]:
    """Metric against the parameter (one varied), a pass/fail map (two or more), and
    histograms with the limits (sampled)."""
    plt = _pyplot()
    files = []
    varied = [a for a in plan.axes if len(a.values) > 1]
    ok = [r for r in rows if r["result"] != "error"]
    labels = [k for k in plan.labels if any(_usable(r["values"][k]) for r in ok)]
    if len(varied) == 1 and labels:
        files.append(_plot_vs(plt, plan, varied[0], ok, labels, out))
    if len(varied) >= 2:
        files.append(_plot_map(plt, plan, varied, rows, out))
    if plan.sampled and labels:
        files.append(_plot_hist(plt, plan, ok, labels, out))
    return files


def _usable(x: float | None) -> bool:
    return x is not None and math.isfinite(x)


def _grid_axes(plt: object, n: int, w: float = 4.2, h: float = 3.2, **kw: object) -> tuple:
    cols = min(3, n)
    rows = math.ceil(n / cols)
    fig, ax = plt.subplots(rows, cols, figsize=(w * cols, h * rows), squeeze=False, **kw)
    for a in ax.flat[n:]:
        a.set_visible(False)
    return fig, list(ax.flat[:n])


def _limit_lines(a: object, plan: SweepPlan, label: str, vertical: bool) -> None:
    line = a.axvline if vertical else a.axhline
    for key in ("min", "max"):
        x = plan.limits.get(label, {}).get(key)
        if x is not None:
            line(x, color="tab:red", ls="--", lw=1.2, label=f"{key} {x:.4g}")


def _plot_vs(plt: object, plan: SweepPlan, axis: Axis, rows: list[dict],
             labels: list[str], out: Path) -> Path:
    fig, axes = _grid_axes(plt, len(labels))
    for a, label in zip(axes, labels, strict=True):
        pts = [(r["params"][axis.name], r["values"][label], r["passes"].get(label))
               for r in rows if _usable(r["values"][label])]
        good = [(x, y) for x, y, p in pts if p is not False]
        bad = [(x, y) for x, y, p in pts if p is False]
        if good:
            a.plot(*zip(*good, strict=True), "o", color="tab:blue", ms=4, label="pass")
        if bad:
            a.plot(*zip(*bad, strict=True), "x", color="tab:red", ms=6, label="fail")
        if plan.samples == 1:  # a line through the grid
            xs = sorted(pts)
            a.plot([p[0] for p in xs], [p[1] for p in xs], "-", color="0.6", lw=0.8)
        _limit_lines(a, plan, label, vertical=False)
        a.set_xlabel(_label(plan, axis.name))
        a.set_ylabel(_label(plan, label))
        if axis.name in plan.integer:
            a.set_xticks(axis.values)
        a.grid(True, alpha=0.3)
        a.legend(fontsize="x-small")
    fig.suptitle(f"{plan.task.scenario.name}: metrics against {axis.name}")
    fig.tight_layout()
    path = out / f"metrics_vs_{_safe(axis.name)}.png"
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def _plot_map(plt: object, plan: SweepPlan, varied: list[Axis], rows: list[dict],
              out: Path) -> Path:
    import numpy as np

    ax_x, ax_y, rest = varied[0], varied[1], varied[2:]
    combos = list(itertools.product(*[a.values for a in rest])) if rest else [()]
    if len(combos) > 6:  # too many panels: pooled
        combos, rest = [()], []
    fig, axes = _grid_axes(plt, len(combos), 5.0, 4.2, layout="constrained")
    xi = {v: k for k, v in enumerate(ax_x.values)}
    yi = {v: k for k, v in enumerate(ax_y.values)}
    image = None
    for k, (a, combo) in enumerate(zip(axes, combos, strict=True)):
        n_pass = np.zeros((len(ax_y.values), len(ax_x.values)))
        n_done = np.zeros_like(n_pass)
        n_err = np.zeros_like(n_pass)
        for r in rows:
            p = r["params"]
            if any(p[ax.name] != v for ax, v in zip(rest, combo, strict=True)):
                continue
            i, j = yi[p[ax_y.name]], xi[p[ax_x.name]]
            if r["result"] == "error":
                n_err[i, j] += 1
            else:
                n_done[i, j] += 1
                n_pass[i, j] += r["result"] == "pass"
        with np.errstate(invalid="ignore", divide="ignore"):
            rate = np.where(n_done > 0, n_pass / n_done, np.nan)
        image = a.imshow(rate, origin="lower", cmap="RdYlGn", vmin=0.0, vmax=1.0,
                         aspect="auto")
        if rate.size <= 400:
            for i in range(rate.shape[0]):
                for j in range(rate.shape[1]):
                    text = "err" if n_done[i, j] == 0 and n_err[i, j] else (
                        "" if np.isnan(rate[i, j]) else f"{rate[i, j]:.0%}"
                        if plan.samples > 1 else ("pass" if rate[i, j] == 1 else "fail"))
                    a.text(j, i, text, ha="center", va="center", fontsize=7)
        a.set_xticks(range(len(ax_x.values)), [f"{v:.4g}" for v in ax_x.values],
                     rotation=45, fontsize=7)
        a.set_yticks(range(len(ax_y.values)), [f"{v:.4g}" for v in ax_y.values], fontsize=7)
        a.set_xlabel(_label(plan, ax_x.name))
        if k % 3 == 0:
            a.set_ylabel(_label(plan, ax_y.name))
        a.set_title(", ".join(f"{ax.name} = {v:g}" for ax, v in zip(rest, combo, strict=True))
                    or ("pass rate" if plan.samples > 1 or len(varied) > 2 else "pass/fail"),
                    fontsize=9)
    if image is not None:
        fig.colorbar(image, ax=axes, shrink=0.8, label="share of runs within every limit")
    fig.suptitle(f"{plan.task.scenario.name}: runs meeting every limit")
    path = out / "pass_map.png"
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def _plot_hist(plt: object, plan: SweepPlan, rows: list[dict], labels: list[str],
               out: Path) -> Path:
    fig, axes = _grid_axes(plt, len(labels))
    for a, label in zip(axes, labels, strict=True):
        xs = [r["values"][label] for r in rows if _usable(r["values"][label])]
        # the bins span the limits too, so that data far inside them still shows
        ends = xs + [x for x in plan.limits.get(label, {}).values() if x is not None]
        lo, hi = min(ends), max(ends)
        a.hist(xs, bins=min(40, max(5, int(math.sqrt(len(xs))))), color="tab:blue",
               alpha=0.8, range=(lo, hi) if hi > lo else None)
        _limit_lines(a, plan, label, vertical=True)
        passes = [r["passes"].get(label) for r in rows if r["passes"].get(label) is not None]
        rate = f", {sum(passes) / len(passes):.1%} pass" if passes else ""
        a.set_title(f"{label}{rate}", fontsize=9)
        a.set_xlabel(_label(plan, label))
        a.set_ylabel("runs")
        a.grid(True, alpha=0.3)
        if label in plan.limits:
            a.legend(fontsize="x-small")
    fig.suptitle(f"{plan.task.scenario.name}: {len(rows)} runs")
    fig.tight_layout()
    path = out / "histograms.png"
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def reproduce_command(plan: SweepPlan, params: dict) -> str:
    """The `maglev-cosim run` command of one run."""
    t = plan.task
    cmd = ["maglev-cosim", "run", plan.scenario_arg]
    if plan.ssp_arg:
        cmd += ["--ssp", plan.ssp_arg]
    for k, v in {**t.sets, **params}.items():
        cmd += ["--set", f"{k}={_fmt(v)}"]
    if t.stop_time is not None:
        cmd += ["--stop-time", repr(t.stop_time)]
    if t.output_interval is not None:
        cmd += ["--output-interval", repr(t.output_interval)]
    for comp, dt in (t.step_sizes or {}).items():
        cmd += ["--step", f"{comp}={dt!r}"]
    if t.base_step is not None:
        cmd += ["--base-step", repr(t.base_step)]
    if t.mode != "default":
        cmd += ["--mode", t.mode]
    return shlex.join(cmd)


def _violation(value: float | None, lim: dict) -> float | None:
    """How far past its limits a value is (negative: the margin left); NaN counts as
    the worst."""
    if value is None:
        return None
    if math.isnan(value):
        return math.inf
    v = -math.inf
    if lim.get("max") is not None:
        v = max(v, value - lim["max"])
    if lim.get("min") is not None:
        v = max(v, lim["min"] - value)
    return v


def worst_cases(plan: SweepPlan, rows: list[dict]) -> dict[str, dict]:
    """label -> the run furthest past (or nearest to) each limited metric's limits."""
    out = {}
    for label, lim in plan.limits.items():
        cands = [(v, r) for r in rows if r["result"] != "error"
                 and (v := _violation(r["values"][label], lim)) is not None]
        if not cands:
            continue
        v, r = max(cands, key=lambda c: (c[0], -c[1]["run"]))
        passes = [r2["passes"][label] for r2 in rows if r2["passes"].get(label) is not None]
        out[label] = {"run": r["run"], "value": r["values"][label], "violation": v,
                      "params": r["params"], "pass": r["passes"].get(label),
                      "pass_rate": sum(passes) / len(passes) if passes else None,
                      "command": reproduce_command(plan, r["params"])}
    return out


def write_summary(plan: SweepPlan, rows: list[dict], out: Path, lost: list[int]) -> Path:
    """DIR/summary.txt: pass rate, worst case per limited metric, errors."""
    scn = plan.task.scenario
    done = [r for r in rows if r["result"] != "error"]
    errors = [r for r in rows if r["result"] == "error"]
    passed = [r for r in done if r["result"] == "pass"]
    t = plan.task
    setting = [f"system {t.system}"]
    if t.sets:
        setting.append("--set " + " ".join(f"{k}={_fmt(v)}" for k, v in t.sets.items()))
    if t.stop_time is not None:
        setting.append(f"stop time {t.stop_time:g} s")
    lines = [f"Sweep of {scn.name}: {scn.description}", ", ".join(setting),
             plan.describe(), ""]
    missing = len(plan.runs) - len(rows)
    lines.append(f"runs: {len(rows)} of {len(plan.runs)} in {RUNS_CSV}"
                 + (f" ({missing} not run: --resume to complete)" if missing else "")
                 + f"; {len(errors)} failed with an error")
    if done:
        lines.append(f"pass rate (every limit met): {len(passed)}/{len(done)} = "
                     f"{100.0 * len(passed) / len(done):.1f} % of the completed runs")
    lines.append("")
    worst = worst_cases(plan, rows)
    if worst:
        lines.append("worst case per limited metric:")
    for label, w in worst.items():
        lim = plan.limits[label]
        unit = plan.units.get(label, "")
        bounds = " and ".join(x for x in (
            f">= {lim['min']:.6g}" if lim.get("min") is not None else "",
            f"<= {lim['max']:.6g}" if lim.get("max") is not None else "") if x)
        rate = "" if w["pass_rate"] is None else f"; {100 * w['pass_rate']:.1f} % of runs pass"
        verdict = {True: "pass", False: "FAIL", None: "n/a"}[w["pass"]]
        lines += [f"  {label} (limit {bounds} {unit}{rate})".replace("  )", ")"),
                  f"    worst: {w['value']:.6g} {unit} ({verdict}) in run {w['run']}: "
                  + ", ".join(f"{k} = {_fmt(v)}" for k, v in w["params"].items()),
                  f"    reproduce: {w['command']}"]
    if errors:
        lines += ["", f"runs that failed ({len(errors)}; the first ones):"]
        for r in errors[:10]:
            lines += [f"  run {r['run']} ("
                      + ", ".join(f"{k} = {_fmt(v)}" for k, v in r["params"].items())
                      + f"): {r['error'][:300]}",
                      f"    reproduce: {reproduce_command(plan, r['params'])}"]
    if lost:
        lines += ["", f"{len(lost)} runs lost with their workers (not in {RUNS_CSV}; "
                      f"--resume runs them): {', '.join(map(str, lost[:20]))}"
                      + (" ..." if len(lost) > 20 else "")]
    path = out / SUMMARY
    path.write_text("\n".join(lines) + "\n")
    return path


# ---------------------------------------------------------------- command line
def add_parser(subparsers: object) -> argparse.ArgumentParser:
    """Add the `sweep` subcommand to `subparsers` (argparse); it calls
    `run_sweep_command`."""
    p = subparsers.add_parser(
        "sweep", help="run a scenario over a parameter grid and/or samples, on Dask",
        description="Run a scenario over a grid (--vary) and/or random samples (--sample) "
                    "of parameters on a Dask cluster: DIR/runs.csv, figures, summary.txt.",
        epilog="exit status: 0 every run completed (with --check: and met every limit), "
               "1 runs failed or were lost (with --check: or missed a limit), 2 the input "
               "cannot be used, 130 interrupted (--resume continues)")
    p.add_argument("scenario", help="library name or path to a .toml file")
    p.add_argument("--vary", action="append", default=[],
                   metavar="COMP.VAR=START:STOP:COUNT",
                   help="a grid axis, both ends included (or COMP.VAR=V1,V2,...); several "
                        "make a full grid")
    p.add_argument("--sample", action="append", default=[],
                   metavar="COMP.VAR=normal(MU,SIGMA)|uniform(A,B)|table(FILE.csv[,COLUMN])",
                   help="a sampled parameter (crossed with the grid)")
    p.add_argument("--samples", default=None, metavar="N",
                   help=f"draws per grid point (default {DEFAULT_SAMPLES} with --sample)")
    p.add_argument("--seed", default="0", metavar="S", help="seed of the draws (default 0)")
    p.add_argument("--lhs", action="store_true",
                   help="draw the normal and uniform samples on a Latin hypercube")
    p.add_argument("--set", action="append", default=[], metavar="COMP.VAR=VALUE",
                   help="a fixed override for every run")
    p.add_argument("--ssp", default=None, help="system (default the scenario's, else "
                                               "build/EMSVehicle.ssp)")
    p.add_argument("--stop-time", default=None, metavar="SECONDS")
    p.add_argument("--output-interval", default=None, metavar="SECONDS")
    p.add_argument("--step", action="append", default=[], metavar="COMP=SECONDS")
    p.add_argument("--base-step", default=None, metavar="SECONDS")
    p.add_argument("--mode", default="default", choices=MODES)
    p.add_argument("--out", default=DEFAULT_OUT, metavar="DIR",
                   help=f"output folder (default {DEFAULT_OUT})")
    p.add_argument("--workers", default=None, metavar="N",
                   help="worker processes of the local cluster (default one per core)")
    p.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT",
                   help="run on this existing Dask cluster instead")
    p.add_argument("--batch", default=None, metavar="K",
                   help="runs per Dask task (default: up to 8, at least 32 tasks per worker)")
    p.add_argument("--resume", action="store_true",
                   help="continue the sweep in DIR: keep its rows, run the others")
    p.add_argument("--check", action="store_true",
                   help="exit with status 1 when a run misses a limit")
    p.add_argument("--no-plot", action="store_true")
    p.add_argument("--quiet", action="store_true", help="no progress line")
    p.set_defaults(func=run_sweep_command)
    return p


def _pairs(items: list[str], what: str) -> dict[str, float]:
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip() or not value.strip():
            raise SweepError(f"{what} {item!r}: write NAME=VALUE")
        out[key.strip()] = _finite(value, f"{what} {item}")
    return out


def _seconds(text: str | None, what: str) -> float | None:
    if text is None:
        return None
    x = _finite(text, what)
    if not x > 0:
        raise SweepError(f"{what} {text!r}: must be a positive number of seconds")
    return x


def plan_from_args(args: argparse.Namespace) -> SweepPlan:
    """The sweep the command line asks for, checked."""
    return plan_sweep(
        args.scenario, ssp=args.ssp, vary=args.vary, sample=args.sample,
        samples=None if args.samples is None else _whole(args.samples, "--samples", 1,
                                                           MAX_RUNS),
        seed=_whole(args.seed, "--seed", 0, 2**63 - 1), lhs=args.lhs,
        sets=_pairs(args.set, "--set"), stop_time=_seconds(args.stop_time, "--stop-time"),
        output_interval=_seconds(args.output_interval, "--output-interval"),
        mode=args.mode, step_sizes=_pairs(args.step, "--step") or None,
        base_step=_seconds(args.base_step, "--base-step"))


def run_sweep_command(args: argparse.Namespace) -> int:
    """`maglev-cosim sweep`: 0 every run completed (with --check: and passed), 1 runs
    failed or were lost (or, with --check, missed a limit), 130 interrupted; bad input
    raises SweepError (a UserError)."""
    plan = plan_from_args(args)
    workers = None if args.workers is None else _whole(args.workers, "--workers", 1,
                                                       MAX_WORKERS)
    if args.scheduler is not None:
        check_address(args.scheduler)
        if workers is not None:
            raise SweepError("--workers and --scheduler: the cluster has its own workers")
    batch = None if args.batch is None else _whole(args.batch, "--batch", 1, 10_000)
    print(f"sweep of {plan.task.scenario.name}: {plan.describe()}", file=sys.stderr)
    for note in plan.notes:
        print(f"  {note}", file=sys.stderr)
    try:
        report = execute(plan, args.out, workers=workers, scheduler=args.scheduler,
                         resume=args.resume, batch=batch, progress=not args.quiet,
                         plots=not args.no_plot)
    except KeyboardInterrupt:
        print(f"\nsweep interrupted: the finished runs are in {Path(args.out) / RUNS_CSV}; "
              "run the same command with --resume to complete it", file=sys.stderr)
        return 130
    print((report.out / SUMMARY).read_text())
    for f in report.files:
        print(f"wrote {f}")
    if report.errors or report.lost or report.done < report.total:
        return 1
    return 1 if args.check and report.failed_limits else 0


def main(argv: Sequence[str] | None = None) -> int:
    """`python -m maglev_cosim.ems.sweep SCENARIO ...`, the same as `maglev-cosim sweep`."""
    ap = argparse.ArgumentParser(prog="maglev-cosim")
    sub = ap.add_subparsers(dest="command", required=True)
    add_parser(sub)
    args = ap.parse_args(["sweep", *(argv if argv is not None else sys.argv[1:])])
    try:
        return args.func(args)
    except UserError as exc:
        print(f"maglev-cosim: {exc}", file=sys.stderr)
        return 2
    except MaglevError as exc:
        print(f"maglev-cosim: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    from maglev_cosim.ems.sweep import main as _main  # the module's own cache, not __main__'s

    sys.exit(_main())
