"""Metrics of a recorded run, on synthetic recordings with analytic answers."""

import dataclasses
import math

import numpy as np
import pytest

from maglev_cosim.ems.metrics import METRICS, MetricError, check_limits, compute_all
from maglev_cosim.errors import UserError

GAPS = [f"Plant.gap[{n}]" for n in range(1, 5)]
CURRENTS = [f"Plant.i[{n}]" for n in range(1, 5)]
VOLTAGES = [f"CurrentLoop.v[{n}]" for n in range(1, 5)]
CONTACTS = [f"Plant.contact[{n}]" for n in range(1, 5)]


def record(t, **groups):
    """A structured array with `time` = t and, per keyword, columns: gaps/currents/
    voltages/contacts take a (4, n) array or one (n,) array for all four; any other
    keyword is a "Component.variable" name with dots written as "__"."""
    t = np.asarray(t, dtype=float)
    cols = {"time": t}
    names = {"gaps": GAPS, "currents": CURRENTS, "voltages": VOLTAGES, "contacts": CONTACTS}
    for key, value in groups.items():
        value = np.asarray(value, dtype=float)
        if key in names:
            rows = np.broadcast_to(value, (4, t.size))
            cols.update(zip(names[key], rows, strict=True))
        else:
            cols[key.replace("__", ".")] = np.broadcast_to(value, t.shape)
    data = np.zeros(t.size, dtype=[(n, float) for n in cols])
    for n, v in cols.items():
        data[n] = v
    return data


def m(name, data, **options):
    return METRICS[name].compute(data, **options)


def uneven(n, stop):
    """n ascending, unequally spaced times from 0 to stop."""
    u = np.linspace(0.0, 1.0, n)
    return stop * (u + 0.4 * u ** 2) / 1.4


# ---------------------------------------------------------------------------- registry


def test_registry_holds_every_metric_with_its_unit():
    units = {
        "gap_error_peak": "m", "gap_error_rms": "m", "mean_gap_error_peak": "m",
        "settling_time": "s", "overshoot": "m", "gap_min": "m", "gap_max": "m",
        "catcher_contacts": "count", "skid_contacts": "count", "touchdown_speed": "m/s",
        "current_peak": "A", "current_rms": "A", "voltage_peak": "V",
        "time_at_voltage_limit": "s", "roll_peak": "rad", "pitch_peak": "rad",
        "coil_losses": "J", "time_on_skids": "s",
    }
    assert {k: v.unit for k, v in METRICS.items()} == units
    for name, metric in METRICS.items():
        assert metric.name == name and metric.description
    with pytest.raises(dataclasses.FrozenInstanceError):
        METRICS["gap_min"].unit = "mm"
    assert issubclass(MetricError, UserError)


# ---------------------------------------------------------------------------- gap errors


def test_gap_error_peak_is_over_magnets_and_window_and_excludes_a_spike_outside():
    t = np.linspace(0.0, 1.0, 11)
    g = np.full((4, t.size), 5e-3)
    g[2, 3] = 5.3e-3   # t = 0.3: +0.3 mm on magnet 3
    g[0, 4] = 4.6e-3   # t = 0.4: -0.4 mm on magnet 1
    g[1, 7] = 9e-3     # t = 0.7: a spike of 4 mm on magnet 2
    data = record(t, gaps=g)
    assert m("gap_error_peak", data, target=5e-3) == pytest.approx(4e-3)
    assert m("gap_error_peak", data, target=5e-3, stop=0.6) == pytest.approx(0.4e-3)
    # the window is inclusive: stop=0.3 keeps the sample at t[3] = 0.30000000000000004
    assert m("gap_error_peak", data, target=5e-3, stop=0.3) == pytest.approx(0.3e-3)
    assert m("gap_error_peak", data, target=5e-3, start=0.8) == pytest.approx(0.0)
    assert m("gap_min", data, stop=0.6) == pytest.approx(4.6e-3)
    assert m("gap_max", data) == pytest.approx(9e-3)
    assert m("gap_max", data, start=0.75) == pytest.approx(5e-3)


def test_mean_gap_error_peak_uses_the_mean_of_the_four_gaps():
    t = np.linspace(0.0, 1.0, 5)
    z = np.array([5.0, 5.2, 4.9, 5.0, 5.0]) * 1e-3
    roll = np.array([0.0, 1.0, -2.0, 0.5, 0.0]) * 1e-3  # cancels in the mean
    g = np.stack([z + roll, z - roll, z + roll, z - roll])
    data = record(t, gaps=g)
    assert m("mean_gap_error_peak", data, target=5e-3) == pytest.approx(0.2e-3)
    assert m("gap_error_peak", data, target=5e-3) == pytest.approx(2.1e-3)


def test_gap_errors_against_the_z_ref_column():
    t = np.linspace(0.0, 1.0, 101)
    z_ref = 11e-3 - 6e-3 * (1.0 - np.exp(-5.0 * t))
    offsets = np.array([0.1, -0.2, 0.05, 0.05])[:, None] * 1e-3
    data = record(t, gaps=z_ref + offsets, Controller__z_ref=z_ref)
    assert m("gap_error_peak", data, reference="z_ref") == pytest.approx(0.2e-3)
    # pooled rms of constant offsets: sqrt(mean of squares)
    rms = math.sqrt((0.1 ** 2 + 0.2 ** 2 + 0.05 ** 2 + 0.05 ** 2) / 4) * 1e-3
    assert m("gap_error_rms", data, reference="z_ref") == pytest.approx(rms, rel=1e-9)
    assert m("mean_gap_error_peak", data, reference="z_ref") == pytest.approx(0.0, abs=1e-12)
    # against the constant target the error is the whole travel
    assert m("gap_error_peak", data, target=5e-3) > 5e-3


def test_gap_error_rms_of_sines_is_amplitude_over_sqrt2_pooled():
    t = uneven(200001, 2.0)  # 10 periods of 5 Hz, unequal steps
    amps = np.array([1.0, 2.0, 0.5, 1.5])[:, None] * 1e-4
    phases = np.array([0.0, 1.0, 2.0, 3.0])[:, None]
    data = record(t, gaps=5e-3 + amps * np.sin(2 * np.pi * 5.0 * t + phases))
    pooled = math.sqrt(np.mean(amps[:, 0] ** 2) / 2)
    assert m("gap_error_rms", data, target=5e-3) == pytest.approx(pooled, rel=1e-6)
    one = record(t, gaps=5e-3 + 1e-4 * np.sin(2 * np.pi * 5.0 * t))
    assert m("gap_error_rms", one, target=5e-3) == pytest.approx(1e-4 / math.sqrt(2), rel=1e-6)


def test_rms_is_time_weighted_and_one_sample_is_the_value():
    # error 0 at t = 0 and 1, 1 mm at t = 1.1: trapezoid of e^2 = 0.5 * 1e-6 * 0.1 over 1.1 s
    data = record([0.0, 1.0, 1.1], gaps=[0.0, 0.0, 1e-3])
    assert m("gap_error_rms", data, target=0.0) == pytest.approx(math.sqrt(0.05e-6 / 1.1))
    single = record([0.3], gaps=np.array([[1.0], [-1.0], [3.0], [1.0]]) * 1e-3)
    assert m("gap_error_rms", single, target=0.0) == pytest.approx(math.sqrt(3.0) * 1e-3)
    assert m("gap_error_rms", single, target=0.0, start=0.3, stop=0.3) == pytest.approx(
        math.sqrt(3.0) * 1e-3)


# ---------------------------------------------------------------------------- transient


def _exponential_lift(t, z0=11e-3, target=5e-3, tau=0.1):
    z = target + (z0 - target) * np.exp(-t / tau)
    roll = 0.2e-3 * np.sin(7.0 * t)  # in the gaps, not in their mean
    return record(t, gaps=np.stack([z + roll, z - roll, z - roll, z + roll]))


def test_settling_time_of_an_exponential_approach_within_one_sample():
    t = uneven(2001, 1.5)
    data = _exponential_lift(t)
    band = 0.12e-3
    exact = 0.1 * math.log(6e-3 / band)  # |z - target| = 6 mm exp(-t/tau) = band
    got = m("settling_time", data, target=5e-3, band=band)
    k = np.searchsorted(t, exact)
    assert t[k - 1] < exact <= got <= t[k] + 1e-15
    # from a later start: the same instant, measured from that start
    assert m("settling_time", data, target=5e-3, band=band, start=0.1) == pytest.approx(
        got - 0.1, abs=1e-12)
    # a window that ends before it settles, a band that the whole run is in, band 0
    assert m("settling_time", data, target=5e-3, band=band, stop=0.3) == math.inf
    assert m("settling_time", data, target=5e-3, band=7e-3) == 0.0
    assert m("settling_time", data, target=5e-3, band=0.0) == math.inf


def test_settling_time_counts_a_late_excursion():
    t = np.linspace(0.0, 1.0, 11)
    z = np.full(t.size, 5e-3)
    z[0], z[6] = 11e-3, 5.5e-3  # settled at 0.1 s, out again at 0.6 s
    data = record(t, gaps=z)
    assert m("settling_time", data, target=5e-3, band=0.1e-3) == pytest.approx(0.7)
    assert m("settling_time", data, target=5e-3, band=0.1e-3, stop=0.5) == pytest.approx(0.1)


def test_overshoot_is_beyond_the_target_in_the_direction_of_travel():
    t = np.linspace(0.0, 1.0, 6)
    lift = record(t, gaps=np.array([11.0, 11.5, 8.0, 4.6, 5.1, 5.0]) * 1e-3)
    assert m("overshoot", lift, target=5e-3) == pytest.approx(0.4e-3)
    # the 11.5 mm dip away from the target is not overshoot
    assert m("overshoot", lift, target=5e-3, stop=0.4) == pytest.approx(0.0)
    lower = record(t, gaps=np.array([5.0, 4.9, 8.0, 11.3, 10.8, 11.0]) * 1e-3)
    assert m("overshoot", lower, target=11e-3) == pytest.approx(0.3e-3)
    monotone = _exponential_lift(np.linspace(0.0, 1.0, 101))
    assert m("overshoot", monotone, target=5e-3) == 0.0
    # start_gap sets the direction when the window starts at the target
    hold = record(t, gaps=np.array([5.0, 4.8, 5.2, 5.0, 5.0, 5.0]) * 1e-3)
    assert m("overshoot", hold, target=5e-3, start_gap=11e-3) == pytest.approx(0.2e-3)
    assert m("overshoot", hold, target=5e-3, start_gap=1e-3) == pytest.approx(0.2e-3)
    with pytest.raises(MetricError, match="overshoot.*start_gap"):
        m("overshoot", hold, target=5e-3)
    # the default start_gap is the window's first sample: from t = 0.6 (4.6 mm) the travel
    # to 4.9 mm is upward, and 5.1 mm is 0.2 mm beyond
    assert m("overshoot", lift, target=4.9e-3, start=0.6) == pytest.approx(0.2e-3)
    assert m("overshoot", lift, target=5.2e-3, start=0.6) == 0.0


# ---------------------------------------------------------------------------- contacts


def _contacts():
    t = np.arange(8) * 0.1
    c = np.array([
        [1, 1, 0, 0, 1, 0, 1, 1],     # on the skid at the start, two onsets after
        [0, -1, -1, 0, -1, 0, 0, 0],  # two catcher onsets
        [-1, 0, 1, -1, 0, 0, 0, 0],   # catcher at the start, one skid and one catcher onset
        [0, 0, 0, 0, 0, 0, 0, 0],
    ])
    return t, c


def test_contact_onsets_are_counted_not_samples_and_not_at_the_window_start():
    t, c = _contacts()
    data = record(t, contacts=c, gaps=11e-3)
    assert m("skid_contacts", data) == 3
    assert m("catcher_contacts", data) == 3
    # from t = 0.4 the skid contact of magnet 1 present at the first sample does not count
    assert m("skid_contacts", data, start=0.4) == 1
    assert m("catcher_contacts", data, start=0.4) == 0
    assert m("catcher_contacts", data, start=0.1, stop=0.3) == 1
    assert m("skid_contacts", data, stop=0.0) == 0


def test_contact_columns_must_hold_minus_one_zero_or_one():
    t, c = _contacts()
    c = c.astype(float)
    c[3, 5] = 0.5
    with pytest.raises(MetricError, match=r"skid_contacts.*Plant\.contact\[4\].*0\.5"):
        m("skid_contacts", record(t, contacts=c))


def test_touchdown_speed_is_the_largest_backward_difference_before_an_onset():
    t = uneven(41, 0.4)
    speeds = np.array([0.02, 0.05, 0.03, 0.0])  # m/s, magnet 4 never lands
    g = np.minimum(5e-3 + speeds[:, None] * t, 11e-3)
    g[3] = 5e-3
    c = np.where(g >= 11e-3 - 1e-15, 1, 0)
    data = record(t, gaps=g, contacts=c)
    # magnet 2 lands first; its two samples before landing lie on the line
    assert m("touchdown_speed", data) == pytest.approx(0.05, rel=1e-9)
    assert m("skid_contacts", data) == 3
    # a window that holds only the landings of magnets 1 and 3
    t2 = t[np.argmax(c[1])]
    assert m("touchdown_speed", data, start=t2) == pytest.approx(0.03, rel=1e-9)
    # no onset in the window: 0
    assert m("touchdown_speed", data, stop=0.05) == 0.0
    rest = record(t, gaps=11e-3, contacts=1)
    assert m("touchdown_speed", rest) == 0.0


# ---------------------------------------------------------------------------- coils


def test_current_and_voltage_peaks_are_magnitudes_over_the_window():
    t = np.linspace(0.0, 1.0, 6)
    i = np.zeros((4, 6))
    i[1, 2], i[3, 5] = 13.0, 20.0
    v = np.zeros((4, 6))
    v[0, 1], v[2, 3], v[3, 4] = 150.0, -151.0, 40.0
    data = record(t, currents=i, voltages=v)
    assert m("current_peak", data) == pytest.approx(20.0)
    assert m("current_peak", data, stop=0.9) == pytest.approx(13.0)
    assert m("voltage_peak", data) == pytest.approx(151.0)
    assert m("voltage_peak", data, start=0.7) == pytest.approx(40.0)


def test_roll_and_pitch_peaks_are_magnitudes():
    t = np.linspace(0.0, 1.0, 5)
    data = record(t, Plant__alpha=[0.0, 1e-3, -3e-3, 2e-3, 0.0],
                  Plant__beta=[0.0, -4e-4, 1e-4, 0.0, 5e-5])
    assert m("roll_peak", data) == pytest.approx(3e-3)
    assert m("roll_peak", data, start=0.6) == pytest.approx(2e-3)
    assert m("pitch_peak", data) == pytest.approx(4e-4)


def test_ramp_integrals_are_exact_on_unequal_steps():
    # i^2 = c t on every coil: the trapezoidal rule is exact for the linear integrand
    t = uneven(7, 2.0)
    c = np.array([4.0, 9.0, 1.0, 16.0])[:, None]  # A^2/s
    data = record(t, currents=np.sqrt(c * t))
    R = 2.0
    assert m("coil_losses", data, R=R) == pytest.approx(R * c.sum() * 2.0 ** 2 / 2, rel=1e-12)
    # over [0.5, 2] s: only the samples inside; the window here starts at a sample
    t0 = t[2]
    assert m("coil_losses", data, R=R, start=t0) == pytest.approx(
        R * c.sum() * (2.0 ** 2 - t0 ** 2) / 2, rel=1e-12)
    # pooled rms: sqrt(mean_n c_n * T / 2)
    assert m("current_rms", data) == pytest.approx(math.sqrt(c.mean() * 2.0 / 2), rel=1e-12)
    assert m("coil_losses", record([0.5], currents=3.0), R=R) == 0.0


def test_current_rms_of_a_sine_on_a_bias():
    t = np.linspace(0.0, 1.0, 100001)
    i = 5.52 + 2.0 * np.sin(2 * np.pi * 4.0 * t)
    data = record(t, currents=i)
    assert m("current_rms", data) == pytest.approx(math.sqrt(5.52 ** 2 + 2.0), rel=1e-6)


def test_time_at_voltage_limit_attributes_each_interval_to_its_first_sample():
    t = np.array([0.0, 0.001, 0.003, 0.006, 0.010, 0.015])
    v = np.zeros((4, t.size))
    v[0, 0] = 150.0                      # [0, 0.001): 1 ms
    v[2, 1] = -150.0 * (1 - 1e-12)      # [0.001, 0.003): 2 ms, inside the tolerance
    v[1, 2] = 149.9                      # not at the limit
    v[3, 3] = 150.0                      # [0.006, 0.010): 4 ms
    v[0, 5] = 150.0                      # the last sample has no interval
    data = record(t, voltages=v)
    assert m("time_at_voltage_limit", data, v_max=150.0) == pytest.approx(0.007)
    assert m("time_at_voltage_limit", data, v_max=149.9) == pytest.approx(0.010)
    # the window [0.001, 0.006]: the intervals of samples 1 and 2 only
    assert m("time_at_voltage_limit", data, v_max=150.0, start=0.001, stop=0.006) == (
        pytest.approx(0.002))


# ---------------------------------------------------------------------------- errors


def test_a_missing_column_names_the_metric_and_the_column():
    t = np.linspace(0.0, 1.0, 3)
    data = record(t, gaps=5e-3)
    reduced = data[[n for n in data.dtype.names if n != "Plant.gap[3]"]]
    with pytest.raises(MetricError, match=r"gap_error_peak.*Plant\.gap\[3\]"):
        m("gap_error_peak", reduced, target=5e-3)
    with pytest.raises(MetricError, match=r"gap_error_rms.*Controller\.z_ref"):
        m("gap_error_rms", data, reference="z_ref")
    with pytest.raises(MetricError, match=r"coil_losses.*Plant\.i\[1\]"):
        m("coil_losses", data, R=2.0)
    with pytest.raises(MetricError, match=r"roll_peak.*Plant\.alpha"):
        m("roll_peak", data)
    with pytest.raises(MetricError, match=r"catcher_contacts.*Plant\.contact\[1\]"):
        m("catcher_contacts", data)
    with pytest.raises(MetricError, match=r"gap_min.*'time'"):
        m("gap_min", data[list(GAPS)])


def test_unknown_and_missing_options_are_errors():
    data = record(np.linspace(0.0, 1.0, 3), gaps=5e-3, voltages=0.0, currents=1.0)
    with pytest.raises(MetricError, match=r"gap_min.*unknown option 'target'"):
        m("gap_min", data, target=5e-3)
    with pytest.raises(MetricError, match=r"settling_time.*unknown option 'bnad'"):
        m("settling_time", data, target=5e-3, bnad=1e-4)
    with pytest.raises(MetricError, match=r"settling_time.*'band'"):
        m("settling_time", data, target=5e-3)
    with pytest.raises(MetricError, match=r"time_at_voltage_limit.*'v_max'"):
        m("time_at_voltage_limit", data)
    with pytest.raises(MetricError, match=r"coil_losses.*'R'"):
        m("coil_losses", data)
    with pytest.raises(MetricError, match=r"gap_error_peak.*target.*reference"):
        m("gap_error_peak", data)
    with pytest.raises(MetricError, match=r"gap_error_peak.*not both"):
        m("gap_error_peak", data, target=5e-3, reference="z_ref")
    with pytest.raises(MetricError, match=r"gap_error_rms.*reference.*'z_cmd'"):
        m("gap_error_rms", data, reference="z_cmd")


@pytest.mark.parametrize("name, options, pattern", [
    ("gap_min", {"start": 0.8, "stop": 0.2}, r"gap_min.*start.*0\.8.*stop.*0\.2"),
    ("gap_error_peak", {"target": math.nan}, r"gap_error_peak.*target.*nan"),
    ("gap_max", {"stop": math.inf}, r"gap_max.*stop.*inf"),
    ("gap_max", {"start": "0"}, r"gap_max.*start.*'0'.*not a number"),
    ("overshoot", {"target": True}, r"overshoot.*target.*True"),
    ("settling_time", {"target": 5e-3, "band": -1e-4}, r"settling_time.*band.*-0\.0001"),
    ("coil_losses", {"R": 0.0}, r"coil_losses.*R.*0\.0"),
    ("coil_losses", {"R": -2.0}, r"coil_losses.*R.*-2\.0"),
    ("time_at_voltage_limit", {"v_max": 0}, r"time_at_voltage_limit.*v_max.*0"),
    ("overshoot", {"target": 5e-3, "start_gap": math.inf}, r"overshoot.*start_gap.*inf"),
])
def test_invalid_option_values_name_metric_option_and_value(name, options, pattern):
    data = record(np.linspace(0.0, 1.0, 3), gaps=5e-3, voltages=0.0, currents=1.0)
    with pytest.raises(MetricError, match=pattern):
        m(name, data, **options)


def test_an_empty_window_and_a_bad_time_column_are_errors():
    t = np.array([0.0, 0.1, 0.2, 0.3])
    data = record(t, gaps=5e-3)
    with pytest.raises(MetricError, match="gap_min.*no sample"):
        m("gap_min", data, start=0.11, stop=0.19)
    with pytest.raises(MetricError, match="gap_max.*no sample"):
        m("gap_max", data, start=0.5)
    with pytest.raises(MetricError, match="gap_max.*no samples"):
        m("gap_max", data[:0])
    with pytest.raises(MetricError, match="gap_max.*not ascending at sample 2"):
        m("gap_max", record([0.0, 0.2, 0.1], gaps=5e-3))


# ---------------------------------------------------------------------------- several


def test_compute_all_takes_one_metric_twice_under_two_labels():
    t = np.linspace(0.0, 1.0, 11)
    g = np.full(t.size, 5e-3)
    g[2] = 6e-3
    data = record(t, gaps=g, currents=2.0)
    got = compute_all(data, {
        "early": {"metric": "gap_error_peak", "target": 5e-3, "stop": 0.5},
        "late": {"metric": "gap_error_peak", "target": 5e-3, "start": 0.5},
        "current_peak": {"metric": "current_peak"},
    })
    assert list(got) == ["early", "late", "current_peak"]
    assert got["early"] == pytest.approx(1e-3)
    assert got["late"] == pytest.approx(0.0)
    assert got["current_peak"] == pytest.approx(2.0)
    with pytest.raises(MetricError, match="x: unknown metric 'gap_peak'"):
        compute_all(data, {"x": {"metric": "gap_peak"}})
    with pytest.raises(MetricError, match="x: .*names no metric"):
        compute_all(data, {"x": {"target": 5e-3}})
    with pytest.raises(MetricError, match="late: gap_error_peak: unknown option 'band'"):
        compute_all(data, {"late": {"metric": "gap_error_peak", "target": 5e-3, "band": 1}})


def test_check_limits():
    values = {"settle": 0.48, "over": 0.0, "peak": 13.2, "broken": math.nan,
              "never": math.inf}
    got = check_limits(values, {
        "settle": {"max": 0.5}, "over": {"max": 0.0}, "peak": {"min": 5.0, "max": 13.0},
        "broken": {"max": 1.0}, "never": {"max": 1.0},
    })
    assert got["settle"] == {"value": 0.48, "min": None, "max": 0.5, "pass": True}
    assert got["over"]["pass"] is True  # limits are inclusive
    assert got["peak"] == {"value": 13.2, "min": 5.0, "max": 13.0, "pass": False}
    assert got["broken"]["pass"] is False
    assert got["never"]["pass"] is False
    assert check_limits({"peak": 4.0}, {"peak": {"min": 5.0}})["peak"]["pass"] is False
    assert check_limits({"peak": math.nan}, {"peak": {"min": 5.0}})["peak"]["pass"] is False
    assert list(got) == ["settle", "over", "peak", "broken", "never"]
    with pytest.raises(MetricError, match="'missing'"):
        check_limits(values, {"missing": {"max": 1.0}})
    with pytest.raises(MetricError, match="'peak'.*unknown key 'maximum'"):
        check_limits(values, {"peak": {"maximum": 1.0}})
    with pytest.raises(MetricError, match="'peak'.*min = 2.0 is above max = 1.0"):
        check_limits(values, {"peak": {"min": 2.0, "max": 1.0}})
    with pytest.raises(MetricError, match="'peak'.*max.*nan"):
        check_limits(values, {"peak": {"max": math.nan}})


def test_time_on_skids_is_when_the_last_corner_arrives_and_stays():
    t = np.linspace(0.0, 1.0, 11)
    contacts = {1: [0, 0, 1, 1, 1, 1, 1, 1, 1, 1, 1], 2: [0, 0, 0, 1, 1, 1, 1, 1, 1, 1, 1],
                3: [0, 0, 0, 0, 0, 1, 0, 1, 1, 1, 1], 4: [0, 0, 0, 0, 1, 1, 1, 1, 1, 1, 1]}
    fields = [("time", "f8")] + [(f"Plant.contact[{n}]", "i8") for n in range(1, 5)]
    data = np.zeros(11, dtype=fields)
    data["time"] = t
    for n, c in contacts.items():
        data[f"Plant.contact[{n}]"] = c
    assert METRICS["time_on_skids"].compute(data, start=0.1) == pytest.approx(0.6)
    data["Plant.contact[2]"][-1] = 0  # one corner off the skids at the end
    assert METRICS["time_on_skids"].compute(data) == math.inf
