"""Metrics of a co-simulation run from its recorded columns, and limit checks on them.

`data` is a numpy structured array with a ``"time"`` field [s] (non-decreasing, not
necessarily equally spaced) and ``"Component.variable"`` fields such as
``"Plant.gap[1]"``.  Every metric computes on a window of samples, ``start <= time <=
stop`` (both inclusive, default the whole run), from the samples inside it only (no
interpolation at the window's edges).  Inclusive means to within `TIME_TOL` times the
run's largest |time|, so that ``stop=0.3`` keeps a sample recorded at
0.30000000000000004 s.  Time-weighted means and integrals use the
trapezoidal rule on the samples' own times.

- `METRICS`: name -> `Metric` (``unit``, ``description``, ``compute(data, **options)``);
- `compute_all(data, specs)`: several metrics, each under a label of its own;
- `check_limits(values, limits)`: min/max limits on those labels.

A metric whose column is absent, an unknown or invalid option, or an empty window
raises `MetricError` naming the metric and what is wrong.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable, Mapping
from collections.abc import Set as AbstractSet
from dataclasses import dataclass, field

import numpy as np

from ..errors import UserError

GAPS = tuple(f"Plant.gap[{n}]" for n in range(1, 5))
MEASURED_GAPS = tuple(f"Plant.gap_meas[{n}]" for n in range(1, 5))
CURRENTS = tuple(f"Plant.i[{n}]" for n in range(1, 5))
VOLTAGES = tuple(f"CurrentLoop.v[{n}]" for n in range(1, 5))
CONTACTS = tuple(f"Plant.contact[{n}]" for n in range(1, 5))
Z_REF = "Controller.z_ref"
ALPHA, BETA = "Plant.alpha", "Plant.beta"
SKID, CATCHER = 1, -1  # values of a Plant.contact[n] column
VOLTAGE_LIMIT_TOL = 1e-9  # |v| >= v_max * (1 - tol) counts as at the limit
TIME_TOL = 1e-9  # window edges are inclusive to within this times the run's largest |time|

_WINDOW = frozenset({"start", "stop"})
_GAP_ERROR = _WINDOW | {"target", "reference", "gaps"}


class MetricError(UserError):
    """A metric that cannot be computed as asked: names the metric and the column,
    option or value at fault."""


# ---------------------------------------------------------------------------- helpers


def _real(metric: str, name: str, value: object) -> float:
    """`value` as a finite float, or MetricError naming metric, option and value."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise MetricError(f"{metric}: option {name} = {value!r} is not a number")
    x = float(value)
    if not math.isfinite(x):
        raise MetricError(f"{metric}: option {name} = {value!r} is not finite")
    return x


def _positive(metric: str, name: str, value: object) -> float:
    x = _real(metric, name, value)
    if x <= 0.0:
        raise MetricError(f"{metric}: option {name} = {value!r} must be > 0")
    return x


def _trapz(t: np.ndarray, y: np.ndarray) -> float:
    """Trapezoidal integral of samples y(t) [unit of y * s]."""
    if t.size < 2:
        return 0.0
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(t)))


def _time_mean(t: np.ndarray, y: np.ndarray) -> float:
    """Time-weighted (trapezoidal) mean of y(t); with one sample (or no duration) the
    plain mean."""
    duration = float(t[-1] - t[0])
    if t.size < 2 or duration <= 0.0:
        return float(np.mean(y))
    return _trapz(t, y) / duration


class _Window:
    """The samples of `data` with start <= time <= stop, for metric `metric`."""

    def __init__(self, metric: str, data: np.ndarray, options: Mapping[str, object]) -> None:
        self.metric, self.data = metric, data
        names = getattr(getattr(data, "dtype", None), "names", None)
        if names is None or getattr(data, "ndim", None) != 1:
            raise MetricError(f"{metric}: data is not a 1-D structured array of named columns")
        t_all = self.column_all("time")
        if t_all.size == 0:
            raise MetricError(f"{metric}: the recording has no samples")
        if not np.all(np.isfinite(t_all)):
            k = int(np.nonzero(~np.isfinite(t_all))[0][0])
            raise MetricError(f"{metric}: time[{k}] = {float(t_all[k])!r} is not finite")
        back = np.nonzero(np.diff(t_all) < 0.0)[0]
        if back.size:
            k = int(back[0]) + 1
            raise MetricError(f"{metric}: time is not ascending at sample {k} "
                              f"({float(t_all[k - 1])!r} then {float(t_all[k])!r})")
        self.t_all = t_all
        start, stop = options.get("start"), options.get("stop")
        start = None if start is None else _real(metric, "start", start)
        stop = None if stop is None else _real(metric, "stop", stop)
        if start is not None and stop is not None and start > stop:
            raise MetricError(f"{metric}: window start = {start!r} s is after "
                              f"stop = {stop!r} s")
        self.start = float(t_all[0]) if start is None else start
        self.stop = float(t_all[-1]) if stop is None else stop
        tol = TIME_TOL * max(abs(float(t_all[0])), abs(float(t_all[-1])))
        self.i0 = 0 if start is None else int(np.searchsorted(t_all, start - tol, "left"))
        self.i1 = t_all.size if stop is None else int(
            np.searchsorted(t_all, stop + tol, "right"))
        if self.i1 <= self.i0:
            raise MetricError(f"{metric}: no sample in the window [{self.start!r}, "
                              f"{self.stop!r}] s (the run spans [{float(t_all[0])!r}, "
                              f"{float(t_all[-1])!r}] s)")
        self.t = t_all[self.i0:self.i1]

    def column_all(self, name: str) -> np.ndarray:
        """The whole recorded column `name` as floats."""
        if name not in self.data.dtype.names:
            raise MetricError(f"{self.metric}: column {name!r} is not in the recording")
        return np.asarray(self.data[name], dtype=float)

    def column(self, name: str) -> np.ndarray:
        """Column `name` on the window's samples."""
        return self.column_all(name)[self.i0:self.i1]

    def columns(self, names: tuple[str, ...]) -> np.ndarray:
        """Columns `names` on the window's samples, shape (len(names), samples)."""
        return np.stack([self.column(n) for n in names])

    def mean_gap(self) -> np.ndarray:
        """The mean of the four gaps on the window's samples [m]."""
        return self.columns(GAPS).mean(axis=0)

    def contacts(self) -> np.ndarray:
        """The four contact columns on the whole run, checked to hold -1, 0 or 1 only."""
        c = np.stack([self.column_all(n) for n in CONTACTS])
        bad = ~np.isin(c, (-1.0, 0.0, 1.0))
        if bad.any():
            n, k = (int(x[0]) for x in np.nonzero(bad))
            raise MetricError(f"{self.metric}: column {CONTACTS[n]!r} holds {float(c[n, k])!r} at "
                              f"sample {k} (expected -1, 0 or 1)")
        return c

    def onsets(self, value: int) -> tuple[np.ndarray, np.ndarray]:
        """(magnet indices 0..3, sample indices into the whole run) of the samples in the
        window whose contact equals `value` while the previous sample's did not; the
        window's first sample is never an onset."""
        c = self.contacts()[:, self.i0:self.i1]
        hit = (c[:, 1:] == value) & (c[:, :-1] != value)
        n, k = np.nonzero(hit)
        return n, k + self.i0 + 1


def _reference(w: _Window, options: Mapping[str, object]) -> np.ndarray | float:
    """The gap reference on the window [m]: constant `target`, or the Controller.z_ref
    column with reference="z_ref"."""
    target, reference = options.get("target"), options.get("reference")
    if target is not None and reference is not None:
        raise MetricError(f"{w.metric}: give either option target or option reference, "
                          f"not both (target = {target!r}, reference = {reference!r})")
    if reference is not None:
        if not isinstance(reference, str) or reference != "z_ref":
            raise MetricError(f"{w.metric}: option reference = {reference!r} is not known "
                              "(the only one is 'z_ref', the Controller.z_ref column)")
        return w.column(Z_REF)
    if target is None:
        raise MetricError(f"{w.metric}: needs option target (m) or reference='z_ref'")
    return _real(w.metric, "target", target)


def _gap_columns(w: _Window, options: Mapping[str, object]) -> np.ndarray:
    """The true gaps (gaps="true", the default) or the sensors' readings
    (gaps="measured") on the window."""
    which = options.get("gaps", "true")
    if which not in ("true", "measured"):
        raise MetricError(f"{w.metric}: option gaps = {which!r} is not known ('true' or "
                          "'measured')")
    return w.columns(GAPS if which == "true" else MEASURED_GAPS)


# ---------------------------------------------------------------------------- metrics


def _gap_error_peak(w: _Window, o: Mapping[str, object]) -> float:
    ref = _reference(w, o)
    return float(np.max(np.abs(_gap_columns(w, o) - ref)))


def _gap_error_rms(w: _Window, o: Mapping[str, object]) -> float:
    ref = _reference(w, o)
    e2 = np.mean((_gap_columns(w, o) - ref) ** 2, axis=0)
    return math.sqrt(_time_mean(w.t, e2))


def _mean_gap_error_peak(w: _Window, o: Mapping[str, object]) -> float:
    ref = _reference(w, o)
    return float(np.max(np.abs(_gap_columns(w, o).mean(axis=0) - ref)))


def _settling_time(w: _Window, o: Mapping[str, object]) -> float:
    target = _real(w.metric, "target", o["target"])
    band = _real(w.metric, "band", o["band"])
    if band < 0.0:
        raise MetricError(f"{w.metric}: option band = {o['band']!r} is negative")
    inside = np.abs(w.mean_gap() - target) <= band  # NaN counts as outside
    outside = np.nonzero(~inside)[0]
    if outside.size == 0:
        return 0.0
    last = int(outside[-1])
    if last == w.t.size - 1:
        return math.inf
    return float(w.t[last + 1] - w.start)


def _overshoot(w: _Window, o: Mapping[str, object]) -> float:
    target = _real(w.metric, "target", o["target"])
    z = w.mean_gap()
    if o.get("start_gap") is None:
        start_gap = float(z[0])
        if not math.isfinite(start_gap):
            raise MetricError(f"{w.metric}: the mean gap at the window's first sample is "
                              f"{start_gap!r}; give option start_gap")
    else:
        start_gap = _real(w.metric, "start_gap", o["start_gap"])
    if start_gap == target:
        raise MetricError(f"{w.metric}: start_gap = {start_gap!r} m equals target, so there "
                          "is no direction of travel; give option start_gap")
    beyond = z - target if target > start_gap else target - z
    return float(np.maximum(0.0, np.max(beyond)))


def _gap_min(w: _Window, o: Mapping[str, object]) -> float:
    return float(np.min(w.columns(GAPS)))


def _gap_max(w: _Window, o: Mapping[str, object]) -> float:
    return float(np.max(w.columns(GAPS)))


def _catcher_contacts(w: _Window, o: Mapping[str, object]) -> float:
    return float(w.onsets(CATCHER)[0].size)


def _skid_contacts(w: _Window, o: Mapping[str, object]) -> float:
    return float(w.onsets(SKID)[0].size)


def _touchdown_speed(w: _Window, o: Mapping[str, object]) -> float:
    magnets, samples = w.onsets(SKID)
    if magnets.size == 0:
        return 0.0
    gaps = np.stack([w.column_all(n) for n in GAPS])
    t = w.t_all
    speeds = []
    for n, k in zip(magnets.tolist(), samples.tolist(), strict=True):
        if k < 2 or not t[k - 1] > t[k - 2]:
            raise MetricError(f"{w.metric}: the skid contact of {GAPS[n]!r} at t = "
                              f"{float(t[k])!r} s has no two distinct samples before it to "
                              "estimate the speed")
        speeds.append((gaps[n, k - 1] - gaps[n, k - 2]) / (t[k - 1] - t[k - 2]))
    return float(max(speeds))


def _time_on_skids(w: _Window, o: Mapping[str, object]) -> float:
    c = w.contacts()[:, w.i0:w.i1]
    on = np.all(c == SKID, axis=0)
    if not on[-1]:
        return math.inf
    off = np.nonzero(~on)[0]
    k = 0 if off.size == 0 else int(off[-1]) + 1
    return float(w.t[k] - w.start)


def _current_peak(w: _Window, o: Mapping[str, object]) -> float:
    return float(np.max(np.abs(w.columns(CURRENTS))))


def _current_rms(w: _Window, o: Mapping[str, object]) -> float:
    return math.sqrt(_time_mean(w.t, np.mean(w.columns(CURRENTS) ** 2, axis=0)))


def _voltage_peak(w: _Window, o: Mapping[str, object]) -> float:
    return float(np.max(np.abs(w.columns(VOLTAGES))))


def _time_at_voltage_limit(w: _Window, o: Mapping[str, object]) -> float:
    v_max = _positive(w.metric, "v_max", o["v_max"])
    at = np.any(np.abs(w.columns(VOLTAGES)) >= v_max * (1.0 - VOLTAGE_LIMIT_TOL), axis=0)
    return float(np.sum(np.diff(w.t)[at[:-1]]))


def _roll_peak(w: _Window, o: Mapping[str, object]) -> float:
    return float(np.max(np.abs(w.column(ALPHA))))


def _pitch_peak(w: _Window, o: Mapping[str, object]) -> float:
    return float(np.max(np.abs(w.column(BETA))))


def _coil_losses(w: _Window, o: Mapping[str, object]) -> float:
    r = _positive(w.metric, "R", o["R"])
    return r * _trapz(w.t, np.sum(w.columns(CURRENTS) ** 2, axis=0))


# ---------------------------------------------------------------------------- registry


@dataclass(frozen=True)
class Metric:
    """One metric: `compute(data, **options)` checks the options and returns the value
    [unit]."""

    name: str
    unit: str
    description: str
    function: Callable[[_Window, Mapping[str, object]], float] = field(repr=False)
    options: frozenset[str] = _WINDOW  # the options compute() takes
    required: frozenset[str] = frozenset()  # those it cannot do without

    def compute(self, data: np.ndarray, **options: object) -> float:
        """The metric of the recorded run `data` [unit]; MetricError on an unknown,
        missing or invalid option, a missing column or an empty window."""
        unknown = sorted(set(options) - self.options)
        if unknown:
            raise MetricError(f"{self.name}: unknown option {unknown[0]!r} "
                              f"(it takes {', '.join(sorted(self.options))})")
        missing = sorted(n for n in self.required if options.get(n) is None)
        if missing:
            raise MetricError(f"{self.name}: needs option {missing[0]!r}")
        return float(self.function(_Window(self.name, data, options), options))


def _m(name: str, unit: str, description: str,
       function: Callable[[_Window, Mapping[str, object]], float],
       options: AbstractSet[str] = _WINDOW, required: AbstractSet[str] = frozenset()) -> Metric:
    return Metric(name, unit, description, function, frozenset(options), frozenset(required))


_REGISTRY = [
    _m("gap_error_peak", "m",
       "max over the window and the 4 magnets of |gap[n] - reference| [m]; reference is "
       "target (m) or reference='z_ref' (the Controller.z_ref column); gaps='measured' "
       "uses the sensors' readings",
       _gap_error_peak, _GAP_ERROR),
    _m("gap_error_rms", "m",
       "rms of gap[n] - reference over the window (time-weighted, trapezoidal) and the 4 "
       "magnets pooled [m]; with one sample the rms over the magnets",
       _gap_error_rms, _GAP_ERROR),
    _m("mean_gap_error_peak", "m",
       "max over the window of |mean of the 4 gaps - reference| [m]",
       _mean_gap_error_peak, _GAP_ERROR),
    _m("settling_time", "s",
       "time from start after which the mean gap stays within band (m) of target (m) to "
       "the window's end: t of the first sample after the last one outside, minus start "
       "[s]; 0 if never outside, inf if the last sample is outside",
       _settling_time, _WINDOW | {"target", "band"}, {"target", "band"}),
    _m("overshoot", "m",
       "how far the mean gap goes beyond target (m) in the direction of travel from "
       "start_gap (m, default the mean gap at the window's first sample) [m]; 0 if never",
       _overshoot, _WINDOW | {"target", "start_gap"}, {"target"}),
    _m("gap_min", "m", "smallest gap over the window and the 4 magnets [m]", _gap_min),
    _m("gap_max", "m", "largest gap over the window and the 4 magnets [m]", _gap_max),
    _m("catcher_contacts", "count",
       "catcher-contact onsets (contact becomes -1) in the window, summed over the 4 "
       "magnets; a contact at the window's first sample does not count", _catcher_contacts),
    _m("skid_contacts", "count",
       "skid-contact onsets (contact becomes +1) in the window, summed over the 4 magnets; "
       "a contact at the window's first sample does not count", _skid_contacts),
    _m("touchdown_speed", "m/s",
       "largest gap-opening speed of a magnet just before a skid-contact onset in the "
       "window, the backward difference of its two samples before the onset [m/s] "
       "(positive = falling toward the skids); 0 if no onset", _touchdown_speed),
    _m("time_on_skids", "s",
       "time from the window's start until all four magnets rest on their skids and stay "
       "there to the window's end [s]; inf if they are not all on them at the end",
       _time_on_skids),
    _m("current_peak", "A", "max |i[n]| over the window and the 4 coils [A]", _current_peak),
    _m("current_rms", "A",
       "rms of i[n] over the window (time-weighted, trapezoidal) and the 4 coils pooled [A]",
       _current_rms),
    _m("voltage_peak", "V", "max |v[n]| over the window and the 4 coils [V]", _voltage_peak),
    _m("time_at_voltage_limit", "s",
       "total time during which any coil has |v| >= v_max (V) * (1 - 1e-9), each interval "
       "[t_k, t_k+1) between window samples attributed to sample k [s]",
       _time_at_voltage_limit, _WINDOW | {"v_max"}, {"v_max"}),
    _m("roll_peak", "rad", "max |alpha| over the window [rad]", _roll_peak),
    _m("pitch_peak", "rad", "max |beta| over the window [rad]", _pitch_peak),
    _m("coil_losses", "J",
       "integral over the window of R (Ohm) * sum_n i[n]^2 dt, trapezoidal [J]",
       _coil_losses, _WINDOW | {"R"}, {"R"}),
]

METRICS: dict[str, Metric] = {m.name: m for m in _REGISTRY}


# ---------------------------------------------------------------------------- several


def compute_all(data: np.ndarray, specs: Mapping[str, Mapping[str, object]]) -> dict[str, float]:
    """label -> value for specs label -> {"metric": name, **options}, in the specs' order."""
    values: dict[str, float] = {}
    for label, spec in specs.items():
        if not isinstance(spec, Mapping) or "metric" not in spec:
            raise MetricError(f"{label}: the spec {spec!r} names no metric "
                              "(expected {'metric': name, **options})")
        name = spec["metric"]
        if not isinstance(name, str) or name not in METRICS:
            raise MetricError(f"{label}: unknown metric {name!r} "
                              f"(known: {', '.join(METRICS)})")
        options = {k: v for k, v in spec.items() if k != "metric"}
        try:
            values[label] = METRICS[name].compute(data, **options)
        except MetricError as e:
            if label == name:
                raise
            raise MetricError(f"{label}: {e}") from e
    return values


def check_limits(values: Mapping[str, float],
                 limits: Mapping[str, Mapping[str, float]]) -> dict[str, dict]:
    """label -> {"value", "min", "max", "pass"} for each label in `limits` (each
    {"min": y} and/or {"max": x}, both inclusive); a NaN value fails."""
    out: dict[str, dict] = {}
    for label, limit in limits.items():
        if label not in values:
            raise MetricError(f"limit on {label!r}: no such value (values: "
                              f"{', '.join(values) or 'none'})")
        if not isinstance(limit, Mapping) or not limit:
            raise MetricError(f"limit on {label!r}: {limit!r} is not {{'min': y}} and/or "
                              "{'max': x}")
        unknown = sorted(set(limit) - {"min", "max"})
        if unknown:
            raise MetricError(f"limit on {label!r}: unknown key {unknown[0]!r} "
                              "(expected 'min' and/or 'max')")
        bounds: dict[str, float | None] = {}
        for key in ("min", "max"):
            x = limit.get(key)
            bounds[key] = None if x is None else _real(f"limit on {label!r}", key, x)
        lo, hi = bounds["min"], bounds["max"]
        if lo is not None and hi is not None and lo > hi:
            raise MetricError(f"limit on {label!r}: min = {lo!r} is above max = {hi!r}")
        v = float(values[label])
        ok = not math.isnan(v) and (lo is None or v >= lo) and (hi is None or v <= hi)
        out[label] = {"value": v, "min": lo, "max": hi, "pass": bool(ok)}
    return out
