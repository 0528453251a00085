"""The generic PythonFMU wrapper of a block: variables from the declaration, calls into
the plain model.  Bundled into every FMU (with pythonfmu's own Python part).

May import: the standard library, pythonfmu, ``maglev_cosim.errors`` and the
declaration machinery of ``maglev_cosim.model``; never a block's model directly
(the entry module names the block's interface and model class).

PythonFMU 0.7.0 turns any Python exception that leaves a callback into fmi2Fatal
and then keeps using objects it has already released, which can crash the host.
So nothing here lets an exception escape: errors are logged through the FMI
logger, the instance is marked failed, and `do_step` returns False (fmi2Discard)
from then on.
"""

from __future__ import annotations

import math
import sys
import traceback
import uuid

from pythonfmu import DefaultExperiment, Fmi2Slave
from pythonfmu.enums import Fmi2Status

from ..errors import ModelError, ParameterError
from ..model.declaration import INPUT, PARAMETER, BlockInterface, Variable
from . import model_description

_TIME_TOL = 1e-9  # relative tolerance on the communication point
RESET_VR = 0x7FFFFFFF  # not a variable: an fmi2SetInteger on it resets the instance (shim)


class BlockSlave(Fmi2Slave):
    """Subclasses set `interface` (a BlockInterface) and `model_class`."""

    interface: BlockInterface
    model_class: type

    def __init__(self, **kwargs: object) -> None:
        super().__init__(**kwargs)
        # PythonFMU puts the resources folder in front of sys.path at every instantiation
        # and never takes it out: keep one entry
        res = kwargs.get("resources")
        if res is not None and sys.path.count(res) > 1:
            first = sys.path.index(res)
            sys.path[:] = sys.path[:first + 1] + [p for p in sys.path[first + 1:] if p != res]
        itf = self.interface
        # the same GUID for the same build (the private package name carries its hash)
        self.guid = uuid.uuid5(uuid.NAMESPACE_URL, f"maglev-cosim:{type(self).__module__}")
        self.description = itf.description
        self.default_experiment = DefaultExperiment(start_time=0.0,
                                                    step_size=itf.default_step)
        self._in_index = {v.name: k for k, v in enumerate(itf.inputs)}
        self._out_index = {v.name: k for k, v in enumerate(itf.outputs)}
        self._u: list[float] = []
        self._reset_in_place()
        self._steps_k = self._out_index.get("steps")
        self._y: list | None = None  # outputs cached until an input, parameter or step
        # value reference (the declaration index) -> (where, index, variable): every
        # FMI get/set goes through this table, so PythonFMU's own variable registry
        # stays empty
        self._lut = []
        # ... but for `time`, the independent variable (model_description), after them
        self._time_vr = model_description.time_vr(itf)
        for var in itf.variables:
            if var.causality == PARAMETER:
                self._lut.append((0, var.name, var))
            elif var.causality == INPUT:
                self._lut.append((1, self._in_index[var.name], var))
            else:
                self._lut.append((2, self._out_index[var.name], var))

    # --------------------------------------------------------------- variables

    def to_xml(self, model_options: dict[str, str] | None = None) -> object:
        """The model description, from the declaration (see model_description.py)."""
        from pythonfmu import __version__ as pythonfmu_version

        return model_description.build(self.interface, str(self.guid),
                                       f"maglev-cosim with PythonFMU {pythonfmu_version}")

    def _reset_in_place(self) -> None:
        """Back to the state right after instantiation (start values, no model)."""
        itf = self.interface
        self._params = itf.default_parameters()
        self._u[:] = [v.start for v in itf.inputs]  # the same list: the model holds it
        self._model = None
        self._initialized = False
        self._failed: str | None = None
        self._time = 0.0
        self._steps = 0
        self._y = None

    # PythonFMU calls these with lists of value references (the declaration index).
    def get_real(self, vrs: list[int]) -> list[float]:
        return self._get(vrs, "Real")

    def get_integer(self, vrs: list[int]) -> list[int]:
        return self._get(vrs, "Integer")

    def _get(self, vrs: list[int], typ: str) -> list:
        out = []
        lut, n = self._lut, len(self._lut)
        for vr in vrs:
            if vr == self._time_vr and typ == "Real":  # the communication time
                out.append(self._time)
                continue
            if not 0 <= vr < n or lut[vr][2].type != typ:
                self._fail(ModelError(f"{self.interface.name}: value reference {vr} is not "
                                      f"a {typ} variable"))
                out.append(math.nan if typ == "Real" else 0)
                continue
            where, k, _ = lut[vr]
            if where == 2:
                if k == self._steps_k:
                    out.append(self._steps)
                else:
                    y = self._y
                    v = y[k] if y is not None else self._output(k)
                    if typ == "Integer":  # PythonFMU cannot turn NaN into an int
                        v = int(v) if v == v else 0
                    out.append(v)
            elif where == 1:
                out.append(int(self._u[k]) if typ == "Integer" else self._u[k])
            else:
                out.append(self._params[k])
        return out

    # There are no Boolean or String variables; PythonFMU's own versions would raise.
    def get_boolean(self, vrs: list[int]) -> list[bool]:
        return [self._no_such(vr, "Boolean") or False for vr in vrs]

    def get_string(self, vrs: list[int]) -> list[str]:
        return [self._no_such(vr, "String") or "" for vr in vrs]

    def set_boolean(self, vrs: list[int], values: list[bool]) -> None:
        for vr in vrs:
            self._no_such(vr, "Boolean")

    def set_string(self, vrs: list[int], values: list[str]) -> None:
        for vr in vrs:
            self._no_such(vr, "String")

    def _no_such(self, vr: int, typ: str) -> None:
        self._fail(ModelError(f"{self.interface.name}: value reference {vr} is not a {typ} "
                              "variable"))

    def set_real(self, vrs: list[int], values: list[float]) -> None:
        self._set(vrs, values, "Real")

    def set_integer(self, vrs: list[int], values: list[int]) -> None:
        self._set(vrs, values, "Integer")

    def _set(self, vrs: list[int], values: list, typ: str) -> None:
        lut, n = self._lut, len(self._lut)
        for vr, value in zip(vrs, values, strict=False):
            if vr == RESET_VR and typ == "Integer":
                # the native shim's fmi2Reset (and the reuse of a freed instance): in place,
                # because PythonFMU's own reset leaks a little memory every time
                self._reset_in_place()
                self.log_queue.clear()
                continue
            if vr == self._time_vr and typ == "Real":
                self._fail(ModelError(f"{self.interface.name}: time is the independent "
                                      f"variable and cannot be set (value {value!r})"))
                continue
            if not 0 <= vr < n or lut[vr][2].type != typ:
                self._fail(ModelError(f"{self.interface.name}: value reference {vr} is not "
                                      f"a {typ} variable"))
                continue
            where, k, var = lut[vr]
            if where == 1:
                if not math.isfinite(value):  # refused, and the old value stays
                    self._fail(ModelError(f"{self.interface.name}: input {var.name} = "
                                          f"{value!r} is not finite"))
                    continue
                self._u[k] = float(value)
                self._y = None
            elif where == 0:
                self._set_parameter(var, value)
            else:
                self._fail(ModelError(f"{self.interface.name}: {var.name} is an output and "
                                      f"cannot be set (value {value!r})"))

    def _set_parameter(self, var: Variable, value: float) -> None:
        try:
            if self._initialized:
                if var.variability != "tunable":
                    raise ParameterError(self.interface.name, var.name, value,
                                         "is a fixed parameter: it cannot change during a run")
                self._model.set_parameter(var.name, value)
            else:
                why = var.check(value)
                if why is not None:
                    raise ParameterError(self.interface.name, var.name, value, why)
                self._model = None  # rebuilt with the new value when next needed
            self._params[var.name] = value
            self._y = None
        except Exception as exc:  # noqa: BLE001 - must not escape into PythonFMU
            self._fail(exc)

    def _output(self, k: int) -> float:
        if k == self._steps_k:
            return self._steps
        if self._y is None:
            try:
                model = self._ensure_model()
                if model is None:  # failed before: say so, never a silent NaN
                    self._fail(ModelError(f"{self.interface.name}: no outputs after the "
                                          f"error: {self._failed}"))
                    return math.nan
                if not self._initialized:
                    self._restart(model)
                y = list(model.outputs())
                bad = [] if math.isfinite(sum(y)) else [  # (a sum can also overflow)
                    (v.name, x) for v, x in zip(self.interface.outputs, y, strict=False)
                    if not math.isfinite(x)]
                if bad:
                    raise ModelError(f"{self.interface.name}: output {bad[0][0]} = "
                                     f"{bad[0][1]!r} is not finite")
                self._y = y
            except Exception as exc:  # noqa: BLE001
                self._fail(exc)
                return math.nan
        return self._y[k]

    # ---------------------------------------------------------------- model
    def _ensure_model(self) -> object | None:
        if self._model is None and self._failed is None:
            try:
                model = self.model_class(self._params)
                model.u = self._u  # the wrapper's input list is the model's
                self._restart(model)
                self._model = model
            except Exception as exc:  # noqa: BLE001
                self._fail(exc)
        return self._model

    def _fail(self, exc: BaseException) -> None:
        if isinstance(exc, (ParameterError, ModelError)):
            msg = str(exc)
        else:
            msg = f"{self.interface.name}: internal error: {exc!r}\n{traceback.format_exc()}"
        if self._failed is None:
            self._failed = msg
        self.log(msg, Fmi2Status.error)

    # ------------------------------------------------------------ lifecycle
    def setup_experiment(self, start_time: float, stop_time: float | None = None,
                         tolerance: float | None = None) -> None:
        self._time = float(start_time)

    def _restart(self, model: object) -> None:
        """The model at the start time, its outputs from the inputs as they are now."""
        model.reset()
        if hasattr(model, "start"):
            model.start(self._time)
        self._y = None

    def exit_initialization_mode(self) -> None:
        model = self._ensure_model()
        if model is not None:
            try:
                self._restart(model)
            except Exception as exc:  # noqa: BLE001
                self._fail(exc)
        self._initialized = True

    def do_step(self, current_time: float, step_size: float) -> bool:
        if self._failed is not None:
            self.log(f"{self.interface.name}: not stepping after an error: {self._failed}",
                     Fmi2Status.error)
            return False
        try:
            if not self._initialized:
                raise ModelError(f"{self.interface.name}: doStep before "
                                 "fmi2ExitInitializationMode")
            if abs(current_time - self._time) > _TIME_TOL * max(1.0, abs(self._time)):
                raise ModelError(f"{self.interface.name}: doStep at t = {current_time!r} s, "
                                 f"but the FMU is at t = {self._time!r} s")
            self._ensure_model().step(current_time, step_size)
            self._time = current_time + step_size
            self._steps += 1
            self._y = None
            return True
        except Exception as exc:  # noqa: BLE001
            self._fail(exc)
            return False

    # ---------------------------------------------------------------- state
    def _get_fmu_state(self) -> dict:
        model = self._ensure_model()
        return {"params": dict(self._params), "u": list(self._u), "time": self._time,
                "steps": self._steps, "initialized": self._initialized,
                "failed": self._failed,
                "model": model.get_state() if model is not None else None}

    def _set_fmu_state(self, state: dict) -> None:
        try:
            self._params = dict(state["params"])
            self._u[:] = state["u"]
            self._time, self._steps = state["time"], state["steps"]
            self._initialized = state["initialized"]
            self._failed = state["failed"]  # an error after the state was taken is undone
            self._model = None
            self._y = None
            if state["model"] is not None:
                self._ensure_model().set_state(state["model"])
        except Exception as exc:  # noqa: BLE001
            self._fail(exc)
