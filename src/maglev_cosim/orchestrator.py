"""A fixed-step, multi-rate co-simulation master on FMPy for SSP systems of FMI 2.0 FMUs.

Time runs in integer ticks of the base step: tick n is t = n * base_step (no
accumulated float time).  Component c steps every N_c ticks (its step size over
the base step), from tick n to n + N_c, at every n that is a multiple of N_c.

Transfer semantics (``mode``):

``default``
    A value that a component's step [n, n + N) produces is published at n + N,
    the time it belongs to.  At tick n, every component due to step first gets
    its inputs from the latest published outputs of their sources, then steps.
    So every connection is a sample-and-hold of the source's most recent output
    at or before the destination's step start, and no component ever sees a
    value from its future.  Delays: from a source with step N_s into a
    destination with step N_d, the destination holds over its whole step the
    value the source had at the step's start (the source's output at the
    latest multiple of N_s at or before it).
``libcosim``
    As libcosim's fixed-step algorithm: after each base step, the outputs of
    every component that finished a step at this tick are transferred, but
    only to inputs of components that also finish a step at this tick (between
    a fast and a slow component only at the end of the slow step).
``ecos``
    As ecos: after every base step, every connection is transferred from the
    sources' present outputs (those of their last completed step, which for a
    slow component in mid-step belong to the end of that step).

Recording: at each output instant, an output shows the value of its component's
last step that ended by then (``ecos``: of its last step); a connected input shows
what the component uses from then on.  When the stop time is not a multiple of a
component's step, its last step is shortened to end there.

Nothing here assumes PythonFMU or these three blocks.
"""

from __future__ import annotations

import csv
import math
import sys
import time as _time
from collections.abc import Callable, Iterable, Mapping
from ctypes import c_double, c_int, c_uint
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import ssp
from .fmu import Fmu, FmuError, Instance

MODES = ("default", "libcosim", "ecos")

_FMI_OK, _FMI_WARNING = 0, 1
_STATUS = {0: "OK", 1: "warning", 2: "discard", 3: "error", 4: "fatal", 5: "pending"}


class CosimError(RuntimeError):
    """A system that cannot be set up or run: names the component, variable and value."""


@dataclass
class Result:
    """Recorded variables: `data` is a numpy structured array, `time` first."""

    data: np.ndarray
    steps: dict[str, int]  # doStep calls made per component
    wall_seconds: float  # of the stepping loop only
    fmi_calls: int = 0
    # with run(time_calls=True): {(component, FMI function): [calls, seconds inside]}
    call_times: dict[tuple[str, str], list] | None = None

    def __getitem__(self, name: str) -> np.ndarray:
        return self.data[name]

    @property
    def names(self) -> tuple[str, ...]:
        return self.data.dtype.names

    def to_csv(self, path: str | Path) -> Path:
        path = Path(path)
        with path.open("w", newline="") as f:
            w = csv.writer(f)
            w.writerow(self.names)
            cols = [self.data[n].tolist() for n in self.names]  # Python ints and floats
            for row in zip(*cols, strict=True):
                w.writerow([repr(x) for x in row])
        return path


@dataclass
class _Comp:
    name: str
    fmu: Fmu
    ticks: int
    parameters: dict[str, object] = field(default_factory=dict)
    inst: Instance | None = None


def _fmu_unit(var: object) -> str | None:
    unit = getattr(var, "unit", None)
    if unit is None and getattr(var, "declaredType", None) is not None:
        unit = getattr(var.declaredType, "unit", None)
    return unit


def _a(word: str) -> str:
    return f"{'an' if word[:1] in 'aeiou' else 'a'} {word}"


def check_ports(comp: ssp.Component, fmu: Fmu, step_size: float) -> list[str]:
    """Every mismatch between a component's connectors and parameters and an FMU."""
    problems = []
    what = f"component {comp.name} ({fmu.path.name})"
    for c in comp.connectors.values():
        v = fmu.variables.get(c.name)
        if v is None:
            problems.append(f"{what}: no variable {c.name!r} for the connector")
            continue
        kind = {"calculatedParameter": "parameter"}.get(c.kind, c.kind)
        if v.causality != kind:
            problems.append(f"{what}: {c.name} is {_a(v.causality)}, the connector "
                            f"{_a(c.kind)}")
        if v.type != c.type:
            problems.append(f"{what}: {c.name} is {v.type}, the connector {c.type}")
        unit = _fmu_unit(v)
        if c.unit and unit and c.unit != unit:
            problems.append(f"{what}: {c.name} has unit {unit!r}, the connector {c.unit!r}")
    for name in comp.parameters:
        v = fmu.variables.get(name)
        if v is None:
            problems.append(f"{what}: no parameter {name!r} for the parameter binding")
        elif v.causality not in ("parameter", "input") or v.variability == "constant":
            problems.append(f"{what}: {name} is a {v.causality} ({v.variability}), "
                            "not a settable parameter")
    cs = fmu.md.coSimulation
    de = fmu.md.defaultExperiment
    if not cs.canHandleVariableCommunicationStepSize and de is not None and de.stepSize:
        fixed = float(de.stepSize)
        if abs(fixed - step_size) > 1e-12 * fixed:
            problems.append(f"{what}: takes only steps of {fixed!r} s, the system asks "
                            f"{step_size!r} s")
    return problems


class _Port:
    """One component's prepared FMI calls and buffers for the stepping loop."""

    def __init__(self, name: str, comp: _Comp, co: list[str], ri: list[str], rr: list[str],
                 rn: list[str]) -> None:
        slave = comp.inst._slave
        f = slave._functions
        self.name, self.ticks, self.sim_comp = name, comp.ticks, comp
        self.c = slave.component
        self.do_step, self.get_real = f["fmi2DoStep"], f["fmi2GetReal"]
        self.set_real, self.get_int = f["fmi2SetReal"], f["fmi2GetInteger"]
        vr = comp.fmu.var

        def refs(names: list[str]) -> object:
            return (c_uint * len(names))(*[vr(v).valueReference for v in names])

        self.co, self.co_vr, self.co_val = co, refs(co), (c_double * len(co))()
        self.ri_, self.ri_vr, self.ri_val = ri, refs(ri), (c_double * len(ri))()
        self.rr, self.rr_vr, self.rr_val = rr, refs(rr), (c_double * len(rr))()
        self.rn, self.rn_vr, self.rn_val = rn, refs(rn), (c_int * len(rn))()
        self.ri = ri
        self.wires: list[tuple[int, object, int, _Port]] = []
        self.steps = 0
        self.calls = 0
        self.error: Callable[..., None] = lambda *a, **k: None

    def fetch(self) -> None:
        if self.co:
            self.calls += 1
            st = self.get_real(self.c, self.co_vr, len(self.co), self.co_val)
            if st > _FMI_WARNING:
                self.error(self.name, "fmi2GetReal", st)

    def fetch_recorded(self) -> None:
        if self.rr:
            self.calls += 1
            st = self.get_real(self.c, self.rr_vr, len(self.rr), self.rr_val)
            if st > _FMI_WARNING:
                self.error(self.name, "fmi2GetReal", st)
        if self.rn:
            self.calls += 1
            st = self.get_int(self.c, self.rn_vr, len(self.rn), self.rn_val)
            if st > _FMI_WARNING:
                self.error(self.name, "fmi2GetInteger", st)

    def push(self, finishing_tick: int | None) -> None:
        """Set the connected inputs from the sources' buffers; with `finishing_tick`, only
        from sources that finish a step at that tick (libcosim's rule)."""
        if not self.ri:
            return
        val = self.ri_val
        if finishing_tick is None:
            for k, arr, j, _ in self.wires:
                val[k] = arr[j]
        else:
            for k, arr, j, src in self.wires:
                if finishing_tick % src.ticks == 0:
                    val[k] = arr[j]
        self.calls += 1
        st = self.set_real(self.c, self.ri_vr, len(self.ri), val)
        if st > _FMI_WARNING:
            self.error(self.name, "fmi2SetReal", st, inputs=dict(zip(self.ri, val,
                                                                     strict=True)))

    def step(self, t: float, base: float, ticks: int) -> None:
        self.calls += 1
        st = self.do_step(self.c, t, ticks * base, 1)
        if st > _FMI_WARNING:
            self.error(self.name, f"fmi2DoStep(t = {t!r})", st)
        self.steps += 1


def _instrument(ports: dict[str, _Port]) -> dict:
    """Wrap the FMI functions of the ports with timers: {(component, function): [n, s]}."""
    timers: dict[tuple[str, str], list] = {}
    for name, p in ports.items():
        for attr, fn in (("do_step", "fmi2DoStep"), ("get_real", "fmi2GetReal"),
                         ("set_real", "fmi2SetReal"), ("get_int", "fmi2GetInteger")):
            acc = timers.setdefault((name, fn), [0, 0.0])
            raw = getattr(p, attr)

            def timed(*args: object, _f: Callable = raw, _acc: list = acc) -> int:
                t = _time.perf_counter()
                st = _f(*args)
                _acc[1] += _time.perf_counter() - t
                _acc[0] += 1
                return st

            setattr(p, attr, timed)
    return timers


class Simulation:
    """An SSP system ready to run.

    parameters: {"Component.variable": value} overrides of the parameter bindings;
    step_sizes: {"Component": seconds}; base_step: seconds; replace:
    {"Component": "other.fmu"} runs another FMU in a component's place.
    """

    def __init__(self, system: ssp.System | str | Path,
                 parameters: Mapping[str, float] | None = None,
                 step_sizes: Mapping[str, float] | None = None,
                 base_step: float | None = None,
                 replace: Mapping[str, str | Path] | None = None,
                 mode: str = "default") -> None:
        if not isinstance(system, ssp.System):
            system = ssp.read(system)
        self.system = system
        if mode not in MODES:
            raise CosimError(f"transfer mode {mode!r} unknown (one of {', '.join(MODES)})")
        self.mode = mode
        for key in list(step_sizes or {}) + list(replace or {}):
            if key not in system.components:
                raise CosimError(f"no component {key!r} in system {system.name} "
                                 f"(components: {', '.join(system.components)})")
        base = base_step if base_step is not None else system.base_step
        if base is None:
            steps = [c.step_size for c in system.components.values() if c.step_size]
            base = min(steps) if steps else None
        if base is None or not base > 0 or not math.isfinite(base):
            raise CosimError(f"system {system.name}: base step {base!r} s must be a positive "
                             "number (none in the SSP; give one)")
        self.base_step = float(base)
        self.comps: dict[str, _Comp] = {}
        problems = []
        for name, c in system.components.items():
            dt = (step_sizes or {}).get(name, c.step_size) or self.base_step
            ratio = dt / self.base_step
            n = round(ratio)
            if n < 1 or abs(ratio - n) > 1e-9 * ratio:
                problems.append(f"component {name}: step size {dt!r} s is not a whole multiple "
                                f"of the base step {self.base_step!r} s")
                continue
            src = Path((replace or {}).get(name, c.source))
            try:
                fmu = Fmu(src)
            except FmuError as exc:
                problems.append(f"component {name}: {exc}")
                continue
            except Exception as exc:  # an unreadable FMU: name it
                problems.append(f"component {name}: cannot read {src}: {exc}")
                continue
            problems += check_ports(c, fmu, dt)
            self.comps[name] = _Comp(name, fmu, n, dict(c.parameters))
        for key, value in (parameters or {}).items():
            comp, _, var = key.partition(".")
            if comp not in system.components or not var:
                problems.append(f"override {key} = {value!r}: no component {comp!r} "
                                "(write Component.variable)")
                continue
            if comp in self.comps:
                v = self.comps[comp].fmu.variables.get(var)
                if v is None or v.causality not in ("parameter", "input"):
                    problems.append(f"override {key} = {value!r}: component {comp} has no "
                                    f"parameter or input {var!r}")
                    continue
                self.comps[comp].parameters[var] = value
        if problems:
            raise CosimError("; ".join(problems))

    # ---------------------------------------------------------------- running
    def run(self, stop_time: float | None = None, record: Iterable[str] | None = None,
            output_interval: float | None = None,
            progress: Callable[[float, float], None] | None = None,
            time_calls: bool = False) -> Result:
        """Run from the start time to `stop_time`; record `record` ("Component.variable",
        default: every output) every `output_interval` (default: the base step).
        `time_calls` measures the time spent inside each FMI function (for benchmarks;
        it adds a little overhead of its own)."""
        sysm, base = self.system, self.base_step
        stop = stop_time if stop_time is not None else sysm.stop_time
        if stop is None or not stop > sysm.start_time:
            raise CosimError(f"stop time {stop!r} s must be after the start time "
                             f"{sysm.start_time!r} s")
        span = (stop - sysm.start_time) / base
        n_ticks = round(span)
        if n_ticks < 1 or abs(span - n_ticks) > 1e-9 * span:
            raise CosimError(f"stop time {stop!r} s: the run from {sysm.start_time!r} s is not "
                             f"a whole number of base steps of {base!r} s")
        every = 1 if output_interval is None else round(output_interval / base)
        if every < 1 or (output_interval is not None
                         and abs(every * base - output_interval) > 1e-9 * output_interval):
            raise CosimError(f"output interval {output_interval!r} s is not a whole multiple "
                             f"of the base step {base!r} s")
        names = list(record) if record is not None else [
            f"{c}.{v.name}" for c, comp in self.comps.items()
            for v in comp.fmu.md.modelVariables if v.causality == "output"]
        try:
            self._instantiate()
            ports = self._plan(names)
            for p in ports.values():
                p.error = self._raise
            timers = _instrument(ports) if time_calls else None
            result = self._loop(ports, names, n_ticks, every, progress)
            result.call_times = timers
            return result
        finally:
            self._free()

    def _instantiate(self) -> None:
        t0 = self.system.start_time
        for name, c in self.comps.items():
            c.inst = c.fmu.instantiate(name, logging=True)
            try:
                c.inst._slave.setupExperiment(startTime=t0)
                for var, value in c.parameters.items():
                    try:
                        c.inst.set({var: value})
                    except FmuError as exc:
                        raise CosimError(f"component {name}: {var} = {value!r} refused: "
                                         f"{exc}") from None
                c.inst._slave.enterInitializationMode()
            except CosimError:
                raise
            except Exception as exc:
                raise CosimError(f"component {name}: initialization failed: {exc}"
                                 f"{c.inst._log_tail()}") from None
        # initial values along the connections (a few passes reach chains of them)
        for _ in range(len(self.comps)):
            for con in self.system.connections:
                src, dst = self.comps[con.start_element], self.comps[con.end_element]
                try:
                    value = src.inst.get([con.start_connector])[0]
                except FmuError as exc:
                    raise CosimError(f"component {src.name}: initial value of "
                                     f"{con.start_connector}: {exc}") from None
                try:
                    dst.inst.set({con.end_connector: value})
                except FmuError as exc:
                    raise CosimError(f"component {dst.name}: initial value of "
                                     f"{con.end_connector} = {value!r}: {exc}") from None
        for name, c in self.comps.items():
            try:
                c.inst._slave.exitInitializationMode()
            except Exception as exc:
                raise CosimError(f"component {name}: exitInitializationMode failed: {exc}"
                                 f"{c.inst._log_tail()}") from None

    def _free(self) -> None:
        errors = []
        for c in self.comps.values():
            if c.inst is not None:
                try:
                    c.inst.free()
                except Exception as exc:  # free the others regardless
                    errors.append(f"{c.name}: {exc}")
                c.inst = None
        if errors:
            print("freeing FMUs: " + "; ".join(errors), file=sys.stderr)

    def _plan(self, record: list[str]) -> dict[str, _Port]:
        """Prepared ctypes arrays per component: connected outputs (one buffer that the
        destinations read from), outputs only recorded, connected inputs, the wiring."""
        conn: dict[str, list[str]] = {c: [] for c in self.comps}
        ins: dict[str, list[str]] = {c: [] for c in self.comps}
        for con in self.system.connections:
            if con.start_connector not in conn[con.start_element]:
                conn[con.start_element].append(con.start_connector)
            if con.end_connector in ins[con.end_element]:
                raise CosimError(f"connection {con}: input already connected")
            ins[con.end_element].append(con.end_connector)
        rec_only: dict[str, list[str]] = {c: [] for c in self.comps}
        for key in record:
            comp, _, var = key.partition(".")
            if comp not in self.comps:
                raise CosimError(f"record {key}: no component {comp!r}")
            if var not in self.comps[comp].fmu.variables:
                raise CosimError(f"record {key}: component {comp} has no variable {var!r}")
            if var not in conn[comp] and var not in ins[comp] and var not in rec_only[comp]:
                rec_only[comp].append(var)
        ports = {}
        for name, c in self.comps.items():
            def typed(names: list[str], types: tuple[str, ...], _c: _Comp = c) -> list[str]:
                return [v for v in names if _c.fmu.var(v).type in types]

            real_conn, real_in = typed(conn[name], ("Real",)), typed(ins[name], ("Real",))
            rec_real = typed(rec_only[name], ("Real",))
            rec_int = typed(rec_only[name], ("Integer", "Enumeration"))
            if (len(real_conn) != len(conn[name]) or len(real_in) != len(ins[name])
                    or len(rec_real) + len(rec_int) != len(rec_only[name])):
                raise CosimError(f"component {name}: only Real connections and Real or "
                                 "Integer recorded variables are supported")
            ports[name] = _Port(name, c, real_conn, real_in, rec_real, rec_int)
        for con in self.system.connections:
            src, dst = ports[con.start_element], ports[con.end_element]
            dst.wires.append((dst.ri.index(con.end_connector), src.co_val,
                              src.co.index(con.start_connector), src))
        return ports

    def _loop(self, ports: dict[str, _Port], record: list[str], n_ticks: int, every: int,
              progress: Callable[[float, float], None] | None) -> Result:
        base, t0, mode = self.base_step, self.system.start_time, self.mode
        comps = list(ports.values())
        period = math.lcm(*(p.ticks for p in comps))
        phases = [[p for p in comps if ph % p.ticks == 0] for ph in range(period)]
        ecos = mode == "ecos"
        only_finishing = mode == "libcosim"

        # columns: a getter per recorded variable, reading the buffers
        cols = []
        for key in record:
            comp, _, var = key.partition(".")
            p = ports[comp]
            for names, arr in ((p.co, p.co_val), (p.rr, p.rr_val), (p.ri_, p.ri_val),
                               (p.rn, p.rn_val)):
                if var in names:
                    cols.append((arr, names.index(var)))
                    break
        n_rows = n_ticks // every + 1
        rows = np.empty((n_rows, len(cols) + 1))
        row = 0

        def sample(tick: int) -> None:
            nonlocal row
            r = rows[row]
            r[0] = t0 + tick * base
            for c, (arr, k) in enumerate(cols):
                r[c + 1] = arr[k]
            row += 1

        for p in comps:  # outputs after initialization ...
            p.fetch()
            p.fetch_recorded()
        for p in comps:  # ... and the inputs as propagated during it
            p.push(None)
        sample(0)
        report_every = max(1, n_ticks // 20)
        start = _time.perf_counter()
        for tick in range(n_ticks):
            due = phases[tick % period]
            t = t0 + tick * base
            left = n_ticks - tick  # a component's last step ends at the stop time
            if not ecos:
                if tick:
                    for p in due:  # their previous step ended now: its outputs count now
                        p.fetch()
                        if (-tick) % every < p.ticks:  # shown at a record tick before the next
                            p.fetch_recorded()
                    for p in due:
                        p.push(tick if only_finishing else None)
                    if tick % every == 0:
                        sample(tick)
                for p in due:
                    p.step(t, base, p.ticks if p.ticks <= left else left)
            else:
                for p in due:
                    p.step(t, base, p.ticks if p.ticks <= left else left)
                for p in due:
                    p.fetch()  # ecos: the latest outputs, whatever time they belong to
                    if (-(tick + 1)) % every < p.ticks:
                        p.fetch_recorded()
                for p in phases[(tick + 1) % period]:  # transferred after every base step
                    p.push(None)
                if (tick + 1) % every == 0:
                    sample(tick + 1)
            if progress is not None and (tick + 1) % report_every == 0:
                progress((tick + 1) * base, n_ticks * base)
        if not ecos:  # every component's last step ends at the stop time
            for p in comps:
                p.fetch()
                p.fetch_recorded()
            for p in comps:  # the inputs as they would be handed on
                p.push(n_ticks if only_finishing else None)
            if n_ticks % every == 0:
                sample(n_ticks)
        wall = _time.perf_counter() - start
        int_cols = {key for key, (arr, _) in zip(record, cols, strict=True)
                    if arr._type_ is c_int}
        dtype = [("time", "f8")] + [(k, "i8" if k in int_cols else "f8") for k in record]
        data = np.empty(row, dtype=dtype)
        data["time"] = rows[:row, 0]
        for c, key in enumerate(record):
            data[key] = rows[:row, c + 1]
        steps = {p.name: p.steps for p in comps}
        return Result(data, steps, wall, sum(p.calls for p in comps))

    def _raise(self, name: str, call: str, status: int, inputs: dict | None = None) -> None:
        inst = self.comps[name].inst
        bad = ""
        if inputs:
            nonfinite = {k: v for k, v in inputs.items() if not math.isfinite(v)}
            if nonfinite:
                bad = "; non-finite inputs: " + ", ".join(f"{k} = {v!r}"
                                                          for k, v in nonfinite.items())
        raise CosimError(f"component {name}: {call} returned {_STATUS.get(status, status)}"
                         f"{bad}{inst._log_tail() if inst else ''}")
