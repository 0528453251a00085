"""Scenarios as data: one TOML file each in ``scenarios/``, validated on load.

Schema (every key but `description` optional; see README "Writing a scenario"):

```toml
description = "what it shows"        # one line
source = "where it comes from"       # paper, reference, a test of a real carrier
limits_note = "what it cannot show"  # its limits
system = "build/EMSVehicle.ssp"      # relative to the current folder; default the built one
stop_time = 3.0                      # s
output_interval = 2e-4               # s
record = ["Plant.gap_meas[*]"]       # patterns, recorded beside the standard columns
[parameters]                         # overrides: parameters, unconnected inputs' starts
"Plant.M" = 220.0
[[events]]                           # at `time`, set `target` to `value`
time = 1.5
target = "Plant.m_load"
value = 50.0
[[signals]]                          # drive an unconnected input
target = "Plant.F_ext"
type = "step"                        # step | ramp | sine | table | noise
time = 1.5
value = 490.5
[metrics.peak_error]                 # a label; `metric` names one of maglev_cosim.ems.metrics
metric = "gap_error_peak"
start = 1.5                          # the metric's options ...
target = 5e-3
max = 1e-3                           # ... and its pass limits: max and/or min
```

Signal keys: step (`time`, `value`, `initial`); ramp (`start`, `stop`, `value`,
`initial`); sine (`amplitude`, `frequency` [Hz], `phase` [rad], `offset`, `start`);
table (`times` and `values`, or `csv` = a file with columns time,value relative to
the scenario file; `interpolation` = "linear" (piecewise-linear) or "hold");
noise (`rms`, `bandwidth` [Hz], `seed`, `sample_period` [s, default the
component's step], `offset`, `start`).  Errors name the file, the key and the value.
"""

from __future__ import annotations

import csv
import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from ..cosim import signals as sig
from ..cosim.master import Simulation
from ..errors import UserError
from .metrics import METRICS
from .system import OPTIONAL_INPUTS, PROJECT, STOP_TIME

LIBRARY = PROJECT / "scenarios"
OUTPUT_INTERVAL = 2e-4  # s, the default output interval


class ScenarioError(UserError):
    """A scenario file that cannot be used: names the file, the key and the value."""


_TOP = {"name", "description", "source", "limits_note", "system", "stop_time",
        "output_interval", "record", "parameters", "events", "signals", "metrics"}
_SIGNAL_KEYS = {
    "step": {"time", "value", "initial"},
    "ramp": {"start", "stop", "value", "initial"},
    "sine": {"amplitude", "frequency", "phase", "offset", "start"},
    "table": {"times", "values", "csv", "interpolation"},
    "noise": {"rms", "bandwidth", "seed", "sample_period", "offset", "start"},
}


@dataclass
class SignalSpec:
    target: str
    type: str
    options: dict

    def build(self, step_size: float) -> sig.Signal:
        """The signal; a noise signal samples at the component's step unless told."""
        o = dict(self.options)
        if self.type == "step":
            return sig.Step(o["time"], o["value"], o.get("initial", 0.0))
        if self.type == "ramp":
            return sig.Ramp(o["start"], o["stop"], o["value"], o.get("initial", 0.0))
        if self.type == "sine":
            return sig.Sine(o["amplitude"], o["frequency"], o.get("phase", 0.0),
                            o.get("offset", 0.0), o.get("start", 0.0))
        if self.type == "table":
            return sig.Table(o["times"], o["values"], o.get("interpolation", "linear"))
        return sig.Noise(o["rms"], o["bandwidth"], o.get("sample_period", step_size),
                         o.get("seed", 0), o.get("offset", 0.0), o.get("start", 0.0))


@dataclass
class Scenario:
    name: str
    path: Path | None
    description: str = ""
    source: str = ""
    limits_note: str = ""
    system: Path | None = None
    stop_time: float = STOP_TIME
    output_interval: float = OUTPUT_INTERVAL
    record: list[str] = field(default_factory=list)
    parameters: dict[str, float] = field(default_factory=dict)
    events: list[sig.Event] = field(default_factory=list)
    signals: list[SignalSpec] = field(default_factory=list)
    metrics: dict[str, dict] = field(default_factory=dict)  # label -> metric and options
    limits: dict[str, dict] = field(default_factory=dict)  # label -> {"max": ..}

    @property
    def last_event(self) -> float:
        """The time of the last thing the scenario does (events, signal changes)."""
        times = [e.time for e in self.events]
        for s in self.signals:
            o = s.options
            times += [float(o[k]) for k in ("time", "stop", "start") if k in o]
            if "times" in o:
                times.append(float(o["times"][-1]))
        return max(times, default=0.0)

    def input_signals(self, sim: Simulation) -> list[sig.InputSignal]:
        out = []
        for s in self.signals:
            comp, _, var = s.target.partition(".")
            step = sim.step_sizes.get(comp, sim.base_step)
            try:
                out.append(sig.InputSignal(comp, var, s.build(step)))
            except UserError as exc:
                raise ScenarioError(f"{self.where()}: signal {s.target}: {exc}") from None
        return out

    def where(self) -> str:
        return str(self.path) if self.path is not None else f"scenario {self.name}"


def _number(where: str, key: str, value: object, positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ScenarioError(f"{where}: {key} = {value!r} is not a number")
    if not math.isfinite(value):
        raise ScenarioError(f"{where}: {key} = {value!r} is not finite")
    if positive and not value > 0:
        raise ScenarioError(f"{where}: {key} = {value!r} must be positive")
    return float(value)


def _target(where: str, key: str, value: object) -> str:
    if not isinstance(value, str) or "." not in value or value.startswith(".") \
            or value.endswith("."):
        raise ScenarioError(f"{where}: {key} = {value!r}: write Component.variable")
    return value


def _unknown(where: str, table: str, keys: set[str], allowed: set[str]) -> None:
    extra = sorted(keys - allowed)
    if extra:
        raise ScenarioError(f"{where}: unknown key {table}{extra[0]!r} (allowed: "
                            f"{', '.join(sorted(allowed))})")


def _read_csv_table(where: str, key: str, base: Path, name: object) -> tuple[list, list]:
    if not isinstance(name, str):
        raise ScenarioError(f"{where}: {key} = {name!r} is not a file name")
    path = (base / name) if not Path(name).is_absolute() else Path(name)
    try:
        with path.open(newline="") as f:
            rows = [r for r in csv.reader(f) if r and not r[0].startswith("#")]
    except OSError as exc:
        raise ScenarioError(f"{where}: {key} = {name!r}: cannot read {path}: "
                            f"{exc.strerror}") from None
    if rows and not _is_number(rows[0][0]):
        rows = rows[1:]  # a header
    times, values = [], []
    for k, r in enumerate(rows):
        if len(r) < 2 or not (_is_number(r[0]) and _is_number(r[1])):
            raise ScenarioError(f"{where}: {key} = {name!r}: row {k + 1} {r!r} is not "
                                "time,value")
        times.append(float(r[0]))
        values.append(float(r[1]))
    return times, values


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def parse(doc: dict, name: str, path: Path | None = None) -> Scenario:
    """A scenario from a TOML document (already parsed); every key checked."""
    where = str(path) if path is not None else f"scenario {name}"
    _unknown(where, "", set(doc), _TOP)
    scn = Scenario(name=str(doc.get("name", name)), path=path)
    for key in ("description", "source", "limits_note"):
        if key in doc:
            if not isinstance(doc[key], str):
                raise ScenarioError(f"{where}: {key} = {doc[key]!r} is not text")
            setattr(scn, key, doc[key])
    base = path.parent if path is not None else Path.cwd()
    if "system" in doc:
        if not isinstance(doc["system"], str) or not doc["system"]:
            raise ScenarioError(f"{where}: system = {doc['system']!r} is not a path")
        scn.system = Path(doc["system"])
    if "stop_time" in doc:
        scn.stop_time = _number(where, "stop_time", doc["stop_time"], positive=True)
    if "output_interval" in doc:
        scn.output_interval = _number(where, "output_interval", doc["output_interval"],
                                      positive=True)
    rec = doc.get("record", [])
    if not isinstance(rec, list) or not all(isinstance(r, str) for r in rec):
        raise ScenarioError(f"{where}: record = {rec!r} is not a list of patterns")
    scn.record = [_target(where, f"record[{k}]", r) for k, r in enumerate(rec)]
    params = doc.get("parameters", {})
    if not isinstance(params, dict):
        raise ScenarioError(f"{where}: parameters = {params!r} is not a table")
    for key, value in params.items():
        _target(where, f"parameters.{key}", key)
        scn.parameters[key] = _number(where, f"parameters.{key!r}", value)
    events = doc.get("events", [])
    if not isinstance(events, list):
        raise ScenarioError(f"{where}: events = {events!r} is not a list of tables")
    for k, e in enumerate(events):
        w = f"events[{k}]"
        if not isinstance(e, dict):
            raise ScenarioError(f"{where}: {w} = {e!r} is not a table")
        _unknown(where, f"{w}.", set(e), {"time", "target", "value"})
        for req in ("time", "target", "value"):
            if req not in e:
                raise ScenarioError(f"{where}: {w} has no {req!r}")
        t = _number(where, f"{w}.time", e["time"])
        if t < 0:
            raise ScenarioError(f"{where}: {w}.time = {t!r} s is before the start")
        comp, _, var = _target(where, f"{w}.target", e["target"]).partition(".")
        scn.events.append(sig.Event(t, comp, var, _number(where, f"{w}.value", e["value"])))
    sigs = doc.get("signals", [])
    if not isinstance(sigs, list):
        raise ScenarioError(f"{where}: signals = {sigs!r} is not a list of tables")
    for k, s in enumerate(sigs):
        w = f"signals[{k}]"
        if not isinstance(s, dict):
            raise ScenarioError(f"{where}: {w} = {s!r} is not a table")
        typ = s.get("type")
        if typ not in _SIGNAL_KEYS:
            raise ScenarioError(f"{where}: {w}.type = {typ!r} (one of "
                                f"{', '.join(_SIGNAL_KEYS)})")
        _unknown(where, f"{w}.", set(s), _SIGNAL_KEYS[typ] | {"type", "target"})
        if "target" not in s:
            raise ScenarioError(f"{where}: {w} has no 'target'")
        target = _target(where, f"{w}.target", s["target"])
        opts = {key: v for key, v in s.items() if key not in ("type", "target")}
        if typ == "table":
            if "csv" in opts:
                if "times" in opts or "values" in opts:
                    raise ScenarioError(f"{where}: {w}: give csv or times and values, not both")
                opts["times"], opts["values"] = _read_csv_table(where, f"{w}.csv", base,
                                                                opts.pop("csv"))
            for key in ("times", "values"):
                if not isinstance(opts.get(key), list):
                    raise ScenarioError(f"{where}: {w}.{key} = {opts.get(key)!r} is not a "
                                        "list of numbers")
        else:
            for key, v in opts.items():
                if key == "seed":
                    if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                        raise ScenarioError(f"{where}: {w}.seed = {v!r} must be a whole "
                                            "number >= 0")
                else:
                    _number(where, f"{w}.{key}", v)
        spec = SignalSpec(target, typ, opts)
        try:  # the numbers' own checks (monotonic times, negative noise, ...)
            spec.build(1e-4)
        except UserError as exc:
            raise ScenarioError(f"{where}: {w} ({typ}): {exc}") from None
        required = {"step": ("time", "value"), "ramp": ("start", "stop", "value"),
                    "sine": ("amplitude", "frequency"), "table": (),
                    "noise": ("rms", "bandwidth")}[typ]
        for req in required:
            if req not in opts:
                raise ScenarioError(f"{where}: {w} ({typ}) has no {req!r}")
        scn.signals.append(spec)
    metrics = doc.get("metrics", {})
    if not isinstance(metrics, dict):
        raise ScenarioError(f"{where}: metrics = {metrics!r} is not a table")
    for label, m in metrics.items():
        w = f"metrics.{label}"
        if not isinstance(m, dict):
            raise ScenarioError(f"{where}: {w} = {m!r} is not a table")
        name = m.get("metric", label)
        if name not in METRICS:
            raise ScenarioError(f"{where}: {w}.metric = {name!r} is not a metric (one of "
                                f"{', '.join(sorted(METRICS))})")
        opts = {k: v for k, v in m.items() if k not in ("metric", "max", "min")}
        _unknown(where, f"{w}.", set(opts), set(METRICS[name].options))
        scn.metrics[label] = {"metric": name, **opts}
        lim = {k: _number(where, f"{w}.{k}", m[k]) for k in ("max", "min") if k in m}
        if lim:
            scn.limits[label] = lim
    if any(e.time > scn.stop_time for e in scn.events):
        e = max(scn.events, key=lambda x: x.time)
        raise ScenarioError(f"{where}: event {e.component}.{e.variable} at time = {e.time!r} "
                            f"s is after the stop time {scn.stop_time!r} s")
    return scn


def load(path: str | Path) -> Scenario:
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read it ({exc.strerror})") from None
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: not valid TOML: {exc}") from None
    return parse(doc, path.stem, path)


def library() -> dict[str, Path]:
    """The scenarios in ``scenarios/``, by name."""
    return {p.stem: p for p in sorted(LIBRARY.glob("*.toml"))}


def find(name_or_path: str) -> Scenario:
    """A library scenario by name, or a scenario file by path."""
    lib = library()
    if name_or_path in lib:
        return load(lib[name_or_path])
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.exists():
        return load(p)
    raise ScenarioError(f"scenario {name_or_path!r} is neither in the library "
                        f"({', '.join(lib) or 'empty'}) nor a file")


# ------------------------------------------------------------------------ running
@dataclass
class Outcome:
    """A scenario's run: the result, its metrics against their limits, what ran."""

    scenario: Scenario
    result: object  # maglev_cosim.cosim.result.Result
    metrics: dict[str, dict]  # label -> value, unit, min, max, pass
    settings: dict
    target: float  # the gap command [m]
    complete: bool = True  # ran to its stop time
    # a run that stopped early: {"reason", "message", "time_reached", "component"}
    stopped: dict | None = None
    units: dict[str, str] = field(default_factory=dict)  # of the recorded columns

    @property
    def passed(self) -> bool:
        return self.complete and all(m["pass"] is not False for m in self.metrics.values())

    def summary(self, complete: bool | None = None) -> dict:
        complete = self.complete if complete is None else complete
        out = {"scenario": self.scenario.name, "description": self.scenario.description,
               "complete": complete, "passed": self.passed and complete,
               "settings": self.settings, "metrics": self.metrics,
               "steps": getattr(self.result, "steps", {}),
               "wall_seconds": getattr(self.result, "wall_seconds", None)}
        if self.stopped is not None:
            out["stopped"] = self.stopped
        return out


def matches(pattern: str, name: str) -> bool:
    """`*` matches anything (brackets are literal: 'Plant.gap[*]' is every gap)."""
    return re.fullmatch(re.escape(pattern).replace(r"\*", ".*"), name) is not None


def record_list(scn: Scenario, sim: Simulation) -> list[str]:
    """The standard columns, the scenario's patterns and every driven variable."""
    from .lift import LIFT_RECORD

    names = [f"{c}.{v}" for c, comp in sim.comps.items() for v in comp.fmu.variables]
    extra = ["Plant.gap_mean", "Controller.mode"] + [f"Controller.fault[{n}]" for n in range(1, 5)]
    out = [n for n in LIFT_RECORD + extra if n in names]
    for k, pattern in enumerate(scn.record):
        hits = [n for n in names if matches(pattern, n)]
        if not hits:
            raise ScenarioError(f"{scn.where()}: record[{k}] = {pattern!r} matches no variable")
        out += hits
    if not out:  # not this vehicle: every output
        out = sim.outputs()
    out += [f"{e.component}.{e.variable}" for e in scn.events]
    out += [s.target for s in scn.signals]
    return list(dict.fromkeys(n for n in out if n in names))


def generic(ssp: Path, record: list[str] | None = None) -> Scenario:
    """Any system as its SSP gives it: its default experiment's stop time, its outputs
    (or `record` patterns), every base step."""
    from ..cosim.ssp import read

    if not Path(ssp).exists():
        raise ScenarioError(f"{ssp} not found")
    system = read(ssp)
    if system.stop_time is None:
        raise ScenarioError(f"{ssp}: the system gives no stop time (its DefaultExperiment): "
                            "give --stop-time")
    return Scenario(name=Path(ssp).stem, path=None, system=Path(ssp),
                    description=f"the system {system.name} as its SSP gives it",
                    stop_time=system.stop_time, output_interval=None,
                    record=list(record or []))


def run(scn: Scenario, ssp: str | Path | None = None, engine: str = "internal",
        overrides: dict[str, float] | None = None,
        step_sizes: dict[str, float] | None = None, base_step: float | None = None,
        replace: dict[str, str] | None = None, mode: str = "default",
        stop_time: float | None = None, output_interval: float | None = None,
        progress: object = None, out: str | Path | None = None,
        maps: dict | None = None, strict: bool = False) -> Outcome:
    """Run a scenario in an engine and evaluate its metrics.  Every setting is checked
    before anything runs, and the record must fit in memory (and, with `out`, the
    folder its CSV goes to, on that disk).  A run that stops early (Ctrl-C, an FMU
    failing) raises `maglev_cosim.cosim.master.RunStopped` with `.outcome`, an Outcome
    of the rows so far (`complete` False, no metrics)."""
    from ..cosim import settings as run_settings
    from ..cosim.engines import run_engine
    from ..cosim.master import RunStopped
    from ..errors import CosimError
    from .metrics import METRICS, MetricError, check_limits, compute_all

    system = Path(ssp) if ssp is not None else (scn.system or Path("build") / "EMSVehicle.ssp")
    if not system.exists():
        raise ScenarioError(f"{system} not found; build it first: python build_fmus.py")
    params = {**scn.parameters, **(overrides or {})}
    try:
        sim = Simulation(system, parameters=params, step_sizes=step_sizes,
                         base_step=base_step, replace=replace,
                         mode=mode if engine == "internal" else "default",
                         maps=maps, strict=strict, optional_inputs=OPTIONAL_INPUTS)
    except CosimError as exc:  # the system, an override or a replacement that cannot run
        raise run_settings.SettingsProblems(run_settings.split_problems(str(exc))) from None
    for e in scn.events:
        why = sim.check_drive(e.component, e.variable, "event", True)
        if why:
            raise ScenarioError(f"{scn.where()}: {why}")
    for s in scn.signals:
        comp, _, var = s.target.partition(".")
        why = sim.check_drive(comp, var, "signal", False)
        if why:
            raise ScenarioError(f"{scn.where()}: {why}")
    stop = scn.stop_time if stop_time is None else stop_time
    interval = scn.output_interval if output_interval is None else output_interval
    record = record_list(scn, sim)
    plan = run_settings.run_ticks(sim.system, sim.base_step,
                                  {n: c.ticks for n, c in sim.comps.items()}, stop, interval)
    run_settings.check_record(plan.rows, len(record) + 1, folder=out)
    settings = {"system": str(system), "engine": engine,
                "mode": mode if engine == "internal" else None,
                "overrides": dict(overrides or {}), "parameters": params,
                "step_sizes": sim.step_sizes, "base_step": sim.base_step,
                "start_time": plan.start_time, "stop_time": plan.stop_time,
                "output_interval": interval,
                "replace": {k: str(v) for k, v in (replace or {}).items()}}
    target = float(sim.start_value("Controller.z_cmd")) if "Controller" in sim.comps else \
        math.nan
    try:
        result = run_engine(engine, sim.system, stop_time=stop, record=record,
                            output_interval=interval, parameters=params, replace=replace,
                            mode=mode, progress=progress, sim=sim, events=scn.events,
                            signals=scn.input_signals(sim))
    except RunStopped as exc:
        metrics = {label: {"metric": spec["metric"], "value": None,
                           "unit": METRICS[spec["metric"]].unit,
                           "min": scn.limits.get(label, {}).get("min"),
                           "max": scn.limits.get(label, {}).get("max"), "pass": None,
                           "not_computed": "the run did not complete"}
                   for label, spec in scn.metrics.items()}
        stopped = {"reason": exc.reason, "message": str(exc),
                   "time_reached": exc.time_reached, "component": exc.component}
        # what ran: to the time reached, not the stop time asked for
        ran = {**settings, "stop_time": exc.time_reached, "time_reached": exc.time_reached,
               "stop_time_requested": plan.stop_time}
        exc.outcome = Outcome(scn, exc.result, metrics, ran, target,
                              complete=False, stopped=stopped)
        raise
    except CosimError as exc:  # an override the FMU refuses when it is set
        text = str(exc)
        for key in params:
            comp, _, var = key.partition(".")
            if text.startswith(f"component {comp}: {var} = ") and " refused: " in text:
                why = text.partition(" refused: ")[2]
                raise run_settings.SettingsError(f"override {key} = {params[key]!r} refused: "
                                                 f"{why}") from None
        raise
    specs = dict(scn.metrics)
    values, skipped = {}, {}
    for label, spec in specs.items():
        try:
            values.update(compute_all(result.data, {label: spec}))
        except MetricError as exc:  # e.g. a window the (shortened) run does not reach
            skipped[label] = str(exc)
    checks = check_limits(values, {k: v for k, v in scn.limits.items() if k in values})
    metrics = {}
    for label, spec in specs.items():
        c = checks.get(label, {})
        lim = scn.limits.get(label, {})
        metrics[label] = {"metric": spec["metric"], "value": values.get(label),
                          "unit": METRICS[spec["metric"]].unit,
                          "min": lim.get("min"), "max": lim.get("max"), "pass": c.get("pass"),
                          **({"not_computed": skipped[label]} if label in skipped else {})}
    settings["stop_time"] = float(result.data["time"][-1])  # what ran: the last row
    from ..cosim.transforms import variable_unit

    units = {}
    for key in record:
        comp, _, var = key.partition(".")
        v = sim.comps[comp].fmu.variables.get(var)
        units[key] = (variable_unit(v) or "") if v is not None else ""
    return Outcome(scn, result, metrics, settings, target, units=units)
