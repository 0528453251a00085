"""The stepping loop compiled: master.py's plan handed to a small C routine
(native/loop.c) that calls the FMUs' fmi2 functions through their pointers.

The routine is compiled with the machine's C compiler on first use and kept in a
cache folder (``$MAGLEV_COSIM_CACHE``, else ``$XDG_CACHE_HOME/maglev-cosim``, else
``~/.cache/maglev-cosim``), named by the hash of its source and flags.  Where no
compiler is found, `available()` says why and the master runs its Python loop, which
stays the reference: the two make the same FMI calls in the same order and record the
same values, bit for bit (tests).

Python keeps what is not hot: events and signals (a callback at the step starts of a
driven component), progress, Ctrl-C (looked at between chunks of base steps that take
about `CHUNK_SECONDS` each), errors (the routine returns at the failed call; Python
raises as its own loop would), the record (the routine fills the recorder's chunks in
place).
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
import tempfile
import time
from collections.abc import Callable
from ctypes import (
    CFUNCTYPE,
    POINTER,
    Structure,
    c_double,
    c_int,
    c_int32,
    c_int64,
    c_void_p,
)
from pathlib import Path

from ..errors import CosimError
from .ports import Port
from .result import Recorder

SOURCE = Path(__file__).resolve().parent / "native" / "loop.c"
FLAGS = ("-O2", "-ffp-contract=off", "-fno-fast-math", "-std=c11", "-fPIC", "-shared")
# Python looks at Ctrl-C and progress between chunks of base steps, sized to take
# about CHUNK_SECONDS each: Ctrl-C stops a run within some tens of milliseconds
CHUNK_TICKS = 256  # the first chunk
CHUNK_SECONDS = 0.02
_MAX_CHUNK = 1 << 22
MAX_PORTS = 4096  # loop.c's

_MODES = {"default": 0, "libcosim": 1, "ecos": 2}
_CALLS = ("fmi2DoStep", "fmi2GetReal", "fmi2SetReal", "fmi2GetInteger")
_DONE, _CHUNK, _ERROR, _CALLBACK = 0, 1, 2, 3
_DriveFn = CFUNCTYPE(c_int, c_int, c_int64, c_double)


class _Wire(Structure):
    _fields_ = [("k", c_int32), ("src", c_int32), ("j", c_int32), ("mapped", c_int32),
                ("a", c_double), ("b", c_double)]


class _Port(Structure):
    _fields_ = [("c", c_void_p), ("do_step", c_void_p), ("get_real", c_void_p),
                ("set_real", c_void_p), ("get_int", c_void_p), ("ticks", c_int64),
                ("n_co", c_int64), ("n_ri", c_int64), ("n_rr", c_int64), ("n_rn", c_int64),
                ("n_wires", c_int64),
                ("co_vr", c_void_p), ("ri_vr", c_void_p), ("rr_vr", c_void_p),
                ("rn_vr", c_void_p),
                ("co_val", c_void_p), ("ri_val", c_void_p), ("rr_val", c_void_p),
                ("rn_val", c_void_p), ("wires", c_void_p),
                ("has_drive", c_int32), ("pad", c_int32),
                ("steps", c_int64), ("calls", c_int64),
                ("n_in", c_int64 * 4), ("ns_in", c_int64 * 4)]


class _Column(Structure):
    _fields_ = [("src", c_int32), ("port", c_int32), ("k", c_int32), ("pad", c_int32)]


class _Plan(Structure):
    _fields_ = [("n_ports", c_int64), ("n_cols", c_int64), ("ports", POINTER(_Port)),
                ("cols", POINTER(_Column)), ("t0", c_double), ("base", c_double),
                ("n_ticks", c_int64), ("every", c_int64), ("mode", c_int32),
                ("timing", c_int32), ("drive", _DriveFn), ("tick", c_int64),
                ("done", c_int32), ("pad", c_int32), ("err_port", c_int32),
                ("err_call", c_int32), ("err_status", c_int32), ("pad2", c_int32),
                ("err_t", c_double)]


_lib: ctypes.CDLL | None = None
_why_not: str | None = None


def _cache_dir() -> Path:
    if os.environ.get("MAGLEV_COSIM_CACHE"):
        return Path(os.environ["MAGLEV_COSIM_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "maglev-cosim"


def _compile() -> ctypes.CDLL:
    cc = os.environ.get("CC") or shutil.which("gcc") or shutil.which("cc")
    if cc is None:
        raise CosimError("no C compiler (gcc or cc) on PATH")
    digest = hashlib.sha256(SOURCE.read_bytes() + " ".join(FLAGS).encode()
                            + cc.encode()).hexdigest()[:16]
    lib = _cache_dir() / f"loop-{digest}.so"
    try:
        return _load(lib)
    except OSError:  # not there yet, or damaged: (re)compiled
        pass
    lib.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=".loop-", suffix=".so", dir=lib.parent)
    os.close(fd)
    try:
        done = subprocess.run([cc, *FLAGS, str(SOURCE), "-o", tmp], capture_output=True,
                              text=True)
        if done.returncode:
            raise CosimError(f"compiling {SOURCE.name} failed: {done.stderr.strip()}")
        os.replace(tmp, lib)  # another process may have done the same: either is fine
    finally:
        Path(tmp).unlink(missing_ok=True)
    return _load(lib)


def _load(lib: Path) -> ctypes.CDLL:
    dll = ctypes.CDLL(str(lib))
    dll.loop_run.restype = c_int
    dll.loop_run.argtypes = [POINTER(_Plan), c_void_p, POINTER(c_int64), c_int64, c_int64]
    dll.loop_sizes.restype = c_int64
    dll.loop_sizes.argtypes = [c_int64]
    for k, s in enumerate((_Wire, _Port, _Column, _Plan)):
        if dll.loop_sizes(k) != ctypes.sizeof(s):
            raise CosimError(f"{lib}: {s.__name__} is {dll.loop_sizes(k)} bytes in C, "
                             f"{ctypes.sizeof(s)} in Python")
    return dll


def available() -> str | None:
    """None if the compiled loop can run here, else why not (compiled once)."""
    global _lib, _why_not
    if _lib is None and _why_not is None:
        try:
            _lib = _compile()
        except (CosimError, OSError) as exc:
            _why_not = str(exc)
    return _why_not


def _addr(x: object) -> int | None:
    return ctypes.cast(x, c_void_p).value


class CompiledLoop:
    """One run's plan in C structures; `run` steps it to the end or to an error."""

    def __init__(self, comps: list[Port], cols: list[tuple[object, int]], t0: float,
                 base: float, n_ticks: int, every: int, mode: str, timing: bool) -> None:
        why = available()
        if why is not None:
            raise CosimError(f"the compiled loop cannot run: {why}")
        if len(comps) > MAX_PORTS:
            raise CosimError(f"the compiled loop runs at most {MAX_PORTS} components "
                             f"({len(comps)} here)")
        self.comps = comps
        index = {id(p): i for i, p in enumerate(comps)}
        self._keep: list[object] = []  # what the C structures point into
        self.ports = (_Port * len(comps))()
        for i, p in enumerate(comps):
            cp = self.ports[i]
            cp.c = p.c.value if isinstance(p.c, c_void_p) else p.c
            cp.do_step, cp.get_real = _addr(p.raw.do_step), _addr(p.raw.get_real)
            cp.set_real, cp.get_int = _addr(p.raw.set_real), _addr(p.raw.get_integer)
            cp.ticks = p.ticks
            cp.n_co, cp.n_ri, cp.n_rr, cp.n_rn = len(p.co), len(p.ri), len(p.rr), len(p.rn)
            cp.co_vr, cp.ri_vr = _addr(p.co_vr), _addr(p.ri_vr)
            cp.rr_vr, cp.rn_vr = _addr(p.rr_vr), _addr(p.rn_vr)
            cp.co_val, cp.ri_val = _addr(p.co_val), _addr(p.ri_val)
            cp.rr_val, cp.rn_val = _addr(p.rr_val), _addr(p.rn_val)
            wires = (_Wire * max(1, len(p.wires)))()
            for w, (k, _arr, j, src, a, b) in enumerate(p.wires):
                wires[w] = _Wire(k, index[id(src)], j, a is not None,
                                 0.0 if a is None else a, b)
            self._keep.append(wires)
            cp.wires, cp.n_wires = ctypes.addressof(wires), len(p.wires)
            cp.has_drive = p.drive is not None
            cp.steps, cp.calls = p.steps, p.calls
        self.cols = (_Column * max(1, len(cols)))()
        for c, (arr, k) in enumerate(cols):
            src, port = _source_of(arr, comps)
            self.cols[c] = _Column(src, index[id(port)], k, 0)
        self._errors: list[BaseException] = []
        self._drive = _DriveFn(self._apply_drive)
        self.plan = _Plan(len(comps), len(cols), self.ports, self.cols, t0, base, n_ticks,
                          every, _MODES[mode], int(timing), self._drive, 0, 0, 0, -1, -1, 0,
                          0, 0.0)

    def _apply_drive(self, i: int, tick: int, t: float) -> int:
        p, cp = self.comps[i], self.ports[i]
        try:
            p.calls = cp.calls  # the event's own calls count with the loop's
            p.drive.apply(tick, t)
            cp.calls = p.calls
            return 0
        except BaseException as exc:  # noqa: BLE001 - re-raised after the C returns
            self._errors.append(exc)
            return 1

    def _sync(self) -> None:
        for p, cp in zip(self.comps, self.ports, strict=True):
            p.steps, p.calls = cp.steps, cp.calls

    def run(self, rec: Recorder, stop: list[str], progress: Callable[[int], None] | None,
            report_at: Callable[[int], int]) -> int:
        """Step to the end; returns the tick reached (short of the end when `stop` was
        set).  `progress(tick)` is called at the ticks `report_at(tick)` gives.  An FMU
        error or an exception in an event or signal is raised with `.tick`."""
        plan, n_rows = self.plan, c_int64(0)
        chunk = CHUNK_TICKS
        try:
            while not plan.done:
                if stop:
                    return plan.tick
                rows, free = rec.free_rows()
                n_rows.value = 0
                limit = min(plan.n_ticks, plan.tick + chunk, report_at(plan.tick))
                began, at = time.perf_counter(), plan.tick
                st = _lib.loop_run(ctypes.byref(plan), rows.ctypes.data, ctypes.byref(n_rows),
                                   free, max(limit, plan.tick + 1))
                took = time.perf_counter() - began
                if plan.tick - at >= chunk and took < CHUNK_SECONDS / 2:
                    chunk = min(2 * chunk, _MAX_CHUNK)
                elif took > 2 * CHUNK_SECONDS:
                    chunk = max(16, chunk // 2)
                rec.advance(n_rows.value)
                self._sync()
                if st == _ERROR:
                    self._raise_failed_call()
                if st == _CALLBACK:
                    raise self._errors.pop()
                if progress is not None:
                    progress(plan.tick)
            return plan.n_ticks
        except BaseException as exc:
            exc.tick = plan.tick
            raise

    def _raise_failed_call(self) -> None:
        plan = self.plan
        p = self.comps[plan.err_port]
        call = _CALLS[plan.err_call]
        if call == "fmi2DoStep":
            p.on_error(p.name, f"fmi2DoStep(t = {plan.err_t!r})", plan.err_status)
        elif call == "fmi2SetReal":
            p.on_error(p.name, call, plan.err_status, inputs=dict(zip(p.ri, p.ri_val,
                                                                      strict=True)))
        else:
            p.on_error(p.name, call, plan.err_status)
        raise CosimError(f"component {p.name}: {call} returned {plan.err_status}")

    def add_call_times(self, timers: dict[tuple[str, str], list]) -> None:
        """Add the calls the C loop timed to `timers` ({(component, FMI function):
        [calls, seconds inside]}, `ports.instrument`'s, which has the calls made from
        Python: initialization, events)."""
        for p, cp in zip(self.comps, self.ports, strict=True):
            for k, fn in enumerate(_CALLS):
                acc = timers.setdefault((p.name, fn), [0, 0.0])
                acc[0] += cp.n_in[k]
                acc[1] += cp.ns_in[k] * 1e-9


def _source_of(arr: object, comps: list[Port]) -> tuple[int, Port]:
    for p in comps:
        for src, own in ((0, p.co_val), (1, p.rr_val), (2, p.ri_val), (3, p.rn_val)):
            if arr is own:
                return src, p
    raise CosimError("a recorded column has no buffer of the plan")

