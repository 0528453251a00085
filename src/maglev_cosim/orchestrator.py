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
            progress: Callable[[float, float], None] | None = None) -> Result:
        """Run from the start time to `stop_time`; record `record` ("Component.variable",
        default: every output) every `output_interval` (default: the base step)."""
        sysm, base = self.system, self.base_step
        stop = stop_time if stop_time is not None else sysm.stop_time
        if stop is None or not stop > sysm.start_time:
            raise CosimError(f"stop time {stop!r} s must be after the start time "
                             f"{sysm.start_time!r} s")
        n_ticks = round((stop - sysm.start_time) / base)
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
            plan = self._plan(names)
            return self._loop(plan, names, n_ticks, every, progress)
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
                    dst.inst.set({con.end_connector: value})
                except FmuError as exc:
                    raise CosimError(f"connection {con}: initial value: {exc}") from None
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

    def _plan(self, record: list[str]) -> dict:
        """Prepared ctypes arrays: per component the outputs it must publish (connected or
        recorded, Real ones in one array), its connected inputs, and the wiring."""
        outs: dict[str, list[str]] = {c: [] for c in self.comps}
        ins: dict[str, list[str]] = {c: [] for c in self.comps}
        for con in self.system.connections:
            if con.start_connector not in outs[con.start_element]:
                outs[con.start_element].append(con.start_connector)
            if con.end_connector in ins[con.end_element]:
                raise CosimError(f"connection {con}: input already connected")
            ins[con.end_element].append(con.end_connector)
        for key in record:
            comp, _, var = key.partition(".")
            if comp not in self.comps:
                raise CosimError(f"record {key}: no component {comp!r}")
            if var not in self.comps[comp].fmu.variables:
                raise CosimError(f"record {key}: component {comp} has no variable {var!r}")
            if var not in outs[comp] and var not in ins[comp]:
                outs[comp].append(var)
        plan = {}
        for name, c in self.comps.items():
            f = c.inst._slave._functions
            real_o = [v for v in outs[name] if c.fmu.var(v).type == "Real"]
            int_o = [v for v in outs[name] if c.fmu.var(v).type in ("Integer", "Enumeration")]
            other = [v for v in outs[name] if v not in real_o and v not in int_o]
            real_i = [v for v in ins[name] if c.fmu.var(v).type == "Real"]
            if other or len(real_i) != len(ins[name]):
                raise CosimError(f"component {name}: only Real and Integer outputs and Real "
                                 "inputs can be transferred or recorded")
            plan[name] = {
                "comp": c.inst._slave.component, "ticks": c.ticks,
                "do_step": f["fmi2DoStep"], "get_real": f["fmi2GetReal"],
                "set_real": f["fmi2SetReal"], "get_int": f["fmi2GetInteger"],
                "ro": real_o, "io": int_o, "ri": real_i,
                "ro_vr": (c_uint * len(real_o))(*[c.fmu.var(v).valueReference for v in real_o]),
                "ro_val": (c_double * len(real_o))(),
                "io_vr": (c_uint * len(int_o))(*[c.fmu.var(v).valueReference for v in int_o]),
                "io_val": (c_int * len(int_o))(),
                "ri_vr": (c_uint * len(real_i))(*[c.fmu.var(v).valueReference for v in real_i]),
                "ri_val": (c_double * len(real_i))(),
            }
        # wiring: (dst input index, src name, src output index)
        for name in plan:
            plan[name]["wires"] = []
        for con in self.system.connections:
            s, d = plan[con.start_element], plan[con.end_element]
            d["wires"].append((d["ri"].index(con.end_connector), con.start_element,
                               s["ro"].index(con.start_connector)))
        return plan

    def _loop(self, plan: dict, record: list[str], n_ticks: int, every: int,
              progress: Callable[[float, float], None] | None) -> Result:
        base, t0, mode = self.base_step, self.system.start_time, self.mode
        names = list(plan)
        ticks = {n: plan[n]["ticks"] for n in names}
        # new[n]: outputs after n's last doStep (they belong to the end of that step);
        # pub[n]: what the others see under the default rule (n's output at its last step
        # end at or before now)
        new: dict[str, list] = {}
        new_int: dict[str, list] = {}
        steps = dict.fromkeys(names, 0)
        calls = 0

        def fetch(n: str) -> None:
            nonlocal calls
            p = plan[n]
            if p["ro"]:
                st = p["get_real"](p["comp"], p["ro_vr"], len(p["ro"]), p["ro_val"])
                calls += 1
                if st > _FMI_WARNING:
                    self._raise(n, "fmi2GetReal", st)
                new[n] = p["ro_val"][:]
            else:
                new[n] = []
            if p["io"]:
                st = p["get_int"](p["comp"], p["io_vr"], len(p["io"]), p["io_val"])
                calls += 1
                if st > _FMI_WARNING:
                    self._raise(n, "fmi2GetInteger", st)
                new_int[n] = p["io_val"][:]
            else:
                new_int[n] = []

        def push(n: str, source: dict, only_finishing: int | None = None) -> None:
            nonlocal calls
            p = plan[n]
            if not p["ri"]:
                return
            val = p["ri_val"]
            for k, src, j in p["wires"]:
                if only_finishing is None or only_finishing % ticks[src] == 0:
                    val[k] = source[src][j]
            st = p["set_real"](p["comp"], p["ri_vr"], len(p["ri"]), val)
            calls += 1
            if st > _FMI_WARNING:
                self._raise(n, "fmi2SetReal", st, inputs=dict(zip(p["ri"], val, strict=True)))

        # columns to record: (component, kind, index); kind 0 Real out, 1 Integer out, 2 input
        cols = []
        for key in record:
            comp, _, var = key.partition(".")
            p = plan[comp]
            if var in p["ro"]:
                cols.append((comp, 0, p["ro"].index(var)))
            elif var in p["io"]:
                cols.append((comp, 1, p["io"].index(var)))
            else:  # a connected input: record what it was given
                cols.append((comp, 2, p["ri"].index(var)))
        n_rows = n_ticks // every + 1
        rows = np.empty((n_rows, len(cols) + 1))
        row = 0
        pub_int: dict[str, list] = {}

        def sample(tick: int) -> None:
            nonlocal row
            r = rows[row]
            r[0] = t0 + tick * base
            # each component shows the output of its last step that ended by now
            # (ecos: of its last step)
            for c, (comp, kind, k) in enumerate(cols):
                done = mode == "ecos" or tick % ticks[comp] == 0
                if kind == 0:
                    r[c + 1] = (new if done else pub)[comp][k]
                elif kind == 1:
                    r[c + 1] = (new_int if done else pub_int)[comp][k]
                else:
                    r[c + 1] = plan[comp]["ri_val"][k]
            row += 1

        for n in names:
            fetch(n)
        pub = {n: new[n] for n in names}
        pub_int.update(new_int)
        for n in names:
            push(n, pub)  # the inputs at t0, as propagated during initialization
        sample(0)
        report_every = max(1, n_ticks // 20)
        start = _time.perf_counter()
        for tick in range(n_ticks):
            due = [n for n in names if tick % ticks[n] == 0]
            if tick:
                for n in due:  # their previous step ended now: publish it
                    pub[n] = new[n]
                    pub_int[n] = new_int[n]
                if mode == "default":
                    for n in due:
                        push(n, pub)
                elif mode == "ecos":
                    for n in names:
                        push(n, new)
                else:
                    for n in due:
                        push(n, new, only_finishing=tick)
            t = t0 + tick * base
            for n in due:
                p = plan[n]
                st = p["do_step"](p["comp"], c_double(t), c_double(p["ticks"] * base), 1)
                calls += 1
                if st > _FMI_WARNING:
                    self._raise(n, f"fmi2DoStep(t = {t!r})", st)
                steps[n] += 1
                fetch(n)
            if (tick + 1) % every == 0:
                sample(tick + 1)
            if progress is not None and (tick + 1) % report_every == 0:
                progress((tick + 1) * base, n_ticks * base)
        wall = _time.perf_counter() - start
        dtype = [("time", "f8")] + [(k, "i8" if c[1] == 1 else "f8")
                                    for k, c in zip(record, cols, strict=True)]
        data = np.empty(row, dtype=dtype)
        data["time"] = rows[:row, 0]
        for c, key in enumerate(record):
            data[key] = rows[:row, c + 1]
        return Result(data, steps, wall, calls)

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
