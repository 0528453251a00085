"""One FMI 2.0 co-simulation FMU instance on FMPy, addressed by variable names.

Nothing here assumes PythonFMU or any particular model.  Every FMI call goes
through FMPy, which raises on a bad status; the errors are re-raised as
`FmuError` naming the instance, with the status FMPy reports and the FMU's last
log messages.  For the master's stepping loop, `Instance.raw` hands out the
FMU's own C functions (loaded from its library, independent of FMPy's wrappers).
"""

from __future__ import annotations

import ctypes
from collections.abc import Callable, Iterable, Mapping
from ctypes import CFUNCTYPE, POINTER, byref, c_double, c_int, c_uint, c_void_p
from pathlib import Path
from typing import NamedTuple, TypeVar

from fmpy import calloc, extract, free, read_model_description
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmpy.logging import addLoggerProxy
from fmpy.model_description import ModelDescription

from ..errors import FmuError

STATUS = {0: "OK", 1: "warning", 2: "discard", 3: "error", 4: "fatal", 5: "pending"}
T = TypeVar("T")


class Fmu:
    """A loaded FMU (extracted once); `instantiate` makes independent instances."""

    def __init__(self, path: str | Path, unzip_dir: str | Path | None = None) -> None:
        self.path = Path(path)
        if not self.path.is_file():
            raise FmuError(f"FMU not found: {self.path}")
        try:
            self.md: ModelDescription = read_model_description(str(self.path))
        except Exception as exc:  # FMPy raises many kinds for a broken archive
            raise FmuError(f"{self.path}: cannot read its model description: {exc}") from None
        if self.md.coSimulation is None:
            raise FmuError(f"{self.path.name}: not a co-simulation FMU")
        self._unzip_dir = str(unzip_dir) if unzip_dir else None
        self.variables = {v.name: v for v in self.md.modelVariables}
        self.system_names: dict[str, str] = {}  # FMU name -> the system's, where mapped

    def use_names(self, mapping: Mapping[str, str]) -> None:
        """Address variables by the system's names too ({system name: FMU name}); a mapped
        name takes precedence over an FMU variable of the same name."""
        own = {v.name: v for v in self.md.modelVariables}
        for sys_name, fmu_name in mapping.items():
            self.variables[sys_name] = own[fmu_name]
            self.system_names[fmu_name] = sys_name

    @property
    def single_instance(self) -> bool:
        return bool(self.md.coSimulation.canBeInstantiatedOnlyOncePerProcess)

    @property
    def unzip_dir(self) -> str:
        """Extracted on first use: reading the model description needs no extraction."""
        if self._unzip_dir is None:
            self._unzip_dir = extract(str(self.path))
        return self._unzip_dir

    def var(self, name: str):  # noqa: ANN201 - fmpy's ScalarVariable
        try:
            return self.variables[name]
        except KeyError:
            raise FmuError(f"{self.md.modelName}: no variable {name!r}") from None

    def instantiate(self, instance_name: str, logging: bool = False) -> Instance:
        """A new instance.  An FMU that can be instantiated only once per process is
        refused a second time in this process (free or not): run it in a fresh one."""
        if self.single_instance:
            key = (str(self.path.resolve()), self.md.guid)
            if key in _SINGLE_USED:
                raise FmuError(f"{self.path.name} can be instantiated only once per process "
                               "(canBeInstantiatedOnlyOncePerProcess) and was already "
                               "instantiated in this one: run it in a new process")
            _SINGLE_USED.add(key)
        return Instance(self, instance_name, logging)


def _log(env: object, instance: bytes, status: int, category: bytes, message: bytes) -> None:
    inst = _INSTANCES.get(env or 0)
    if inst is not None:
        inst.messages.append(message.decode(errors="replace"))
        inst.statuses.append(status)


_INSTANCES: dict[int, Instance] = {}
_SINGLE_USED: set[tuple[str, str]] = set()  # single-instance FMUs instantiated here
_NEXT_KEY = 0
_LOGGER = fmi2CallbackLoggerTYPE(_log)
_CALLOC = fmi2CallbackAllocateMemoryTYPE(calloc)
_FREE = fmi2CallbackFreeMemoryTYPE(free)


class RawFunctions(NamedTuple):
    """The FMU's C functions the stepping loop calls, and its instance pointer."""

    component: c_void_p
    do_step: Callable[..., int]
    get_real: Callable[..., int]
    set_real: Callable[..., int]
    get_integer: Callable[..., int]
    set_integer: Callable[..., int]


_VR_ARRAY = POINTER(c_uint)
_PROTOTYPES = {
    "fmi2DoStep": CFUNCTYPE(c_int, c_void_p, c_double, c_double, c_int),
    "fmi2GetReal": CFUNCTYPE(c_int, c_void_p, _VR_ARRAY, ctypes.c_size_t, POINTER(c_double)),
    "fmi2SetReal": CFUNCTYPE(c_int, c_void_p, _VR_ARRAY, ctypes.c_size_t, POINTER(c_double)),
    "fmi2GetInteger": CFUNCTYPE(c_int, c_void_p, _VR_ARRAY, ctypes.c_size_t, POINTER(c_int)),
    "fmi2SetInteger": CFUNCTYPE(c_int, c_void_p, _VR_ARRAY, ctypes.c_size_t, POINTER(c_int)),
}


class Instance:
    """One FMU instance.  Never reused after `free`."""

    def __init__(self, fmu: Fmu, name: str, logging: bool = False) -> None:
        self.fmu, self.name = fmu, name
        self.messages: list[str] = []
        self.statuses: list[int] = []
        self.failed = False  # after an FMI error only fmi2FreeInstance is allowed
        self._stepping = False  # fmi2Terminate only from step mode
        self.time = 0.0
        self._freed = False
        self._slave: FMU2Slave | None = None
        # FMPy's native logger proxy keeps one Python logger for the whole process, so
        # every instance gets the same one and messages find their instance through the
        # componentEnvironment pointer
        global _NEXT_KEY
        _NEXT_KEY += 1
        self._key = _NEXT_KEY
        _INSTANCES[self._key] = self
        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = _LOGGER
        self._callbacks.allocateMemory = _CALLOC
        self._callbacks.freeMemory = _FREE
        self._callbacks.componentEnvironment = self._key
        addLoggerProxy(byref(self._callbacks))
        try:
            self._slave = FMU2Slave(guid=fmu.md.guid, unzipDirectory=fmu.unzip_dir,
                                    modelIdentifier=fmu.md.coSimulation.modelIdentifier,
                                    instanceName=name)
            self._slave.instantiate(callbacks=self._callbacks, loggingOn=logging)
        except Exception as exc:
            _INSTANCES.pop(self._key, None)
            self._freed = True
            raise FmuError(f"{name}: cannot instantiate {fmu.path.name}: {exc}"
                           f"{self.log_tail()}", getattr(exc, "status", None)) from None

    @property
    def slave(self) -> FMU2Slave:
        """FMPy's object, for calls this class does not wrap (FMU state, reset)."""
        return self._slave

    # ------------------------------------------------------------ calls
    def _call(self, what: str, fn: Callable[..., T], *args: object, **kwargs: object) -> T:
        """Run one FMI call; on failure the instance counts as failed and the error
        carries FMPy's status and the FMU's last messages."""
        try:
            return fn(*args, **kwargs)
        except Exception as exc:
            self.failed = True
            raise FmuError(f"{self.name}: {what} failed: {exc}{self.log_tail()}",
                           getattr(exc, "status", None)) from None

    def raw(self) -> RawFunctions:
        """The FMU's own C functions for a fast loop (each call returns an fmi2Status)."""
        dll = self._slave.dll
        fns = [_PROTOTYPES[n]((n, dll)) for n in ("fmi2DoStep", "fmi2GetReal", "fmi2SetReal",
                                                   "fmi2GetInteger", "fmi2SetInteger")]
        return RawFunctions(self._slave.component, *fns)

    # ------------------------------------------------------------ by name
    def set(self, values: Mapping[str, float]) -> None:
        s = self._slave
        setters = {"Real": (s.setReal, float), "Integer": (s.setInteger, int),
                   "Enumeration": (s.setInteger, int), "Boolean": (s.setBoolean, bool)}
        for name, value in values.items():
            v = self.fmu.var(name)
            setter, cast = setters.get(v.type, (s.setString, str))
            self._call(f"setting {name} = {value!r}", setter, [v.valueReference], [cast(value)])

    def get(self, names: Iterable[str]) -> list[float]:
        s = self._slave
        getters = {"Real": s.getReal, "Integer": s.getInteger, "Enumeration": s.getInteger,
                   "Boolean": s.getBoolean}
        out = []
        for name in names:
            v = self.fmu.var(name)
            getter = getters.get(v.type, s.getString)
            out.append(self._call(f"getting {name}", getter, [v.valueReference])[0])
        return out

    # ---------------------------------------------------------- lifecycle
    def setup_experiment(self, start_time: float) -> None:
        self._call("fmi2SetupExperiment", self._slave.setupExperiment, startTime=start_time)
        self.time = start_time

    def enter_initialization_mode(self) -> None:
        self._call("fmi2EnterInitializationMode", self._slave.enterInitializationMode)

    def exit_initialization_mode(self) -> None:
        self._call("fmi2ExitInitializationMode", self._slave.exitInitializationMode)
        self._stepping = True

    def setup(self, start_time: float = 0.0, start_values: Mapping[str, float] | None = None,
              inputs: Mapping[str, float] | None = None) -> None:
        """Start values and initial inputs, then through initialization mode."""
        self.setup_experiment(start_time)
        self.set(start_values or {})
        self.enter_initialization_mode()
        self.set(inputs or {})
        self.exit_initialization_mode()

    def step(self, t: float, dt: float) -> None:
        self._call(f"doStep(t = {t!r}, dt = {dt!r})", self._slave.doStep,
                   currentCommunicationPoint=t, communicationStepSize=dt)
        self.time = t + dt

    def log_tail(self) -> str:
        """The FMU's last warnings and errors (its last messages if it gave none), as a
        clause for an error message.  Reading it changes nothing."""
        bad = [m for m, st in zip(self.messages, self.statuses, strict=True) if st >= 1]
        tail = (bad or self.messages)[-3:]
        return ("; the FMU said: " + " | ".join(tail)) if tail else ""

    def free(self) -> None:
        """Terminate and free the instance; the FMU's library stays loaded.

        FMPy's freeInstance also unloads the shared library.  A library that still
        runs code of its own (PythonFMU keeps an interpreter worker thread) then
        crashes the process when it is loaded again, so libraries are kept for the
        life of the process, as most FMI masters do.
        """
        if self._freed:
            return
        self._freed = True
        _INSTANCES.pop(self._key, None)
        s = self._slave
        try:
            if not self.failed and self._stepping:  # fmi2Terminate from step mode only
                s.fmi2Terminate(s.component)
        finally:
            # no freeLibrary: ctypes never unloads a library by itself
            s.fmi2FreeInstance(s.component)
