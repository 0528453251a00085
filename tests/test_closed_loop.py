"""The three plain modules in a closed loop (no FMI): the paper's lift, Figure 6."""

import numpy as np
import pytest

from maglev_cosim.ems.closed_loop import Schedule, simulate
from maglev_cosim.model import design, magnet, params

P = params.VEHICLE


@pytest.fixture(scope="module")
def lift():
    r = simulate(1.5, record_every=4)
    return {k: np.asarray(v) for k, v in r.items()}


@pytest.mark.slow
def test_lift_from_11_to_5_mm(lift):
    t, z = lift["time"], lift["Plant.z"]
    assert z[0] == P["gap_land"]
    assert z.min() >= 5e-3 - 0.05e-3  # no overshoot beyond 0.05 mm
    assert np.abs(z[t >= 1.0] - 5e-3).max() <= 0.12e-3
    for n in range(1, 5):
        assert lift[f"Plant.i[{n}]"][-1] == pytest.approx(5.52, rel=1e-3)
        assert lift[f"Plant.gap[{n}]"][-1] == pytest.approx(5e-3, abs=1e-6)
    assert abs(lift["Plant.alpha"][-1]) < 1e-5 and abs(lift["Plant.beta"][-1]) < 1e-5
    assert lift["Plant.contact[1]"][-1] == 0
    assert (lift["Plant.z"] > P["gap_min"]).all()  # catcher never touched


@pytest.mark.slow
def test_lift_looks_like_the_reference_run(lift):
    t, z = lift["time"], lift["Plant.z"]
    outside = np.nonzero(np.abs(z - 5e-3) > 0.12e-3)[0]
    settle = t[outside[-1] + 1]
    assert 0.3 < settle < 0.7  # "about 0.5 s after the command"
    peak = max(lift[f"Plant.i[{n}]"].max() for n in range(1, 5))
    assert 11.0 < peak < 15.0  # "peaks near 13 A per coil"
    v = np.array([lift[f"CurrentLoop.v[{n}]"] for n in range(1, 5)])
    at_limit = t[(np.abs(v) >= P["V_max"]).any(axis=0)]
    assert at_limit.size and at_limit.max() < 0.05  # V_max only while energising
    # the reference, not the measurement, leads: z_ref descends monotonically
    assert (np.diff(lift["Controller.z_ref"]) <= 1e-15).all()


@pytest.mark.slow
def test_off_centre_load_is_levelled_by_unequal_currents():
    y_cg = 0.03
    r = simulate(1.5, parameters={"Plant": {"y_cg": y_cg}}, record_every=100)
    i = [r[f"Plant.i[{n}]"][-1] for n in range(1, 5)]
    assert abs(r["Plant.alpha"][-1]) < 1e-5 and abs(r["Plant.beta"][-1]) < 1e-5
    assert r["Plant.z"][-1] == pytest.approx(5e-3, abs=1e-6)
    # magnets 1 and 3 (y = +b) carry more of a load shifted towards +y
    assert i[0] + i[2] > i[1] + i[3] + 0.1


@pytest.mark.slow
def test_heavier_vehicle_with_redesigned_controller_still_lifts():
    heavy = {**P, "M": 260.0}
    ctrl = design.gains_to_parameters(design.design_controller(heavy, params.CURRENT_LOOP))
    r = simulate(1.5, parameters={"Plant": {"M": 260.0}, "Controller": ctrl},
                 record_every=100)
    z = np.asarray(r["Plant.z"])
    assert z.min() >= 5e-3 - 0.05e-3
    assert z[-1] == pytest.approx(5e-3, abs=1e-6)
    assert r["Plant.i[1]"][-1] == pytest.approx(magnet.equilibrium_current(heavy, 5e-3),
                                                rel=1e-3)


@pytest.mark.slow
def test_slower_position_loop_schedule():
    """At 2 kHz (the slowest sensible rate) the redesigned loop still lifts and settles,
    with an overshoot under 10 % of the travel."""
    sched = Schedule(ticks={"Plant": 1, "CurrentLoop": 1, "Controller": 10})
    g = design.design_controller(P, params.CURRENT_LOOP, ts=5e-4)
    ctrl = {"Ts": 5e-4, **design.gains_to_parameters(g)}
    r = simulate(1.5, parameters={"Controller": ctrl}, schedule=sched, record_every=100)
    z = np.asarray(r["Plant.z"])
    assert z.min() >= 5e-3 - 0.6e-3
    assert z[-1] == pytest.approx(5e-3, abs=1e-6)
