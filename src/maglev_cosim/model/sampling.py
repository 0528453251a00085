"""The sampling rule shared by the discrete blocks (standard library only; bundled).

A block with sample period Ts samples its inputs at t_k = k Ts and the output
computed from them becomes visible at t_{k+1} (a one-sample computation delay,
as on the DSP and dSPACE).  A master may step the block with any communication
step: every sample instant in [t, t + dt) is processed with the inputs held
since t, and after the step the output visible at t + dt is the one computed
at the latest sample k with (k + 1) Ts <= t + dt.  Stepped at Ts or at any
integer fraction of Ts the block therefore behaves identically.
"""

from __future__ import annotations

import math

from ..errors import ModelError
from .declaration import OUTPUT, BlockInterface, check_parameters

# Instants closer than this fraction of Ts count as equal (float communication points).
_EPS = 1e-6
MAX_SAMPLES = 50_000  # per step: a larger step is refused, not run for hours


class SampledBlock:
    """Base of the controller and the current loop: inputs in `u`, `step(t, dt)`,
    `outputs()`, both in the declared order of `interface` (subclasses find their
    signals there by name)."""

    interface: BlockInterface
    # the outputs `compute` and `initial_outputs` return, in that order
    computes: tuple[str, ...]

    def __init__(self, parameters: dict[str, float] | None = None) -> None:
        itf = self.interface
        self.p = check_parameters(itf, dict(parameters or {}))
        self._inputs = [v.name for v in itf.inputs]
        self.u = [v.start for v in itf.inputs]
        self._n_out = len(itf.outputs)
        self._out_slots = itf.slots(OUTPUT, self.computes)
        self.configure()
        self.reset()

    def _place(self, values: list[float]) -> list[float]:
        """`computes`-ordered values as a list in the declared output order."""
        y = [0.0] * self._n_out
        for k, v in zip(self._out_slots, values, strict=True):
            y[k] = v
        return y

    def configure(self) -> None:
        """Derive constants from `p`; called again after tunable parameters change."""

    def reset(self) -> None:
        self.k = 0  # index of the next sample
        self.y = self._place(self.initial_outputs())
        self._pending: list[tuple[int, list[float]]] = []
        self.reset_state()

    def start(self, t0: float) -> None:
        """Begin at time t0: the first sample is the first k Ts >= t0."""
        self.k = max(0, math.ceil(t0 / self.p["Ts"] - _EPS))

    def reset_state(self) -> None:
        """Reset the block's own dynamic state."""

    def initial_outputs(self) -> list[float]:
        """Outputs visible before the first computed sample becomes visible (`computes`
        order)."""
        raise NotImplementedError

    def compute(self) -> list[float]:
        """One sample: read `u`, update the state, return the outputs to show one period
        later (`computes` order)."""
        raise NotImplementedError

    def set_parameter(self, name: str, value: float) -> None:
        """Change one parameter (tunable ones during a run); checked like the start values."""
        p = dict(self.p)
        p[name] = value
        self.p = check_parameters(self.interface, p)
        self.configure()

    def dynamic_state(self) -> tuple:
        """The block's own state as nested tuples of numbers."""
        return ()

    def set_dynamic_state(self, state: tuple) -> None:
        """Inverse of `dynamic_state`."""

    def get_state(self) -> tuple:
        return (self.k, tuple(self.y), tuple((k, tuple(y)) for k, y in self._pending),
                self.dynamic_state())

    def set_state(self, state: tuple) -> None:
        k, y, pending, dyn = state
        self.k, self.y = k, list(y)
        self._pending = [(j, list(v)) for j, v in pending]
        self.set_dynamic_state(dyn)

    def step(self, t: float, dt: float) -> None:
        ts = self.p["Ts"]
        if not dt > 0.0 or not math.isfinite(dt):
            raise ModelError(f"{self.interface.name}: step size {dt!r} s must be positive "
                             "and finite")
        if not math.isfinite(sum(self.u)):  # one C loop; the names only on a failure
            for name, value in zip(self._inputs, self.u, strict=True):
                if not math.isfinite(value):
                    raise ModelError(f"{self.interface.name}: input {name} = {value!r} is "
                                     "not finite")
        t_end = (t + dt) / ts
        if t_end - self.k > MAX_SAMPLES:
            raise ModelError(f"{self.interface.name}: step size {dt!r} s holds more than "
                             f"{MAX_SAMPLES} samples of Ts = {ts!r} s")
        before = None
        while self.k < t_end - _EPS:
            if before is None:
                before = (self.k, self.y, list(self._pending), self.dynamic_state())
            y = self._place(self.compute())
            bad = [] if math.isfinite(sum(y)) else [  # (a sum can also overflow)
                (v.name, x) for v, x in zip(self.interface.outputs, y, strict=False)
                if not math.isfinite(x)]
            if bad:
                self.k, self.y, self._pending = before[0], before[1], before[2]
                self.set_dynamic_state(before[3])  # a failed step changes nothing
                raise ModelError(f"{self.interface.name}: output {bad[0][0]} = {bad[0][1]!r} "
                                 f"is not finite at sample {self.k} (inputs "
                                 f"{dict(zip(self._inputs, self.u, strict=True))})")
            self._pending.append((self.k, y))
            self.k += 1
        while self._pending and self._pending[0][0] + 1 <= t_end + _EPS:
            self.y = self._pending.pop(0)[1]

    def outputs(self) -> list[float]:
        return self.y


def clamp(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x
