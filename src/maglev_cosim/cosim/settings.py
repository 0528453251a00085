"""The one validator of run settings, shared by every engine.

Time runs in integer ticks of the base step.  A setting is usable when it is a
finite positive number and, where it must be, a whole multiple of the base step
(to a relative 1e-9, so decimal inputs such as 2e-4 / 5e-5 pass).  Messages say
what is wrong and what would be right.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

from ..errors import SettingsError
from .ssp import System

_REL = 1e-9


def positive(value: object, what: str) -> float:
    """A finite number > 0, or SettingsError naming `what`."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise SettingsError(f"{what} = {value!r} is not a number")
    if not math.isfinite(value):
        raise SettingsError(f"{what} = {value!r} s is not finite")
    if not value > 0:
        raise SettingsError(f"{what} = {value!r} s must be positive")
    return float(value)


def whole_ticks(value: float, base: float, what: str) -> int:
    """`value` as a whole number of base steps (at least one)."""
    ratio = value / base
    n = round(ratio)
    if n < 1 or abs(ratio - n) > _REL * ratio:
        lo, hi = max(1, math.floor(ratio)) * base, max(1, math.ceil(ratio)) * base
        near = f"{lo!r} s" if lo == hi else f"{lo!r} s or {hi!r} s"
        raise SettingsError(f"{what} = {value!r} s is not a whole multiple of the base step "
                            f"{base!r} s (the nearest are {near})")
    return n


def base_step(system: System, given: float | None) -> float:
    """The base step: given, else the SSP's, else the smallest component step."""
    if given is not None:
        return positive(given, "base step")
    if system.base_step is not None:
        return positive(system.base_step, f"system {system.name}: base step")
    steps = [c.step_size for c in system.components.values() if c.step_size]
    if not steps:
        raise SettingsError(f"system {system.name} gives no base step and no component step "
                            "sizes: give a base step")
    return min(steps)


def component_ticks(system: System, base: float,
                    step_sizes: Mapping[str, float] | None = None) -> dict[str, int]:
    """Each component's step in base ticks: given, else its SSP step hint, else one tick.
    Every problem is reported at once."""
    step_sizes = dict(step_sizes or {})
    problems = []
    for key in step_sizes:
        if key not in system.components:
            problems.append(f"step size for {key!r}: no such component in system "
                            f"{system.name} (components: {', '.join(system.components)})")
    out = {}
    for name, comp in system.components.items():
        dt = step_sizes.get(name, comp.step_size)
        if dt is None:
            out[name] = 1
            continue
        try:
            out[name] = whole_ticks(positive(dt, f"component {name}: step size"), base,
                                    f"component {name}: step size")
        except SettingsError as exc:
            problems.append(str(exc))
    if problems:
        raise SettingsError("; ".join(problems))
    return out


@dataclass(frozen=True)
class RunTicks:
    """What a run does, in ticks: `n_ticks` base steps, a record row every `every`."""

    start_time: float
    base_step: float
    n_ticks: int
    every: int

    @property
    def stop_time(self) -> float:
        return self.start_time + self.n_ticks * self.base_step

    @property
    def output_interval(self) -> float:
        return self.every * self.base_step


def run_ticks(system: System, base: float, ticks: Mapping[str, int],
              stop_time: float | None, output_interval: float | None) -> RunTicks:
    """Stop time (default: the SSP's) and output interval (default: the base step) as
    ticks; no component may step longer than the run."""
    start = system.start_time
    stop = stop_time if stop_time is not None else system.stop_time
    if stop is None:
        raise SettingsError(f"system {system.name} has no stop time: give one")
    if isinstance(stop, bool) or not isinstance(stop, (int, float)) or not math.isfinite(stop):
        raise SettingsError(f"stop time = {stop!r} s is not a finite number")
    if not stop > start:
        raise SettingsError(f"stop time = {stop!r} s must be after the start time "
                            f"{start!r} s")
    n_ticks = whole_ticks(stop - start, base, f"run length (stop time {stop!r} s - start "
                                              f"time {start!r} s)")
    every = 1 if output_interval is None else whole_ticks(
        positive(output_interval, "output interval"), base, "output interval")
    if every > n_ticks:
        raise SettingsError(f"output interval = {output_interval!r} s is longer than the run "
                            f"({n_ticks * base!r} s)")
    long = [f"{name} ({n * base!r} s)" for name, n in ticks.items() if n > n_ticks]
    if long:
        raise SettingsError(f"step sizes longer than the run ({n_ticks * base!r} s): "
                            + ", ".join(long))
    return RunTicks(start, base, n_ticks, every)
