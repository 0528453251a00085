"""A fixed-step, multi-rate co-simulation master on FMPy for SSP systems of FMI 2.0 FMUs.

Time runs in integer ticks of the base step: tick n is t = n * base_step (no
accumulated float time).  Component c steps every N_c ticks (its step size over
the base step), from tick n to n + N_c, at every n that is a multiple of N_c.

Transfer rules (``mode``), one stepping function each:

``default`` (`_run_default`)
    A value that a component's step [n, n + N) produces is published at n + N,
    the time it belongs to.  At tick n, every component due to step first gets
    its inputs from the latest published outputs of their sources, then steps.
    So every connection is a sample-and-hold of the source's most recent output
    at or before the destination's step start, and no component ever sees a
    value from its future.
``libcosim`` (`_run_default` with the libcosim push)
    As libcosim's fixed-step algorithm: after each base step, the outputs of
    every component that finished a step at this tick are transferred, but
    only to inputs of components that also finish a step at this tick (between
    a fast and a slow component only at the end of the slow step).
``ecos`` (`_run_ecos`)
    As ecos: after every base step, every connection is transferred from the
    sources' present outputs (those of their last completed step, which for a
    slow component in mid-step belong to the end of that step).

Recording: at each output instant, an output shows the value of its component's
last step that ended by then (``ecos``: of its last step); a connected input shows
what the component uses from then on.  When the stop time is not a multiple of a
component's step, its last step is shortened to end there.

Generic: imports nothing of any model; the rest of ``maglev_cosim.cosim``, FMPy
and numpy only.
"""

from __future__ import annotations

import math
import sys
import time as _time
from collections.abc import Callable, Iterable, Mapping
from ctypes import c_int
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import CosimError, FmuError, SettingsError
from . import compiled, settings, ssp
from .checks import check_ports
from .fmu import STATUS, Fmu, Instance
from .ports import Drive, Port, instrument
from .result import Recorder, Result
from .signals import Event, InputSignal

MODES = ("default", "libcosim", "ecos")
LOOPS = ("auto", "compiled", "python")
# a phase table (which components are due at each tick of the lcm of their steps) is
# kept only while it is small; beyond, the due components are computed every tick
_MAX_PHASES = 4096

Progress = Callable[[float, float], None]


class RunStopped(CosimError):
    """A run that ended before its stop time.  `result` holds every row recorded until
    then (`result.complete` is False), `time_reached` the master's time when it
    stopped, `reason` why in a few words, `component` the FMU that failed, if one did."""

    def __init__(self, message: str, result: Result, time_reached: float, reason: str,
                 component: str | None = None) -> None:
        super().__init__(message)
        self.result, self.time_reached = result, time_reached
        self.reason, self.component = reason, component


class RunInterrupted(RunStopped):
    """Interrupted by the user (Ctrl-C, SIGINT): the FMUs are freed, the rows kept."""


class RunFailed(RunStopped):
    """An FMU failed during the run: the FMUs are freed, the rows until then kept."""


@dataclass
class _Comp:
    name: str
    fmu: Fmu
    ticks: int
    parameters: dict[str, object] = field(default_factory=dict)
    inst: Instance | None = None


class Simulation:
    """An SSP system ready to run.

    parameters: {"Component.variable": value} overrides of the parameter bindings
    (or of an unconnected input's start value); step_sizes: {"Component": seconds};
    base_step: seconds; replace: {"Component": "other.fmu"} runs another FMU in a
    component's place.
    """

    def __init__(self, system: ssp.System | str | Path,
                 parameters: Mapping[str, float] | None = None,
                 step_sizes: Mapping[str, float] | None = None,
                 base_step: float | None = None,
                 replace: Mapping[str, str | Path] | None = None,
                 mode: str = "default",
                 maps: Mapping[str, Mapping[str, str] | str] | None = None,
                 strict: bool = False,
                 optional_inputs: Mapping[str, Iterable[str]] | None = None) -> None:
        """`maps`: per component, {system name: FMU name} or "auto" (see `mapping`);
        `strict`: parameter bindings an FMU lacks and unconnected connectors it has not
        are errors, not notes; `optional_inputs`: per component, connected inputs a
        replacement may lack (their connections are then dropped, with a note)."""
        if not isinstance(system, ssp.System):
            system = ssp.read(system)
        self.system = system
        if mode not in MODES:
            raise SettingsError(f"transfer mode {mode!r} unknown (one of {', '.join(MODES)})")
        self.mode = mode
        replace = dict(replace or {})
        for key in replace:
            if key not in system.components:
                raise SettingsError(f"replace {key}: no component {key!r} in system "
                                    f"{system.name} (components: "
                                    f"{', '.join(system.components)})")
        self.base_step = settings.base_step(system, base_step)
        ticks = settings.component_ticks(system, self.base_step, step_sizes)
        self.comps: dict[str, _Comp] = {}
        self.notes: list[str] = []
        self.mappings: dict[str, dict[str, tuple[str, str]]] = {}
        problems = []
        maps = dict(maps or {})
        for key in maps:
            if key not in system.components:
                raise SettingsError(f"map {key}: no component {key!r} in system {system.name}")
        connected: dict[str, set[str]] = {n: set() for n in system.components}
        for con in system.connections:
            connected[con.start_element].add(con.start_connector)
            connected[con.end_element].add(con.end_connector)
        for name, c in system.components.items():
            src = Path(replace.get(name, c.source))
            try:
                fmu = Fmu(src)
            except FmuError as exc:
                problems.append(f"component {name}: {exc}")
                continue
            if name in maps:
                try:
                    self.mappings[name] = self._map(name, c, fmu, maps[name])
                except SettingsError as exc:
                    problems.append(str(exc))
                    continue
            problems += check_ports(c, fmu, ticks[name] * self.base_step, system.units,
                                    connected[name], strict, self.notes,
                                    set((optional_inputs or {}).get(name, ())))
            from .transforms import parameters_in_fmu_units  # values in the FMU's units

            values = parameters_in_fmu_units(c, fmu, system.units)
            # bindings the FMU lacks are dropped (a note, or a problem when strict)
            self.comps[name] = _Comp(name, fmu, ticks[name],
                                     {k: v for k, v in values.items() if k in fmu.variables})
        # connections into inputs a replacement does not have are dropped (check_ports
        # noted them, or refused them when strict)
        self.connections = [con for con in system.connections
                            if con.end_element not in self.comps
                            or con.end_connector in self.comps[con.end_element].fmu.variables]
        self.connected_inputs = {(con.end_element, con.end_connector): con
                                 for con in self.connections}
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
                con = self.connected_inputs.get((comp, var))
                if con is not None:
                    problems.append(f"override {key} = {value!r}: {key} is a connected input "
                                    f"(fed by {con.start_element}.{con.start_connector}); "
                                    "only parameters and unconnected inputs can be set")
                    continue
                self.comps[comp].parameters[var] = value
        if problems:
            raise CosimError("; ".join(problems))

    @staticmethod
    def _map(name: str, comp: ssp.Component, fmu: Fmu,
             given: Mapping[str, str] | str) -> dict[str, tuple[str, str]]:
        from . import mapping

        fmu_names = [v.name for v in fmu.md.modelVariables if v.causality != "independent"]
        if given == "auto":
            found = mapping.propose(list(comp.connectors), list(comp.parameters), fmu_names)
        elif isinstance(given, str):
            raise SettingsError(f"map {name}: {given!r} (give a mapping or 'auto')")
        else:
            mapping.check(given, fmu_names, f"map {name}")
            found = {k: (v, "given") for k, v in given.items()}
        fmu.use_names({k: v for k, (v, _) in found.items() if k != v})
        return found

    @property
    def step_sizes(self) -> dict[str, float]:
        return {n: c.ticks * self.base_step for n, c in self.comps.items()}

    def start_value(self, key: str) -> object:
        """A variable's value as this run sets it: override or binding, else the FMU's
        start value ("Component.variable")."""
        comp, _, var = key.partition(".")
        if comp not in self.comps:
            raise SettingsError(f"{key}: no component {comp!r}")
        c = self.comps[comp]
        if var in c.parameters:
            return c.parameters[var]
        v = c.fmu.variables.get(var)
        if v is None:
            raise SettingsError(f"{key}: component {comp} has no variable {var!r}")
        return v.start

    def outputs(self) -> list[str]:
        """Every output of every component, "Component.variable"."""
        return [f"{c}.{comp.fmu.system_names.get(v.name, v.name)}"
                for c, comp in self.comps.items()
                for v in comp.fmu.md.modelVariables if v.causality == "output"]

    # ---------------------------------------------------------------- running
    def check_drive(self, component: str, variable: str, what: str,
                    tunable_parameters: bool) -> str | None:
        """Why `component.variable` cannot be driven during a run, or None: it must be an
        unconnected input (or, for events, a tunable parameter)."""
        key = f"{component}.{variable}"
        if component not in self.comps:
            return f"{what} {key}: no component {component!r}"
        v = self.comps[component].fmu.variables.get(variable)
        if v is None:
            return f"{what} {key}: component {component} has no variable {variable!r}"
        if v.type not in ("Real", "Integer", "Enumeration"):
            return f"{what} {key}: a {v.type} variable cannot be driven"
        con = self.connected_inputs.get((component, variable))
        if con is not None:
            return (f"{what} {key}: a connected input (fed by {con.start_element}."
                    f"{con.start_connector}); only unconnected inputs can be driven")
        if v.causality == "input":
            return None
        if v.causality == "parameter" and tunable_parameters:
            if v.variability == "tunable":
                return None
            return (f"{what} {key}: a {v.variability} parameter cannot change during a run "
                    "(only tunable ones)")
        return f"{what} {key}: {v.causality}s cannot be set"

    def _drives(self, plan: settings.RunTicks, events: Iterable[Event],
                signals: Iterable[InputSignal]) -> dict[str, tuple[list, list]]:
        problems = []
        out: dict[str, tuple[list, list]] = {}
        for e in events:
            why = self.check_drive(e.component, e.variable, "event", True)
            if why is None and not plan.start_time <= e.time <= plan.stop_time:
                why = (f"event {e.component}.{e.variable} at t = {e.time!r} s: outside the "
                       f"run [{plan.start_time!r}, {plan.stop_time!r}] s")
            if why:
                problems.append(why)
                continue
            tick = max(0, math.ceil((e.time - plan.start_time) / plan.base_step - 1e-9))
            out.setdefault(e.component, ([], []))[0].append((tick, e.variable, e.value))
        seen = set()
        for s in signals:
            why = self.check_drive(s.component, s.variable, "signal", False)
            key = (s.component, s.variable)
            if why is None and key in seen:
                why = f"signal {s.component}.{s.variable}: driven by two signals"
            if why is None and self.comps[s.component].fmu.var(s.variable).type != "Real":
                why = f"signal {s.component}.{s.variable}: signals drive Real inputs only"
            if why:
                problems.append(why)
                continue
            seen.add(key)
            out.setdefault(s.component, ([], []))[1].append((s.variable, s.signal))
        if problems:
            raise SettingsError("; ".join(problems))
        return out

    def run(self, stop_time: float | None = None, record: Iterable[str] | None = None,
            output_interval: float | None = None, progress: Progress | None = None,
            time_calls: bool = False, events: Iterable[Event] = (),
            signals: Iterable[InputSignal] = (), loop: str = "auto") -> Result:
        """Run from the start time to `stop_time`; record `record` ("Component.variable",
        default: every output) every `output_interval` (default: the base step).
        `events` set a variable from the first step of its component at or after their
        time; `signals` drive unconnected inputs at every step start of their component.
        `time_calls` measures the time spent inside each FMI function (for benchmarks;
        it adds a little overhead of its own).  `loop`: "compiled" steps in C
        (`compiled`), "python" in the reference loop here, "auto" compiled where a C
        compiler is found; both give the same calls and the same record.

        The last row is always the stop time, also when the run is not a whole number
        of output intervals.  A record that would not fit in memory is refused before
        anything runs (`settings.check_record`); the rows are kept in chunks allocated
        as the run goes.  Ctrl-C (SIGINT, in the main thread) stops the run at the next
        base step and raises `RunInterrupted` (a second one interrupts at once); an FMU
        failing mid-run raises `RunFailed`; both free the FMUs and carry the rows
        recorded until then in `.result`."""
        if loop not in LOOPS:
            raise SettingsError(f"loop {loop!r} unknown (one of {', '.join(LOOPS)})")
        if loop == "compiled" and compiled.available() is not None:
            raise SettingsError(f"the compiled loop cannot run: {compiled.available()}")
        use_c = loop == "compiled" or (loop == "auto" and compiled.available() is None)
        plan = settings.run_ticks(self.system, self.base_step,
                                  {n: c.ticks for n, c in self.comps.items()},
                                  stop_time, output_interval)
        names = list(record) if record is not None else self.outputs()
        settings.check_record(plan.rows, len(names) + 1)
        drives = self._drives(plan, list(events), list(signals))
        for _, sigs in drives.values():
            for _, sig in sigs:
                sig.reset()
        import signal
        import threading

        stop: list[str] = []  # why the run should stop, once someone asked
        failed: list[str] = []  # the components that reported an error

        def on_sigint(signum: int, frame: object) -> None:
            if stop:  # a second Ctrl-C: at once
                raise KeyboardInterrupt
            stop.append("interrupted by the user")

        def on_error(name: str, *args: object, **kwargs: object) -> None:
            failed.append(name)
            self._raise(name, *args, **kwargs)

        previous = None
        if (threading.current_thread() is threading.main_thread()
                and signal.getsignal(signal.SIGINT) is not None):
            previous = signal.signal(signal.SIGINT, on_sigint)
        try:
            self._instantiate()
            ports = self._plan(names)
            for name, (evs, sigs) in drives.items():
                ports[name].drive = Drive(ports[name], evs, sigs)
            for p in ports.values():
                p.on_error = on_error
            timers = instrument(ports) if time_calls else None
            result = self._loop(ports, names, plan, progress, stop, failed, use_c, timers)
            result.call_times = timers
            return result
        finally:
            try:
                self._free()
            finally:
                if previous is not None:
                    signal.signal(signal.SIGINT, previous)

    def _instantiate(self) -> None:
        t0 = self.system.start_time
        for name, c in self.comps.items():
            try:
                c.inst = c.fmu.instantiate(name, logging=True)
            except FmuError as exc:
                raise CosimError(f"component {name}: {exc}") from None
            try:
                c.inst.setup_experiment(t0)
                for var, value in c.parameters.items():
                    try:
                        c.inst.set({var: value})
                    except FmuError as exc:
                        raise CosimError(f"component {name}: {var} = {value!r} refused: "
                                         f"{exc}") from None
                c.inst.enter_initialization_mode()
            except FmuError as exc:
                raise CosimError(f"component {name}: initialization failed: {exc}") from None
        # initial values along the connections (a few passes reach chains of them), with
        # each connection's unit conversions and transformation
        from .transforms import apply, connection_maps

        maps = connection_maps(self.system, {n: c.fmu for n, c in self.comps.items()},
                               self.connections)
        for _ in range(len(self.comps)):
            for con in self.connections:
                src, dst = self.comps[con.start_element], self.comps[con.end_element]
                try:
                    value = apply(maps[con], src.inst.get([con.start_connector])[0])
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
                c.inst.exit_initialization_mode()
            except FmuError as exc:
                raise CosimError(f"component {name}: {exc}") from None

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

    def _plan(self, record: list[str]) -> dict[str, Port]:
        """A Port per component: connected outputs, outputs only recorded, connected
        inputs, and the wiring between their buffers."""
        conn: dict[str, list[str]] = {c: [] for c in self.comps}
        ins: dict[str, list[str]] = {c: [] for c in self.comps}
        for con in self.connections:
            if con.start_connector not in conn[con.start_element]:
                conn[con.start_element].append(con.start_connector)
            if con.end_connector in ins[con.end_element]:
                raise CosimError(f"connection {con}: input already connected")
            ins[con.end_element].append(con.end_connector)
        rec_only: dict[str, list[str]] = {c: [] for c in self.comps}
        for key in record:
            comp, _, var = key.partition(".")
            if comp not in self.comps:
                raise SettingsError(f"record {key}: no component {comp!r}")
            if var not in self.comps[comp].fmu.variables:
                raise SettingsError(f"record {key}: component {comp} has no variable {var!r}")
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
            ports[name] = Port(name, c.inst, c.ticks, real_conn, real_in, rec_real, rec_int)
        from .transforms import connection_maps

        maps = connection_maps(self.system, {n: c.fmu for n, c in self.comps.items()},
                               self.connections)
        for con in self.connections:
            src, dst = ports[con.start_element], ports[con.end_element]
            a, b = maps[con] or (None, 0.0)  # None: copied as it is
            dst.wires.append((dst.ri.index(con.end_connector), src.co_val,
                              src.co.index(con.start_connector), src, a, b))
        return ports

    def _loop(self, ports: dict[str, Port], record: list[str], plan: settings.RunTicks,
              progress: Progress | None, stop: list[str] | None = None,
              failed: list[str] | None = None, use_c: bool = False,
              timers: dict | None = None) -> Result:
        """Step the plan, recording as it goes.  `stop` non-empty stops it at the next
        base step (RunInterrupted); an FMU error raises RunFailed.  Both carry the rows
        recorded so far.  `failed` collects the components that reported an error."""
        stop = [] if stop is None else stop
        failed = [] if failed is None else failed
        comps = list(ports.values())
        cols = [ports[k.partition(".")[0]].buffer_of(k.partition(".")[2]) for k in record]
        rec = Recorder(len(cols) + 1)
        base, t0 = plan.base_step, plan.start_time

        def sample(tick: int) -> None:
            r = rec.row()
            r[0] = t0 + tick * base
            for c, (arr, k) in enumerate(cols):
                r[c + 1] = arr[k]

        period = math.lcm(*(p.ticks for p in comps))
        if period <= _MAX_PHASES:
            phases = [[p for p in comps if ph % p.ticks == 0] for ph in range(period)]

            def due_at(tick: int) -> list[Port]:
                return phases[tick % period]
        else:
            def due_at(tick: int) -> list[Port]:
                return [p for p in comps if tick % p.ticks == 0]

        int_cols = {key for key, (arr, _) in zip(record, cols, strict=True)
                    if arr._type_ is c_int}
        start = _time.perf_counter()

        c_loop = None

        def result(complete: bool, reached: int) -> Result:
            if c_loop is not None and timers is not None:
                c_loop.add_call_times(timers)
            return Result(rec.structured(record, int_cols), {p.name: p.steps for p in comps},
                          _time.perf_counter() - start, sum(p.calls for p in comps),
                          complete=complete, time_reached=t0 + reached * base)

        reached = 0
        try:
            for p in comps:  # outputs after initialization ...
                p.fetch()
                p.fetch_recorded()
            for p in comps:  # events and signals at the start, then the inputs as
                if p.drive is not None:  # propagated during initialization, in one call
                    p.drive.apply(0, t0)
                p.push(None)
            sample(0)
            start = _time.perf_counter()
            if use_c:
                c_loop = compiled.CompiledLoop(comps, cols, t0, base, plan.n_ticks,
                                               plan.every, self.mode, timers is not None)
                reached = _run_compiled(c_loop, rec, plan, progress, stop)
            elif self.mode == "ecos":
                reached = _run_ecos(comps, due_at, plan, sample, progress, stop)
            else:
                reached = _run_default(comps, due_at, plan, sample, progress, stop,
                                       only_finishing=self.mode == "libcosim")
        except (CosimError, KeyboardInterrupt) as exc:
            reached = getattr(exc, "tick", reached)
            t = settings.seconds(t0 + reached * base)
            if stop or isinstance(exc, KeyboardInterrupt):  # or an FMU interrupted in a call
                raise RunInterrupted(f"interrupted by the user at t = {t} s",
                                     result(False, reached), t0 + reached * base,
                                     "interrupted by the user") from None
            who = failed[0] if failed else None
            raise RunFailed(f"{exc} (stopped at t = {t} s)", result(False, reached),
                            t0 + reached * base, "an FMU failed" if who else "failed",
                            who) from None
        if reached < plan.n_ticks:
            t = settings.seconds(t0 + reached * base)
            raise RunInterrupted(f"{stop[0]} at t = {t} s", result(False, reached),
                                 t0 + reached * base, stop[0])
        return result(True, reached)

    def _raise(self, name: str, call: str, status: int, inputs: dict | None = None) -> None:
        inst = self.comps[name].inst
        bad = ""
        if inputs:
            nonfinite = {k: v for k, v in inputs.items() if not math.isfinite(v)}
            if nonfinite:
                bad = "; non-finite inputs: " + ", ".join(f"{k} = {v!r}"
                                                          for k, v in nonfinite.items())
        if inst is not None:
            inst.failed = True  # only fmi2FreeInstance from now on
        raise CosimError(f"component {name}: {call} returned {STATUS.get(status, status)}"
                         f"{bad}{inst.log_tail() if inst else ''}")


def _report_every(n_ticks: int) -> int:
    return max(1, n_ticks // 20)


def _run_compiled(c_loop: compiled.CompiledLoop, rec: Recorder, plan: settings.RunTicks,
                  progress: Progress | None, stop: list[str]) -> int:
    """The stepping functions below, in C: progress reported at the same ticks."""
    report = _report_every(plan.n_ticks)
    next_report = [report]

    def reported(tick: int) -> None:
        if tick >= next_report[0]:
            next_report[0] += report * ((tick - next_report[0]) // report + 1)
            if progress is not None:
                progress(tick * plan.base_step, plan.n_ticks * plan.base_step)

    return c_loop.run(rec, stop, reported, lambda tick: next_report[0])


def _run_default(comps: list[Port], due_at: Callable[[int], list[Port]],
                 plan: settings.RunTicks, sample: Callable[[int], None],
                 progress: Progress | None, stop: list[str],
                 only_finishing: bool) -> int:
    """Publish at step end: at each tick the components due first take their finished
    step's outputs, then their inputs, then step.  libcosim's rule pushes only from
    sources finishing at the same tick.  Ticks at which nothing is due and nothing is
    recorded are skipped (a base step far below every component's costs nothing).
    Returns the tick reached: `n_ticks`, or the tick at which `stop` became non-empty.
    An exception gets the tick as `.tick`."""
    base, t0, n_ticks, every = plan.base_step, plan.start_time, plan.n_ticks, plan.every
    report = _report_every(n_ticks)
    next_report = report
    tick = 0
    try:
        while tick < n_ticks:
            if stop:
                return tick
            due = due_at(tick)
            if not due and tick % every:  # nothing happens until the next busy tick
                tick = min([n_ticks, tick - tick % every + every]
                           + [tick - tick % p.ticks + p.ticks for p in comps])
                continue
            t = t0 + tick * base
            left = n_ticks - tick  # a component's last step ends at the stop time
            if tick:
                for p in due:  # their previous step ended now: its outputs count now
                    p.fetch()
                    if (-tick) % every < p.ticks:  # shown at a record tick before the next
                        p.fetch_recorded()
                for p in due:
                    if p.drive is not None:  # its signals go with the connected inputs
                        p.drive.apply(tick, t)
                    p.push(tick if only_finishing else None)
                if tick % every == 0:
                    sample(tick)
            for p in due:
                p.step(t, (p.ticks if p.ticks <= left else left) * base)
            tick += 1
            if progress is not None and tick >= next_report:
                next_report += report * ((tick - next_report) // report + 1)
                progress(tick * base, n_ticks * base)
        tick = n_ticks
        for p in comps:  # every component's last step ends at the stop time
            p.fetch()
            p.fetch_recorded()
        for p in comps:  # the inputs as they would be handed on
            p.push(n_ticks if only_finishing else None)
        sample(n_ticks)  # the stop time, also when it is not a record tick
    except BaseException as exc:  # where it stopped, for the partial result
        exc.tick = tick
        raise
    return n_ticks


def _run_ecos(comps: list[Port], due_at: Callable[[int], list[Port]],
              plan: settings.RunTicks, sample: Callable[[int], None],
              progress: Progress | None, stop: list[str]) -> int:
    """ecos: step, then transfer every connection from the sources' latest outputs
    after every base step.  Idle ticks are skipped and the tick reached is returned, as
    in `_run_default`."""
    base, t0, n_ticks, every = plan.base_step, plan.start_time, plan.n_ticks, plan.every
    report = _report_every(n_ticks)
    next_report = report
    tick = 0
    try:
        while tick < n_ticks:
            if stop:
                return tick
            due = due_at(tick)
            nxt = tick + 1
            if not due and not due_at(nxt) and nxt % every and nxt < n_ticks:
                # nothing steps, is handed on or recorded before the tick ahead of the next
                # busy one
                busy = min([n_ticks, nxt - nxt % every + every]
                           + [nxt - nxt % p.ticks + p.ticks for p in comps])
                tick = busy - 1
                continue
            t = t0 + tick * base
            left = n_ticks - tick
            for p in due:
                p.step(t, (p.ticks if p.ticks <= left else left) * base)
            for p in due:
                p.fetch()  # ecos: the latest outputs, whatever time they belong to
                if (-nxt) % every < p.ticks:
                    p.fetch_recorded()
            for p in due_at(nxt):  # transferred after every base step
                if p.drive is not None and nxt < n_ticks:
                    p.drive.apply(nxt, t0 + nxt * base)
                p.push(None)
            if nxt % every == 0:
                sample(nxt)
            tick = nxt
            if progress is not None and tick >= next_report:
                next_report += report * ((tick - next_report) // report + 1)
                progress(tick * base, n_ticks * base)
        tick = n_ticks
        if n_ticks % every:  # the stop time, also when it is not a record tick
            for p in comps:
                p.fetch_recorded()
            sample(n_ticks)
    except BaseException as exc:  # where it stopped, for the partial result
        exc.tick = tick
        raise
    return n_ticks
