"""The one validator of run settings, shared by every engine.

Time runs in integer ticks of the base step.  A setting is usable when it is a
finite positive number and, where it must be, a whole multiple of the base step
(to a relative 1e-9, so decimal inputs such as 2e-4 / 5e-5 pass).  A run counts at
most 2**53 base steps (beyond, the tick times are no longer exact), and its record
must fit in the machine's memory (and, written as CSV, on the disk it goes to):
`check_record` refuses, with the estimate, before anything runs.  Messages say what
is wrong and what would be right.
"""

from __future__ import annotations

import math
import os
import re
import shutil
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

from ..errors import SettingsError
from .ssp import System

_REL = 1e-9
MAX_TICKS = 2**53  # base steps a run can count exactly (float tick times)
CSV_BYTES = 24  # bytes per value in the CSV, at most (shortest round-trip text, a comma)


class SettingsProblems(SettingsError):
    """Several problems at once: `problems`, shown one per line."""

    def __init__(self, problems: Iterable[str]) -> None:
        self.problems = list(problems)
        super().__init__("; ".join(self.problems))


_PROBLEM_START = re.compile(r"; (?=(?:component|override|replace|connection|step size for|map"
                            r"|base step size|record|event|signal) )")


def split_problems(message: str) -> list[str]:
    """The problems of a message that joins several with "; " (each starting with
    what it is about: component, override, connection, ...)."""
    return _PROBLEM_START.split(message)


def seconds(x: float) -> str:
    """A time for a message: at most 12 significant digits (5e-05, 0.00015)."""
    return repr(float(f"{x:.12g}"))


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
    if not math.isfinite(ratio):
        raise SettingsError(f"{what} = {value!r} s is longer than any run can be: more than "
                            f"2**53 base steps of {base!r} s (at most "
                            f"{seconds(MAX_TICKS * base)} s)")
    n = round(ratio)
    if n < 1 or abs(ratio - n) > _REL * ratio:
        lo, hi = max(1, math.floor(ratio)) * base, max(1, math.ceil(ratio)) * base
        near = f"{seconds(lo)} s" if lo == hi else f"{seconds(lo)} s or {seconds(hi)} s"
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
        raise SettingsProblems(problems)
    return out


@dataclass(frozen=True)
class RunTicks:
    """What a run does, in ticks: `n_ticks` base steps, a record row every `every` and
    always one at the stop time (also when `n_ticks` is not a multiple of `every`)."""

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

    @property
    def rows(self) -> int:
        """Record rows: the start, every `every` ticks, and the stop time."""
        return self.n_ticks // self.every + 1 + (self.n_ticks % self.every != 0)


def run_ticks(system: System, base: float, ticks: Mapping[str, int],
              stop_time: float | None, output_interval: float | None) -> RunTicks:
    """Stop time (default: the SSP's) and output interval (default: the base step) as
    ticks; no component may step longer than the run, and a run counts at most 2**53
    base steps."""
    start = system.start_time
    stop = stop_time if stop_time is not None else system.stop_time
    if stop is None:
        raise SettingsError(f"system {system.name} has no stop time: give one")
    if isinstance(stop, bool) or not isinstance(stop, (int, float)) or not math.isfinite(stop):
        raise SettingsError(f"stop time = {stop!r} s is not a finite number")
    if not stop > start:
        raise SettingsError(f"stop time = {stop!r} s must be after the start time "
                            f"{start!r} s")
    what = f"run length (stop time {stop!r} s - start time {start!r} s)"
    n_ticks = whole_ticks(stop - start, base, what)
    if n_ticks > MAX_TICKS:
        raise SettingsError(f"{what} = {seconds(stop - start)} s is {n_ticks:.3g} base steps "
                            f"of {base!r} s, more than the 2**53 a run can count exactly: a "
                            f"shorter run (at most {seconds(MAX_TICKS * base)} s) or a longer "
                            "base step")
    every = 1 if output_interval is None else whole_ticks(
        positive(output_interval, "output interval"), base, "output interval")
    if every > n_ticks:
        raise SettingsError(f"output interval = {output_interval!r} s is longer than the run "
                            f"({seconds(n_ticks * base)} s)")
    long = [f"{name} ({n * base:g} s)" for name, n in ticks.items() if n > n_ticks]
    if long:
        raise SettingsError(f"step sizes longer than the run ({seconds(n_ticks * base)} s): "
                            + ", ".join(long) + "; a step can be at most the run")
    return RunTicks(start, base, n_ticks, every)


def _size(n: float) -> str:
    for unit in ("bytes", "kB", "MB", "GB", "TB", "PB"):
        if n < 1000 or unit == "PB":
            return f"{n:.0f} {unit}" if unit == "bytes" else f"{n:.3g} {unit}"
        n /= 1000
    return f"{n:.3g} PB"  # pragma: no cover


def memory_size() -> int | None:
    """The machine's physical memory in bytes, where the system says."""
    try:
        return os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (AttributeError, OSError, ValueError):
        return None


def check_record(rows: int, columns: int, folder: str | Path | None = None,
                 bytes_per_value: int = 8, who: str = "the record") -> None:
    """Refuse a record that would not fit: `rows` x `columns` x `bytes_per_value` against
    the physical memory and, with `folder`, its CSV (about `CSV_BYTES` per value)
    against the disk space free there.  The message gives the estimate."""
    hint = "record less often (a longer output interval), fewer variables or a shorter run"
    need = rows * columns * bytes_per_value
    have = memory_size()
    if have is not None and need > have:
        raise SettingsError(f"{who} would need {_size(need)} of memory ({rows} rows x "
                            f"{columns} columns x {bytes_per_value} bytes), more than this "
                            f"machine's {_size(have)}: {hint}")
    if folder is not None:
        csv = rows * columns * CSV_BYTES
        try:
            free = shutil.disk_usage(folder).free
        except OSError:
            return
        if csv > free:
            raise SettingsError(f"the CSV would need about {_size(csv)} ({rows} rows x "
                                f"{columns} columns x {CSV_BYTES} bytes), more than the "
                                f"{_size(free)} free in {folder}: {hint}")
