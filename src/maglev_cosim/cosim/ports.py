"""One component's prepared FMI calls and value buffers for the stepping loop.

The loop calls the FMU's C functions directly (`Instance.raw`) on ctypes arrays
prepared once: the connected outputs (one buffer that every destination reads
from), the outputs only recorded, the connected inputs.  A bad status goes to
`on_error`, which raises.
"""

from __future__ import annotations

import time as _time
from collections.abc import Callable
from ctypes import c_double, c_int, c_uint

from .fmu import Instance

_FMI_WARNING = 1


class Port:
    """Buffers and calls of one component; `wires` feed its inputs from sources' buffers."""

    def __init__(self, name: str, inst: Instance, ticks: int, connected_out: list[str],
                 connected_in: list[str], recorded_real: list[str],
                 recorded_int: list[str]) -> None:
        raw = inst.raw()
        self.name, self.ticks, self.inst = name, ticks, inst
        self.c = raw.component
        self.raw = raw  # the FMU's own functions, also when `instrument` wraps the calls
        self.do_step, self.get_real = raw.do_step, raw.get_real
        self.set_real, self.get_int = raw.set_real, raw.get_integer
        self.set_int = raw.set_integer
        vr = inst.fmu.var

        def refs(names: list[str]) -> object:
            return (c_uint * len(names))(*[vr(v).valueReference for v in names])

        self.co, self.co_vr, self.co_val = connected_out, refs(connected_out), \
            (c_double * len(connected_out))()
        self.ri, self.ri_vr, self.ri_val = connected_in, refs(connected_in), \
            (c_double * len(connected_in))()
        self.rr, self.rr_vr, self.rr_val = recorded_real, refs(recorded_real), \
            (c_double * len(recorded_real))()
        self.rn, self.rn_vr, self.rn_val = recorded_int, refs(recorded_int), \
            (c_int * len(recorded_int))()
        # (input slot, source buffer, source slot, source port, a, b): the input gets
        # a * source + b (unit conversions and transformation), or the source itself
        # when a is None
        self.wires: list[tuple[int, object, int, Port, float | None, float]] = []
        self.steps = 0
        self.calls = 0
        self.on_error: Callable[..., None] = lambda *a, **k: None
        self.drive: Drive | None = None  # events and signals on this component

    def buffer_of(self, var: str) -> tuple[object, int] | None:
        """The buffer and slot that hold a variable's latest value, if any."""
        for names, arr in ((self.co, self.co_val), (self.rr, self.rr_val),
                           (self.ri, self.ri_val), (self.rn, self.rn_val)):
            if var in names:
                return arr, names.index(var)
        return None

    def fetch(self) -> None:
        """Read the connected outputs."""
        if self.co:
            self.calls += 1
            st = self.get_real(self.c, self.co_vr, len(self.co), self.co_val)
            if st > _FMI_WARNING:
                self.on_error(self.name, "fmi2GetReal", st)

    def fetch_recorded(self) -> None:
        """Read the outputs that are only recorded."""
        if self.rr:
            self.calls += 1
            st = self.get_real(self.c, self.rr_vr, len(self.rr), self.rr_val)
            if st > _FMI_WARNING:
                self.on_error(self.name, "fmi2GetReal", st)
        if self.rn:
            self.calls += 1
            st = self.get_int(self.c, self.rn_vr, len(self.rn), self.rn_val)
            if st > _FMI_WARNING:
                self.on_error(self.name, "fmi2GetInteger", st)

    def push(self, finishing_tick: int | None = None) -> None:
        """Set the connected inputs from the sources' buffers; with `finishing_tick`, only
        from sources that finish a step at that tick (libcosim's rule)."""
        if not self.ri:
            return
        val = self.ri_val
        if finishing_tick is None:
            for k, arr, j, _, a, b in self.wires:
                val[k] = arr[j] if a is None else a * arr[j] + b
        else:
            for k, arr, j, src, a, b in self.wires:
                if finishing_tick % src.ticks == 0:
                    val[k] = arr[j] if a is None else a * arr[j] + b
        self.calls += 1
        st = self.set_real(self.c, self.ri_vr, len(self.ri), val)
        if st > _FMI_WARNING:
            self.on_error(self.name, "fmi2SetReal", st,
                          inputs=dict(zip(self.ri, val, strict=True)))

    def step(self, t: float, dt: float) -> None:
        self.calls += 1
        st = self.do_step(self.c, t, dt, 1)
        if st > _FMI_WARNING:
            self.on_error(self.name, f"fmi2DoStep(t = {t!r})", st)
        self.steps += 1


def instrument(ports: dict[str, Port]) -> dict:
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


class Drive:
    """Events and signals of one component, applied at its step starts: every event due
    by then (once), then every signal at the step start time."""

    def __init__(self, port: Port, events: list[tuple[int, str, float]],
                 signals: list[tuple[str, object]]) -> None:
        fmu = port.inst.fmu
        self.port = port
        # (tick, variable, type, value), in time order (stable for equal ticks)
        self.events = sorted(((tick, var, fmu.var(var).type, value)
                              for tick, var, value in events), key=lambda e: e[0])
        self.next = 0
        self.sig = [s for _, s in signals]
        self.sig_names = [v for v, _ in signals]
        # the signals' inputs join the port's connected inputs: one fmi2SetReal a step
        # sets both (apply writes the values, push sends them)
        first = len(port.ri)
        port.ri = port.ri + self.sig_names
        port.ri_vr = (c_uint * len(port.ri))(*list(port.ri_vr),
                                              *[fmu.var(v).valueReference
                                                for v in self.sig_names])
        old_val = list(port.ri_val)
        port.ri_val = (c_double * len(port.ri))(*old_val, *([0.0] * len(self.sig)))
        self.sig_slots = list(range(first, len(port.ri)))
        # a driven variable that is recorded shows the value just set, without a get
        self.sig_rec = [port.buffer_of(v) for v in self.sig_names]

    def _show(self, var: str, value: float) -> None:
        where = self.port.buffer_of(var)
        if where is not None:
            where[0][where[1]] = value

    def apply(self, tick: int, t: float) -> None:
        p = self.port
        ev = self.events
        while self.next < len(ev) and ev[self.next][0] <= tick:
            _, var, typ, value = ev[self.next]
            self.next += 1
            vr = (c_uint * 1)(p.inst.fmu.var(var).valueReference)
            p.calls += 1
            if typ == "Real":
                st = p.set_real(p.c, vr, 1, (c_double * 1)(value))
            else:
                st = p.set_int(p.c, vr, 1, (c_int * 1)(int(value)))
            if st > _FMI_WARNING:
                p.on_error(p.name, f"setting {var} = {value!r} (event at t = {t!r})", st)
            self._show(var, value if typ == "Real" else int(value))
        if self.sig:
            val, slots = p.ri_val, self.sig_slots
            for k, s in enumerate(self.sig):
                x = s.value(t)
                val[slots[k]] = x
                rec = self.sig_rec[k]
                if rec is not None and rec[0] is not val:
                    rec[0][rec[1]] = x
