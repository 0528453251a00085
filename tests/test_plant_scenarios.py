"""The plant's physics for scenarios: payload, rail-aware stops, saturation, coil faults,
sensors (plain model, no FMU)."""

import math

import numpy as np
import pytest

from maglev_cosim.errors import ModelError
from maglev_cosim.model import magnet, params
from maglev_cosim.model.plant import Plant
from maglev_cosim.model.sensors import SensorBank

P = params.VEHICLE
DT = 5e-5


def slot(plant, name):
    return [v.name for v in plant.interface.inputs].index(name)


def out(plant, name):
    return plant.outputs()[[v.name for v in plant.interface.outputs].index(name)]


def held_at(plant, gap, currents=None):
    """The plant levitating at `gap`, coils set to hold it (held by the caller's inputs)."""
    plant.reset()
    plant.q = [gap, 0.0, 0.0]
    plant.qd = [0.0, 0.0, 0.0]
    plant.active = ()
    i0 = magnet.equilibrium_current(P, gap)
    plant.set_currents(currents or [i0] * 4)
    return i0


def test_payload_adds_mass_moments_and_the_product_of_inertia():
    pl = Plant()
    m, x, y = 40.0, 0.3, 0.2
    for name, v in (("m_load", m), ("x_load", x), ("y_load", y)):
        pl.u[slot(pl, name)] = v
    pl._apply_inputs()
    mq = pl._mass
    assert mq[0][0] == P["M"] + m
    assert mq[0][1] == pytest.approx(m * y) and mq[0][2] == pytest.approx(m * x)
    assert mq[1][1] == pytest.approx(P["J_alpha"] + m * y * y)
    assert mq[2][2] == pytest.approx(P["J_beta"] + m * x * x)
    assert mq[1][2] == pytest.approx(m * x * y) == mq[2][1]  # the product of inertia
    # gravity acts at the shifted centre of gravity
    g = P["g"]
    assert pl._qg == pytest.approx(((P["M"] + m) * g, m * g * y, m * g * x))


def test_putting_a_load_down_conserves_momentum_and_lifting_it_keeps_the_velocity():
    pl = Plant()
    held_at(pl, 5e-3)
    pl.qd = [0.01, 0.0, 0.0]
    pl.u[slot(pl, "m_load")] = 50.0
    pl._apply_inputs()
    assert pl.qd[0] == pytest.approx(0.01 * P["M"] / (P["M"] + 50.0), rel=1e-12)
    pl.u[slot(pl, "m_load")] = 0.0
    v = pl.qd[0]
    pl._apply_inputs()
    assert pl.qd[0] == pytest.approx(v, rel=1e-12)


def test_equilibrium_currents_carry_the_payload():
    pl = Plant()
    pl.u[slot(pl, "m_load")] = 50.0
    pl._apply_inputs()
    i = magnet.equilibrium_current({**P, "M": P["M"] + 50.0}, 5e-3)
    assert i == pytest.approx(5e-3 * math.sqrt((P["M"] + 50) * P["g"]
                                               / (4 * magnet.force_constant(P))))
    pl.q, pl.qd, pl.active = [5e-3, 0.0, 0.0], [0.0, 0.0, 0.0], ()
    pl.set_currents([i] * 4)
    assert pl.accelerations(pl.q, [i] * 4) == pytest.approx([0.0, 0.0, 0.0], abs=1e-9)


def test_stops_act_on_the_gap_including_the_rail():
    pl = Plant()
    for n in range(1, 5):
        pl.u[slot(pl, f"rail[{n}]")] = 0.3e-3
    pl.step(0.0, DT)
    gaps = [out(pl, f"gap[{n}]") for n in range(1, 5)]
    assert gaps == pytest.approx([P["gap_land"]] * 4, abs=1e-15)  # still on the skids
    assert out(pl, "z") == pytest.approx(P["gap_land"] - 0.3e-3, abs=1e-15)  # body raised
    assert [out(pl, f"contact[{n}]") for n in range(1, 5)] == [1] * 4


def test_a_rail_larger_than_the_gap_puts_the_magnet_on_the_catcher_never_an_error():
    pl = Plant()
    i0 = held_at(pl, 5e-3)
    volts = [P["R"] * i0] * 4
    for n in range(4):
        pl.u[slot(pl, f"v[{n + 1}]")] = volts[n]
    pl.u[slot(pl, "rail[1]")] = -4.5e-3  # the track rises 4.5 mm under magnet 1
    for k in range(200):
        pl.step(k * DT, DT)
        gaps = pl.gaps()
        assert min(gaps) >= P["gap_min"] - 1e-12
    assert out(pl, "contact[1]") == -1
    assert out(pl, "gap[1]") == pytest.approx(P["gap_min"], abs=1e-12)


def test_stop_points_sit_at_the_magnets_actual_positions():
    pl = Plant({"dx[3]": 0.02, "dy[3]": -0.01})
    rows = [p[1:] for p in pl.stops.points]
    assert rows[2] == (P["b"] - 0.01, P["a"] + 0.02)
    # resting on the skids with placement errors the gaps are still the skid height
    pl.step(0.0, DT)
    assert [out(pl, f"gap[{n}]") for n in range(1, 5)] == pytest.approx([11e-3] * 4, abs=1e-14)


def test_saturation_caps_the_force_above_b_sat():
    pl = Plant()
    gap = 1e-3
    i_sat = 2 * gap * P_B_SAT() / (magnet.MU0 * P["N"])
    f_sat = P_B_SAT() ** 2 * P["A"] / magnet.MU0
    q = [gap, 0.0, 0.0]
    pl.q = q
    assert pl.forces(q, [0.5 * i_sat] * 4)[0] == pytest.approx(0.25 * f_sat, rel=1e-12)
    assert pl.forces(q, [i_sat] * 4)[0] == pytest.approx(f_sat, rel=1e-12)
    assert pl.forces(q, [20.0] * 4)[0] == pytest.approx(f_sat, rel=1e-12)  # not 44.6 kN
    assert f_sat < 4000.0
    # the flux linkage round-trips through the saturated branch
    pl.set_currents([20.0] * 4)
    assert pl.currents() == pytest.approx([20.0] * 4, rel=1e-12)


def P_B_SAT():
    return params.B_SAT


def test_the_lift_stays_below_saturation():
    # peak near lift-off: 13 A at 11 mm
    b = magnet.MU0 * P["N"] * 13.0 / (2 * 11e-3)
    assert b < 0.7 < params.B_SAT


def test_an_opened_coil_decays_through_the_protection_and_stays_at_zero():
    pl = Plant()
    i0 = held_at(pl, 5e-3)
    for n in range(1, 5):
        pl.u[slot(pl, f"v[{n}]")] = P["R"] * i0  # the driver keeps commanding
    pl.u[slot(pl, "coil_fault[4]")] = 1
    l5 = magnet.inductance(P, 5e-3)
    tau = l5 / (P["R"] + params.R_OPEN)
    pl.q, pl.qd = [5e-3, 0, 0], [0, 0, 0]
    pl._apply_inputs()
    pl.step(0.0, 2e-4)
    # the body barely moves in 0.2 ms: the decay is first order with L(5 mm)/(R + R_open)
    assert pl.currents()[3] == pytest.approx(i0 * math.exp(-2e-4 / tau), rel=2e-2)
    for k in range(1, 300):
        pl.step(k * 2e-4, 2e-4)
    assert pl.currents()[3] == pytest.approx(0.0, abs=1e-9)
    assert pl.forces()[3] == pytest.approx(0.0, abs=1e-6)


def test_sensor_bank_noise_lag_and_seed():
    a = SensorBank("gap", 4, 1e-5, 1e-4, 5e-5, seed=3)
    b = SensorBank("gap", 4, 1e-5, 1e-4, 5e-5, seed=3)
    c = SensorBank("gap", 4, 1e-5, 1e-4, 5e-5, seed=4)
    xs = [[5e-3] * 4] * 2000
    ya, yb, yc = [], [], []
    for x in xs:
        for bank, ys in ((a, ya), (b, yb), (c, yc)):
            bank.sample(x)
            ys.append(bank.read(x)[0])
    assert ya == yb and ya != yc
    e = np.array(ya[200:]) - 5e-3
    alpha = math.exp(-5e-5 / 1e-4)
    expected_rms = 1e-5 * math.sqrt((1 - alpha) / (1 + alpha))  # the lag's noise gain
    assert np.sqrt(np.mean(e ** 2)) == pytest.approx(expected_rms, rel=0.1)
    a.reset(0.0)
    a.sample(xs[0])
    assert a.read(xs[0])[0] == ya[0]  # the same noise after a reset


def test_ideal_sensors_read_the_true_values():
    pl = Plant()
    held_at(pl, 6e-3)
    pl.step(0.0, 1.3e-4)  # a step that is not a multiple of the sensor period
    for n in range(1, 5):
        assert out(pl, f"gap_meas[{n}]") == out(pl, f"gap[{n}]")
        assert out(pl, f"i_meas[{n}]") == out(pl, f"i[{n}]")
    assert out(pl, "gap_mean") == pytest.approx(sum(pl.gaps()) / 4, abs=0)


def test_noisy_sensors_do_not_depend_on_the_communication_step():
    par = {"gap_sensor_noise": 1e-5, "gap_sensor_T": 3e-5, "i_sensor_noise": 0.02,
           "sensor_seed": 7}
    runs = []
    for dt in (5e-5, 1e-4, 2e-4):
        pl = Plant(par)
        held_at(pl, 5e-3)
        pl.start(0.0)
        for n in range(1, 5):
            pl.u[slot(pl, f"v[{n}]")] = P["R"] * magnet.equilibrium_current(P, 5e-3)
        rows = []
        for k in range(round(4e-3 / dt)):
            pl.step(k * dt, dt)
            if round((k + 1) * dt / 2e-4, 9) % 1 == 0:
                rows.append(out(pl, "gap_meas[1]"))
        runs.append(rows)
    assert runs[0] == pytest.approx(runs[1], abs=1e-12)
    assert runs[0] == pytest.approx(runs[2], abs=1e-12)


def test_a_negative_payload_is_refused_and_changes_nothing():
    pl = Plant()
    pl.u[slot(pl, "m_load")] = -5.0
    before = pl.get_state()
    with pytest.raises(ModelError, match="m_load = -5.0"):
        pl.step(0.0, DT)
    assert pl.get_state() == before


def test_resting_on_a_warped_track_sits_on_three_skids_and_follows_it():
    """Four rail offsets that no plane fits: the body rests on three skids, the fourth
    magnet is clear of its own, and a slowly changing rail never jams the contact."""
    pl = Plant()
    for k in range(400):
        t = k * DT
        for n in range(1, 5):
            pl.u[slot(pl, f"rail[{n}]")] = 1e-9 * math.sin(2 * math.pi * (3 + n) * t) \
                + (2e-5 if n == 4 else 0.0)
        pl.step(t, DT)
        gaps = pl.gaps()
        assert max(gaps) <= P["gap_land"] + 1e-12
    contacts = [out(pl, f"contact[{n}]") for n in range(1, 5)]
    assert contacts.count(1) >= 3
    assert sorted(gaps)[1:] == pytest.approx([P["gap_land"]] * 3, abs=1e-12)
