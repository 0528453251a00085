"""One FMI 2.0 co-simulation FMU instance on FMPy, addressed by variable names.

Nothing here assumes PythonFMU or these blocks.  Every FMI call goes through
FMPy, which raises on a bad status; the errors are re-raised naming the
instance, and the FMU's log messages are kept so the error can quote them.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Mapping
from ctypes import byref
from pathlib import Path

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


class FmuError(RuntimeError):
    """An FMU refused a call or a value: names the instance, the variable and the value.
    `status` is the FMI status the FMU returned, where there was one."""

    def __init__(self, message: str, status: int | None = None) -> None:
        super().__init__(message)
        if status is None and isinstance(message, str):
            m = re.search(r"failed with status (\d)", message)
            status = int(m.group(1)) if m else None
        self.status = status


class Fmu:
    """A loaded FMU (extracted once); `instantiate` makes independent instances."""

    def __init__(self, path: str | Path, unzip_dir: str | Path | None = None) -> None:
        self.path = Path(path)
        if not self.path.exists():
            raise FmuError(f"FMU not found: {self.path}")
        self.md: ModelDescription = read_model_description(str(self.path))
        if self.md.coSimulation is None:
            raise FmuError(f"{self.path.name}: not a co-simulation FMU")
        self._unzip_dir = str(unzip_dir) if unzip_dir else None
        self.variables = {v.name: v for v in self.md.modelVariables}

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
        return Instance(self, instance_name, logging)


def _log(env: object, instance: bytes, status: int, category: bytes, message: bytes) -> None:
    inst = _INSTANCES.get(env or 0)
    if inst is not None:
        inst.messages.append(message.decode(errors="replace"))
        inst.statuses.append(status)


_INSTANCES: dict[int, Instance] = {}
_NEXT_KEY = 0
_LOGGER = fmi2CallbackLoggerTYPE(_log)
_CALLOC = fmi2CallbackAllocateMemoryTYPE(calloc)
_FREE = fmi2CallbackFreeMemoryTYPE(free)


class Instance:
    """One FMU instance.  Never reused after `free`."""

    def __init__(self, fmu: Fmu, name: str, logging: bool = False) -> None:
        self.fmu, self.name = fmu, name
        self.messages: list[str] = []
        self._slave = FMU2Slave(guid=fmu.md.guid, unzipDirectory=fmu.unzip_dir,
                                modelIdentifier=fmu.md.coSimulation.modelIdentifier,
                                instanceName=name)
        self._freed = False
        self.failed = False
        self.statuses: list[int] = []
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
        self._slave.instantiate(callbacks=self._callbacks, loggingOn=logging)
        self.time = 0.0

    @property
    def slave(self) -> FMU2Slave:
        """FMPy's object, for calls this class does not wrap."""
        return self._slave

    # ------------------------------------------------------------ by name
    def refs(self, names: Iterable[str]) -> tuple[list[int], list[str]]:
        vs = [self.fmu.var(n) for n in names]
        return [v.valueReference for v in vs], [v.type for v in vs]

    def set(self, values: Mapping[str, float]) -> None:
        for name, value in values.items():
            v = self.fmu.var(name)
            try:
                if v.type == "Real":
                    self._slave.setReal([v.valueReference], [float(value)])
                elif v.type in ("Integer", "Enumeration"):
                    self._slave.setInteger([v.valueReference], [int(value)])
                elif v.type == "Boolean":
                    self._slave.setBoolean([v.valueReference], [bool(value)])
                else:
                    self._slave.setString([v.valueReference], [str(value)])
            except Exception as exc:
                raise FmuError(f"{self.name}: setting {name} = {value!r} failed: "
                               f"{exc}{self._log_tail()}") from exc

    def get(self, names: Iterable[str]) -> list[float]:
        out = []
        for name in names:
            try:
                out.append(self._get_one(name))
            except FmuError:
                raise
            except Exception as exc:
                raise FmuError(f"{self.name}: getting {name} failed: {exc}"
                               f"{self._log_tail()}") from exc
        return out

    def _get_one(self, name: str) -> float | int | bool | str:
        v = self.fmu.var(name)
        vr = [v.valueReference]
        if v.type == "Real":
            return self._slave.getReal(vr)[0]
        if v.type in ("Integer", "Enumeration"):
            return self._slave.getInteger(vr)[0]
        if v.type == "Boolean":
            return self._slave.getBoolean(vr)[0]
        return self._slave.getString(vr)[0]

    # ---------------------------------------------------------- lifecycle
    def setup(self, start_time: float = 0.0, start_values: Mapping[str, float] | None = None,
              inputs: Mapping[str, float] | None = None) -> None:
        """Start values and initial inputs, then through initialization mode."""
        try:
            self._slave.setupExperiment(startTime=start_time)
            self.set(start_values or {})
            self._slave.enterInitializationMode()
            self.set(inputs or {})
            self._slave.exitInitializationMode()
        except FmuError:
            raise
        except Exception as exc:
            raise FmuError(f"{self.name}: initialization failed: {exc}{self._log_tail()}") \
                from exc
        self.time = start_time

    def step(self, t: float, dt: float) -> None:
        try:
            self._slave.doStep(currentCommunicationPoint=t, communicationStepSize=dt)
        except Exception as exc:
            raise FmuError(f"{self.name}: doStep(t = {t!r}, dt = {dt!r}) failed: "
                           f"{exc}{self._log_tail()}") from exc
        self.time = t + dt

    def _log_tail(self) -> str:
        """The FMU's last warnings and errors (its last messages if it gave none), for an
        error message; the instance counts as failed from then on (no fmi2Terminate)."""
        self.failed = True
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
        try:
            if not self.failed:  # after an error only fmi2FreeInstance is allowed
                self._slave.fmi2Terminate(self._slave.component)
        finally:
            # no freeLibrary: ctypes never unloads a library by itself
            self._slave.fmi2FreeInstance(self._slave.component)


def finite(values: Iterable[float]) -> bool:
    return all(math.isfinite(v) for v in values)
