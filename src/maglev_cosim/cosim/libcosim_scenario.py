"""Time events as a libcosim scenario file, and loading one into a libcosimpy execution.

Our internal master applies an event (t, C, V, x) by setting C.V = x at the first step
start of C at or after t; the value then stays set.  `scenario_json` writes the same
events as a libcosim scenario document (JSON) so that a plain libcosim run of the
exported SSP applies every event from the same step, and `load_into` loads such a file
into a libcosimpy ``CosimExecution`` the way a user script would.

What libcosim does (libcosim's ``src/cosim/scenario_parser.cpp``,
``src/cosim/manipulator/scenario_manager.cpp`` and ``src/cosim/slave_simulator.cpp``,
libcosimc's ``cosim_execution_load_scenario``; checked with libcosimpy 0.0.6 on the
plain-C Lag FMUs of ``tests/cfmu``, see tests/test_libcosim_scenario.py):

Document
    ``{"description": ..., "defaults": {...}, "events": [...], "end": <s>}``.  Each event
    has ``time`` (s, required), ``model`` (the SSP component name), ``variable`` (the FMI
    variable name), ``action`` and ``value``; ``model``, ``variable`` and ``action`` may
    come from ``defaults`` instead.  Other keys (``description``) are ignored.  The file
    is read with yaml-cpp, so YAML is accepted too.
Actions
    ``override`` (the variable takes ``value``), ``bias`` (the variable's own value plus
    ``value``; not for strings) and ``reset`` (drops the variable's modifier, no
    ``value``).  Nothing else ("Can't process unrecognized modifier kind: ...").  Only
    variables of causality input or parameter are set in the FMU; an output's override
    changes what the observers and the connections see, not the FMU.  A modifier on a
    connected input replaces the connection's value.  A later event on the same
    variable replaces the earlier modifier.
Types
    libcosim takes the variable's type from the model description; the document carries
    no type.  ``value`` is parsed as that type by yaml-cpp: a Real takes any JSON number
    (not true/false), an Integer only an integer literal (``3``; ``3.0`` is refused), a
    Boolean only true/false; a mismatch is refused at load time ("yaml-cpp: error at
    line L, column C: bad conversion").  Enumeration variables are not in libcosim's
    model description at all (its FMI import skips them), so they cannot be driven.
When an event fires
    Times are seconds relative to the execution's time when the scenario was loaded
    (``cosim_execution_load_scenario`` passes ``current_time()``; load before the first
    step and they are relative to the start time).  A time is converted to whole
    nanoseconds by truncation (``to_time_point``: ``duration_cast`` of ``t * 1e9``).
    At the start of every base step (``execution::step`` calls the manipulators'
    ``step_commencing`` after initialization and before the step) every event with
    ``time <= now`` installs its modifier, so an event fires at the first *base* step
    start at or after its time, also off the base grid (t = 0.025 with a 0.01 s base
    step fires at 0.03); an event at 0 acts from the first step, after initialization.
    The modifier is applied when the component next sets its inputs, i.e. at its own
    next step start (``slave_simulator::do_step`` -> ``set_variables``): a component
    stepping every 0.02 s with an event at 0.03 uses the value from its step at 0.04.
    With ``end`` given, that is our internal master's rule exactly: the first step
    start of the component at or after t.
``end``: the one-step override
    At each base step start the scenario ends when no event is left *and* (``end``
    absent or ``now - load time >= end``); ending removes every modifier it installed,
    and the variables go back to their unmodified values (the last value the
    connection or the initial value set).  So without ``end`` everything is dropped
    one base step after the last event fired: the last event acts for one base step
    only, and on a component slower than the base step not at all (its next step
    start comes after the removal).  With ``end`` the modifiers stay until the first
    base step start at or after ``end``, which a run that stops at ``end`` never
    reaches.  Events later than ``end`` still fire, then are dropped one step later.
    `scenario_json` therefore always writes ``end`` (the run's stop time).
Ties
    Events due at the same base step start are run in an unspecified order (an
    ``unordered_map``); `scenario_json` keeps one event per variable and step so the
    order cannot matter.
Errors
    An unknown model or action, a missing key (``invalid node; first invalid key:
    "time"``) or a bad value is refused by ``load_scenario`` with a message in
    ``cosim_last_error_message``.  An unknown *variable* name is not refused: the parser
    dereferences the empty result of ``find_variable`` (scenario_parser.cpp), which
    crashed the process (SIGSEGV) with libcosimpy 0.0.6, so `load_into` checks every
    model and variable name against the execution first.

A run of the exported SSP with these events, in plain libcosimpy: ``ex =
CosimExecution.from_ssp_file(folder, step_size=<base step in ns>)``, then
``load_into(ex, path)`` (or its three libcosimpy calls), then ``ex.step(n)`` or
``ex.simulate_until(...)`` up to the stop time written as ``end``.

Standard library only (libcosimpy is imported inside `load_into`).
"""

from __future__ import annotations

import json
import math
from collections.abc import Collection, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..errors import CosimError

if TYPE_CHECKING:  # pragma: no cover - types only
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimManipulator import CosimManipulator

Value = float | int | bool
Event = tuple[float, str, str, Value]

TYPES = ("Real", "Integer", "Boolean")
# an event time this close (in steps) above a step start counts as on it, as in the
# internal master (`Simulation._drives`)
_TICK_TOLERANCE = 1e-9


def scenario_json(events: Sequence[Event], end: float, description: str = "",
                  types: Mapping[tuple[str, str], str] | None = None,
                  step_of: Mapping[str, float] | None = None, *,
                  base_step: float | None = None, start_time: float = 0.0) -> dict[str, Any]:
    """libcosim's scenario document for `events` ``(time, component, variable, value)``
    of a run from `start_time` to `end` (s), applying each event from the same step as
    our internal master and keeping it set to the end of the run.

    Every event becomes an ``override``; the document's ``end`` is ``end - start_time``
    so no modifier is removed before the run ends (without it libcosim drops them one
    base step after the last event).  Times are written relative to `start_time`: load
    the file before the first step (`load_into`).

    `step_of` maps each component to its step size (s).  With it, each time is moved
    to the component's first step start at or after it, our rule.  (Left as given,
    libcosim fires the event at the first *base* step start at or after it and the
    component takes the value at its own next step start, which is the same step; but
    events on one variable that fire at one base step run in an unspecified order, and
    a time less than 1 ns past a step start counts as on it.  Moved, every event is on
    its step and those ties are resolved here.)  With `base_step` too, the base tick is
    counted as the internal master does (``ceil((t - start) / base - 1e-9)``, then the
    component's next step start), and of several events on one variable that land on
    one step the one our master applies last is kept (later tick, then later in
    `events`); without `base_step` the order is by time, then position.  Without
    `step_of`, times are written as given and only events at the very same time are
    merged.  An event that lands at or after `end` could only act after the run (in
    either engine) and is left out.

    `types` maps (component, variable) to "Real", "Integer" or "Boolean".  libcosim
    needs no type in the file (it looks the variable up), but it parses ``value`` as the
    variable's type: with `types` the value is written as that type (an Integer must be
    a whole number, a Boolean 0/1 or True/False); without, Python's own type is written
    (bool -> true/false, int -> 3, float -> 3.0), which libcosim refuses for an Integer
    variable given a float.  libcosim cannot drive Enumeration variables.

    Raises ValueError for a time outside [start_time, end], a non-finite value, a value
    that is not of its type, or a component missing from `step_of`.
    """
    end_rel = _finite(end, "end") - _finite(start_time, "start_time")
    if not end_rel > 0:
        raise ValueError(f"end = {end!r} s is not after start_time = {start_time!r} s")
    if base_step is not None and not (math.isfinite(base_step) and base_step > 0):
        raise ValueError(f"base_step = {base_step!r} s: must be > 0")
    types = dict(types or {})
    # (order key, position, component, variable, scenario time, value)
    rows: list[tuple[float, int, str, str, float, Value]] = []
    for pos, event in enumerate(events):
        t, comp, var, value = event
        where = f"event {comp}.{var} at t = {t!r} s"
        rel = _finite(t, f"{where}: time") - start_time
        if not (0.0 <= rel <= end_rel):
            raise ValueError(f"{where}: outside the run [{start_time!r}, {end!r}] s")
        value = _typed(value, types.get((comp, var)), where)
        order = rel
        if step_of is not None:
            if comp not in step_of:
                raise ValueError(f"{where}: no step size for component {comp!r} in step_of")
            order, rel = _step_start(rel, step_of[comp], base_step, where)
        if rel >= end_rel:
            continue  # would first act at or after the end of the run
        rows.append((order, pos, comp, var, rel, value))
    rows.sort(key=lambda r: (r[0], r[1]))
    last: dict[tuple[str, str, float], tuple[str, str, float, Value]] = {}
    for _, _, comp, var, rel, value in rows:
        key = (comp, var, rel)
        last.pop(key, None)  # the later one wins; keep the dict in application order
        last[key] = (comp, var, rel, value)
    out = sorted(last.values(), key=lambda r: (r[2], r[0], r[1]))
    doc: dict[str, Any] = {}
    if description:
        doc["description"] = description
    doc["events"] = [{"time": rel, "model": comp, "variable": var, "action": "override",
                      "value": value} for comp, var, rel, value in out]
    doc["end"] = end_rel
    return doc


def write(path: str | Path, events: Sequence[Event], end: float, description: str = "",
          types: Mapping[tuple[str, str], str] | None = None,
          step_of: Mapping[str, float] | None = None, *, base_step: float | None = None,
          start_time: float = 0.0) -> Path:
    """Write `scenario_json` of the arguments to `path` (JSON); return the path."""
    doc = scenario_json(events, end, description, types, step_of, base_step=base_step,
                        start_time=start_time)
    path = Path(path)
    path.write_text(json.dumps(doc, indent=2) + "\n")
    return path


def check_names(document: Mapping[str, Any], variables: Mapping[str, Collection[str]],
                source: str = "scenario") -> None:
    """Raise CosimError unless every event of a scenario `document` names a component
    of `variables` (component -> its variable names) and one of its variables, taking
    ``model`` and ``variable`` from ``defaults`` where an event has none.  (libcosim
    refuses an unknown model itself but crashes on an unknown variable.)"""
    events = document.get("events") if isinstance(document, Mapping) else None
    if not isinstance(events, list):
        raise CosimError(f"{source}: no list of events")
    defaults = document.get("defaults") or {}
    if not isinstance(defaults, Mapping):
        raise CosimError(f"{source}: defaults is not an object")
    problems = []
    for k, event in enumerate(events):
        if not isinstance(event, Mapping):
            problems.append(f"event {k + 1} is not an object")
            continue
        comp = event.get("model", defaults.get("model"))
        var = event.get("variable", defaults.get("variable"))
        if not isinstance(comp, str) or not isinstance(var, str):
            continue  # libcosim reports a missing model or variable itself
        if comp not in variables:
            problems.append(f"event {k + 1}: no component {comp!r} (components: "
                            f"{', '.join(sorted(variables))})")
        elif var not in variables[comp]:
            problems.append(f"event {k + 1}: component {comp} has no variable {var!r}")
    if problems:
        raise CosimError(f"{source}: " + "; ".join(problems))


def load_into(execution: CosimExecution, path: str | Path) -> CosimManipulator:
    """Load the scenario file `path` into a libcosimpy `execution`, before its first
    step, as a plain user script does::

        manager = CosimManipulator.create_scenario_manager()
        execution.add_manipulator(manager)       # first: it tells the manager the models
        execution.load_scenario(manager, path)   # False on error, cosim_last_error_message

    (without `add_manipulator` first every model is "Can't find model with name"; a
    manager of `CosimManipulator.create_override` is refused).  Before that the file's
    model and variable names are checked against the execution (`check_names`).  Each
    call makes a new manager; loading a second file into one manager would replace its
    scenario without removing what the first installed.  The times count from the
    execution's time at this call.  Returns the manager (``abort_scenario()`` removes
    every modifier); the execution keeps its own reference, so the run does not depend
    on the returned object being kept.

    Raises CosimError naming the file if it cannot be read, names what the execution
    does not have, or libcosim refuses it (with libcosim's message).
    """
    from libcosimpy import _internal
    from libcosimpy.CosimManipulator import CosimManipulator

    path = Path(path)
    try:
        document = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise CosimError(f"libcosim scenario {path}: cannot be read: {exc}") from None
    variables = {info.name.decode(): {v.name.decode() for v in
                                      execution.slave_variables(info.index)}
                 for info in execution.slave_infos()}
    check_names(document, variables, f"libcosim scenario {path}")
    manager = CosimManipulator.create_scenario_manager()
    if not execution.add_manipulator(manager):
        raise CosimError(f"libcosim scenario {path}: adding the scenario manager failed: "
                         f"{_internal.get_last_error_message()}")
    if not execution.load_scenario(manager, str(path)):
        raise CosimError(f"libcosim refused the scenario {path}: "
                         f"{_internal.get_last_error_message()}")
    return manager


def _finite(x: float, what: str) -> float:
    if isinstance(x, bool) or not isinstance(x, int | float) or not math.isfinite(x):
        raise ValueError(f"{what} = {x!r}: not a finite number")
    return float(x)


def _typed(value: Value, typ: str | None, where: str) -> Value:
    if typ is None:
        if isinstance(value, bool):
            return value
        if isinstance(value, int):
            return value
        return _finite(value, f"{where}: value")
    if typ == "Real":
        return _finite(value, f"{where}: value")
    if typ == "Integer":
        if (isinstance(value, bool) or not isinstance(value, int | float)
                or not math.isfinite(value) or value != int(value)):
            raise ValueError(f"{where}: value {value!r} is not a whole number (Integer)")
        return int(value)
    if typ == "Boolean":
        if not isinstance(value, int | float) or value not in (0, 1):
            raise ValueError(f"{where}: value {value!r} is not a Boolean")
        return bool(value)
    raise ValueError(f"{where}: type {typ!r}: libcosim scenarios drive "
                     f"{', '.join(TYPES)} variables only")


def _step_start(rel: float, step: float, base: float | None, where: str) -> tuple[float, float]:
    """(order key, time) of the component's first step start at or after `rel`."""
    if not (isinstance(step, int | float) and math.isfinite(step) and step > 0):
        raise ValueError(f"{where}: step size {step!r} s: must be > 0")
    if base is None:
        m = max(0, math.ceil(rel / step - _TICK_TOLERANCE))
        return rel, round(m * step, 9)
    n = round(step / base)
    if n < 1 or abs(n * base - step) > 1e-9 * step:
        raise ValueError(f"{where}: step size {step!r} s is not a whole multiple of the "
                         f"base step {base!r} s")
    tick = max(0, math.ceil(rel / base - _TICK_TOLERANCE))
    return float(tick), round(-(-tick // n) * n * base, 9)
