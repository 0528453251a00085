"""Sensors: the true value plus Gaussian noise through a first-order lag (standard
library only; bundled into the Plant FMU).

A sensor with neither noise nor lag is ideal: it reads the true value at every
instant.  Otherwise it samples at ``k Ts`` (the plant splits its steps there):
``y_k = a y_{k-1} + (1 - a) (x(k Ts) + sigma w_k)``, ``a = exp(-Ts / T)`` (the
exact discretisation of ``T y' = x - y`` for a value held over the sample; ``a = 0``
without a lag), started at ``y = x + sigma w`` at the first sample, and holds
``y_k`` until the next sample.  The noise ``w_k`` is a seeded standard normal
sequence from the first sample of the run: the same seed gives the same noise,
whatever the master's step sizes, and again after a reset.

The generator is ``random.Random(2 * seed + stream)`` (stream 0: the gap sensors, 1:
the current sensors), drawn with ``gauss``.  An integer seed, unlike a str one (hashed
with SHA-512), keys CPython's Mersenne Twister directly with its 32-bit words, so the
native twin (sensors.c) reproduces the sequence bit for bit.
"""

from __future__ import annotations

import math
import random


class SensorBank:
    """`n` like sensors (the four gaps, the four currents)."""

    def __init__(self, name: str, n: int, noise: float, lag: float, ts: float,
                 seed: int, stream: int = 0) -> None:
        self.name, self.n = name, n
        self.noise, self.ts = noise, ts
        self.ideal = noise == 0.0 and lag == 0.0
        self.a = math.exp(-ts / lag) if lag > 0.0 else 0.0
        self._seed = 2 * seed + stream  # one generator per bank, the same in sensors.c
        self.reset(0.0)

    def reset(self, t0: float) -> None:
        self.k = max(0, math.ceil(t0 / self.ts - 1e-9))  # the next sample index
        self.y: list[float] | None = None
        self._rng = random.Random(self._seed)

    def next_time(self) -> float:
        return self.k * self.ts

    def sample(self, x: list[float]) -> None:
        """Take sample k from the true values `x`."""
        rng = self._rng
        w = [rng.gauss(0.0, 1.0) for _ in range(self.n)]
        s = self.noise
        if self.y is None:
            self.y = [x[j] + s * w[j] for j in range(self.n)]
        else:
            a = self.a
            self.y = [a * self.y[j] + (1.0 - a) * (x[j] + s * w[j]) for j in range(self.n)]
        self.k += 1

    def read(self, x: list[float]) -> list[float]:
        """What the sensors show now, given the true values now."""
        if self.ideal or self.y is None:
            return list(x)
        return list(self.y)

    def get_state(self) -> tuple:
        return (self.k, None if self.y is None else tuple(self.y), self._rng.getstate())

    def set_state(self, state: tuple) -> None:
        self.k, y, rng = state  # (lists where the state went through JSON)
        self.y = None if y is None else list(y)
        self._rng.setstate((rng[0], tuple(rng[1]), rng[2]))
