"""Input signals and time events for a run (generic; standard library only).

A signal drives an unconnected input: the master sets it to ``value(t)`` at every
step start t of its component, held over the step.  An event sets a variable (an
unconnected input or a tunable parameter) once: from the first step start of its
component at or after the event time.  Every constructor checks its numbers and
raises SettingsError naming the field and the value.
"""

from __future__ import annotations

import bisect
import math
import random
from dataclasses import dataclass

from ..errors import SettingsError


def _finite(value: object, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise SettingsError(f"{what} = {value!r} is not a number")
    if not math.isfinite(value):
        raise SettingsError(f"{what} = {value!r} is not finite")
    return float(value)


@dataclass(frozen=True)
class Event:
    """At `time`, set `component`.`variable` to `value`."""

    time: float
    component: str
    variable: str
    value: float

    def __post_init__(self) -> None:
        _finite(self.time, "event time")
        _finite(self.value, f"event value of {self.component}.{self.variable}")


class Signal:
    """A function of time; `reset` before a run (signals with state, e.g. noise)."""

    kind = "signal"

    def reset(self) -> None:
        """Back to the start (the same values again)."""

    def value(self, t: float) -> float:
        raise NotImplementedError

    def piecewise_constant(self) -> bool:
        """True when the value only jumps (then `breakpoints` lists every jump)."""
        return False

    def breakpoints(self) -> list[float]:
        return []


class Step(Signal):
    kind = "step"

    def __init__(self, time: float, after: float, before: float = 0.0) -> None:
        self.time = _finite(time, "time")
        self.after, self.before = _finite(after, "value"), _finite(before, "initial")

    def value(self, t: float) -> float:
        return self.after if t >= self.time else self.before

    def piecewise_constant(self) -> bool:
        return True

    def breakpoints(self) -> list[float]:
        return [self.time]


class Ramp(Signal):
    """From `initial` at `start` linearly to `value` at `stop`, held before and after."""

    kind = "ramp"

    def __init__(self, start: float, stop: float, value: float, initial: float = 0.0) -> None:
        self.start, self.stop = _finite(start, "start"), _finite(stop, "stop")
        if not self.stop > self.start:
            raise SettingsError(f"stop = {stop!r} s must be after start = {start!r} s")
        self.v0, self.v1 = _finite(initial, "initial"), _finite(value, "value")

    def value(self, t: float) -> float:
        if t <= self.start:
            return self.v0
        if t >= self.stop:
            return self.v1
        return self.v0 + (self.v1 - self.v0) * (t - self.start) / (self.stop - self.start)


class Sine(Signal):
    """offset + amplitude sin(2 pi frequency (t - start) + phase) from `start` (offset
    before)."""

    kind = "sine"

    def __init__(self, amplitude: float, frequency: float, phase: float = 0.0,
                 offset: float = 0.0, start: float = 0.0) -> None:
        self.amplitude = _finite(amplitude, "amplitude")
        self.frequency = _finite(frequency, "frequency")
        if self.frequency < 0:
            raise SettingsError(f"frequency = {frequency!r} Hz must be >= 0")
        self.phase, self.offset = _finite(phase, "phase"), _finite(offset, "offset")
        self.start = _finite(start, "start")

    def value(self, t: float) -> float:
        if t < self.start:
            return self.offset
        return self.offset + self.amplitude * math.sin(
            2.0 * math.pi * self.frequency * (t - self.start) + self.phase)


class Table(Signal):
    """Values at times: linear between them (`interpolation="linear"`, piecewise-linear)
    or held from each time to the next (`"hold"`); held before the first and after
    the last."""

    kind = "table"

    def __init__(self, times: list[float], values: list[float],
                 interpolation: str = "linear") -> None:
        if interpolation not in ("linear", "hold"):
            raise SettingsError(f"interpolation = {interpolation!r}: linear or hold")
        if len(times) != len(values) or not times:
            raise SettingsError(f"times ({len(times)}) and values ({len(values)}) must be "
                                "non-empty lists of the same length")
        self.times = [_finite(t, f"times[{k}]") for k, t in enumerate(times)]
        self.values = [_finite(v, f"values[{k}]") for k, v in enumerate(values)]
        for k in range(1, len(self.times)):
            if not self.times[k] > self.times[k - 1]:
                raise SettingsError(f"times[{k}] = {self.times[k]!r} s is not after "
                                    f"times[{k - 1}] = {self.times[k - 1]!r} s (times must "
                                    "increase)")
        self.hold = interpolation == "hold"

    def value(self, t: float) -> float:
        ts, vs = self.times, self.values
        k = bisect.bisect_right(ts, t)
        if k == 0:
            return vs[0]
        if k == len(ts) or self.hold:
            return vs[k - 1]
        t0, t1 = ts[k - 1], ts[k]
        return vs[k - 1] + (vs[k] - vs[k - 1]) * (t - t0) / (t1 - t0)

    def piecewise_constant(self) -> bool:
        return self.hold

    def breakpoints(self) -> list[float]:
        return list(self.times)


class Noise(Signal):
    """Seeded band-limited Gaussian noise: white samples every `sample_period` through a
    first-order low pass of `bandwidth` Hz, scaled to `rms`, started from its stationary
    distribution, plus `offset`; zero-order held between samples.  The same seed gives
    the same sequence.  Times must come in increasing order (as the master asks)."""

    kind = "noise"

    def __init__(self, rms: float, bandwidth: float, sample_period: float, seed: int = 0,
                 offset: float = 0.0, start: float = 0.0) -> None:
        self.rms = _finite(rms, "rms")
        if self.rms < 0:
            raise SettingsError(f"rms = {rms!r} must be >= 0")
        self.bandwidth = _finite(bandwidth, "bandwidth")
        self.dt = _finite(sample_period, "sample period")
        if not self.bandwidth > 0 or not self.dt > 0:
            raise SettingsError(f"bandwidth = {bandwidth!r} Hz and sample period = "
                                f"{sample_period!r} s must be positive")
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise SettingsError(f"seed = {seed!r} must be a whole number >= 0")
        self.seed, self.offset, self.start = seed, _finite(offset, "offset"), \
            _finite(start, "start")
        self.a = math.exp(-2.0 * math.pi * self.bandwidth * self.dt)
        # the white-noise scale that gives the filtered output the rms asked for
        self.sigma = self.rms * math.sqrt((1.0 + self.a) / (1.0 - self.a))
        self.reset()

    def reset(self) -> None:
        self._rng = random.Random(f"maglev-cosim noise {self.seed}")
        self._k = -1
        self._y = 0.0

    def value(self, t: float) -> float:
        if t < self.start:
            return self.offset
        k = math.floor((t - self.start) / self.dt + 1e-9)
        if k < self._k:
            raise SettingsError(f"noise signal asked for t = {t!r} s after a later time "
                                "(reset it first)")
        while self._k < k:
            w = self._rng.gauss(0.0, 1.0)
            if self._k < 0:
                self._y = self.rms * w
            else:
                self._y = self.a * self._y + (1.0 - self.a) * self.sigma * w
            self._k += 1
        return self.offset + self._y


@dataclass(frozen=True)
class InputSignal:
    """`signal` drives `component`.`variable`."""

    component: str
    variable: str
    signal: Signal


def to_events(s: InputSignal, start: float, stop: float, step: float) -> list[Event]:
    """The signal as events at its component's step starts in [start, stop): only where
    the value changes (a piecewise-constant signal: at its jumps)."""
    n = max(0, math.ceil((stop - start) / step - 1e-9))
    s.signal.reset()
    out: list[Event] = []
    last = None
    if s.signal.piecewise_constant():
        ticks = {0} | {max(0, math.ceil((b - start) / step - 1e-9))
                       for b in s.signal.breakpoints() if start <= b < stop}
        candidates = sorted(k for k in ticks if k < n)
    else:
        candidates = range(n)
    for k in candidates:
        t = start + k * step
        v = s.signal.value(t)
        if v != last:
            out.append(Event(t, s.component, s.variable, v))
            last = v
    s.signal.reset()
    return out
