"""Controller, current loop and design as plain models."""

import math
import random

import pytest

from maglev_cosim.ems import analysis
from maglev_cosim.errors import ModelError, ParameterError
from maglev_cosim.model import design, magnet, params
from maglev_cosim.model.controller import (
    SX,
    SY,
    Controller,
    allocate,
    currents_to_modes,
    gaps_to_modes,
    modes_to_gaps,
)
from maglev_cosim.model.controller_interface import CONTROLLER
from maglev_cosim.model.current_loop import CurrentLoop
from maglev_cosim.model.current_loop_interface import CURRENT_LOOP
from maglev_cosim.model.plant import Plant

P = params.VEHICLE
TS = params.CONTROLLER["Ts"]


def test_transform_inverts_the_plant_kinematics():
    rnd = random.Random(1)
    plant = Plant()
    a, b = P["a"], P["b"]
    for _ in range(1000):
        q = [rnd.uniform(1e-3, 11e-3), rnd.uniform(-0.01, 0.01), rnd.uniform(-0.01, 0.01)]
        g = plant.gaps(q)  # the plant's own kinematics
        assert g == pytest.approx(modes_to_gaps(*q, a, b), abs=1e-18)
        back = gaps_to_modes(g, a, b)
        assert abs(back[0] - q[0]) <= 1e-15
        assert abs(back[1] - q[1]) <= 1e-15 and abs(back[2] - q[2]) <= 1e-15
        assert abs(g[0] + g[3] - g[1] - g[2]) <= 1e-17  # eq. 10d: rigid body


def test_allocation_is_orthogonal_and_inverts():
    rnd = random.Random(2)
    for _ in range(1000):
        m = [rnd.uniform(-5, 5) for _ in range(3)]
        i = allocate(0.0, *m)
        mean, roll, pitch, warp = currents_to_modes(i)
        assert abs(mean - m[0]) <= 1e-15 and abs(roll - m[1]) <= 1e-15
        assert abs(pitch - m[2]) <= 1e-15 and abs(warp) <= 1e-15
    # columns orthogonal; roll and pitch patterns follow sgn(y_n), sgn(x_n)
    assert sum(SY[n] * SX[n] for n in range(4)) == 0
    assert sum(SY) == 0 and sum(SX) == 0


def controller_at(q, **kw):
    """The control law alone (no supervisor: these tests give it no coil currents)."""
    c = Controller({"supervisor": 0, **kw})
    c.u[0:4] = modes_to_gaps(*q, P["a"], P["b"])
    c.u[4] = q[0]  # command = present gap: no heave error
    c.reset()
    return c


@pytest.mark.parametrize("mode", [0, 1, 2])
def test_error_on_one_loop_moves_only_its_mode_current(mode):
    q = [5e-3, 0.0, 0.0]
    c = controller_at(q)
    c.step(0.0, TS)  # sample 0: the prefilter starts at the measured gap
    off = list(q)
    off[mode] += 1e-4 if mode == 0 else 1e-4
    c.u[0:4] = modes_to_gaps(*off, P["a"], P["b"])
    for k in range(1, 20):
        c.step(k * TS, TS)
        y = c.outputs()
        currents = y[8:11]
        for j in range(3):
            if j == mode:
                assert currents[j] > 0.0  # gap too large / tilted: push back
            else:
                assert currents[j] == 0.0
        _, roll, pitch, warp = currents_to_modes(y[0:4])
        assert abs(warp) < 1e-14


def test_integrator_does_not_wind_up_while_limited():
    c = controller_at([5e-3, 0.0, 0.0])
    lim = c.p["i_alpha_max"]
    c.step(0.0, TS)
    c.u[0:4] = modes_to_gaps(5e-3, 2e-3, 0.0, P["a"], P["b"])  # big roll error
    for k in range(1, 5000):  # 1 s against the limit
        c.step(k * TS, TS)
        assert c.outputs()[9] <= lim
    assert c.outputs()[9] == lim
    # the integrator stopped where P + I reached the limit; unlimited it would hold
    # Ki * 1 s * 2e-3 rad = 24 A
    assert c._xi[1] == pytest.approx(lim - c.p["Kp_alpha"] * 2e-3, abs=1e-9)
    # error removed: the output leaves the limit at once instead of after unwinding
    c.u[0:4] = modes_to_gaps(5e-3, 0.0, 0.0, P["a"], P["b"])
    for k in range(5000, 5003):
        c.step(k * TS, TS)
    assert c.outputs()[9] < lim


def test_output_is_held_between_samples_and_delayed_one_sample():
    c = controller_at([5e-3, 0.0, 0.0])
    sub = 4
    seen = []
    rnd = random.Random(3)
    for k in range(40 * sub):
        # inputs change at every substep; only those at k*Ts may matter
        c.u[0:4] = modes_to_gaps(5e-3 + rnd.uniform(-1e-5, 1e-5), 0.0, 0.0, P["a"], P["b"])
        c.step(k * TS / sub, TS / sub)
        seen.append(list(c.outputs()))
    for k in range(len(seen)):
        if (k + 1) % sub:
            assert seen[k] == seen[k - 1] or k == 0


def test_stepping_at_a_fraction_of_ts_gives_the_same_samples():
    rnd = random.Random(4)
    gaps = [modes_to_gaps(5e-3 + rnd.uniform(-1e-4, 1e-4), rnd.uniform(-1e-4, 1e-4),
                          rnd.uniform(-1e-4, 1e-4), P["a"], P["b"]) for _ in range(50)]
    results = {}
    for sub in (1, 2, 4, 8):
        c = controller_at([5e-3, 0.0, 0.0])
        out = []
        for k in range(50):
            for j in range(sub):
                if j == 0:
                    c.u[0:4] = gaps[k]
                else:
                    c.u[0:4] = [0.0] * 4  # garbage between samples must not matter
                c.step((k * sub + j) * TS / sub, TS / sub)
            out.append(list(c.outputs()))
        results[sub] = out
    for sub in (2, 4, 8):
        assert results[sub] == results[1]


def test_one_long_step_processes_every_sample():
    a, b = controller_at([5e-3, 0.0, 0.0]), controller_at([5e-3, 0.0, 0.0])
    for c in (a, b):
        c.u[0:4] = modes_to_gaps(5.1e-3, 1e-4, -1e-4, P["a"], P["b"])
    for k in range(10):
        a.step(k * TS, TS)
    b.step(0.0, 10 * TS)
    assert a.outputs() == b.outputs()


def test_prefilter_is_critically_damped_from_the_measured_gap():
    c = controller_at([11e-3, 0.0, 0.0])
    c.u[4] = 5e-3
    w = c.p["w_ref"]
    for k in range(5000):
        c.step(k * TS, TS)
        t = k * TS  # z_ref shown at (k+1) Ts was computed at sample k
        expected = 5e-3 + 6e-3 * (1 + w * t) * math.exp(-w * t)
        assert c.outputs()[4] == pytest.approx(expected, abs=1e-12)


def test_current_loop_is_proportional_limited_and_delayed():
    cl = CurrentLoop()
    kp = cl.p["Kp"]
    ts = cl.p["Ts"]
    cl.u[0:4] = [1.0, 5.0, -3.0, 30.0]  # refs: negative and too large are clipped
    cl.u[4:8] = [0.99, 5.5, 0.0, 19.9]
    cl.reset()
    assert cl.outputs()[:4] == [0.0] * 4
    cl.step(0.0, ts)
    v = cl.outputs()
    assert v[0] == pytest.approx(kp * 0.01)
    assert v[1] == pytest.approx(-kp * 0.5)
    assert v[2] == 0.0
    assert v[3] == pytest.approx(kp * 0.1)
    cl.u[0:4] = [20.0, 0.0, 0.0, 0.0]
    cl.u[4:8] = [0.0] * 4
    cl.step(ts, ts)
    assert cl.outputs()[0] == cl.p["V_max"]


def test_design_keeps_40_degrees_with_delays_and_current_loop():
    cl = params.CURRENT_LOOP
    for vehicle in (P, {**P, "M": 300.0, "J_alpha": 18.0}, {**P, "N": 700.0}):
        gains = design.design_controller(vehicle, cl)
        for m in design.MODES:
            pm, wc = analysis.phase_margin(vehicle, cl, TS, m, gains[m])
            assert pm >= 40.0, (m, pm)
            assert wc == pytest.approx(gains[m].wc, rel=1e-6)


def test_design_follows_the_plant():
    base = design.design_controller(P, params.CURRENT_LOOP)
    heavy = design.design_controller({**P, "M": 400.0}, params.CURRENT_LOOP)
    assert heavy["I_bias"] == pytest.approx(base["I_bias"] * math.sqrt(2))
    assert heavy["z"].Kp != base["z"].Kp
    # the declared start values are the design's
    assert CONTROLLER["Kp_z"].start == base["z"].Kp
    assert CONTROLLER["I_bias"].start == base["I_bias"]
    assert base["I_bias"] == pytest.approx(
        magnet.equilibrium_current(P, 5e-3) * (168 + 2) / 168)


@pytest.mark.parametrize("name, value", [("Ts", 0.0), ("Kp_z", -1.0), ("Tf_alpha", 0.0),
                                         ("i_ref_max", math.nan), ("w_ref", -10.0)])
def test_controller_refuses_bad_parameters(name, value):
    with pytest.raises(ParameterError, match=rf"Controller: {name} ="):
        Controller({name: value})


def test_tunable_parameter_change_is_checked():
    c = Controller()
    with pytest.raises(ParameterError, match="Kp_beta"):
        c.set_parameter("Kp_beta", -3.0)
    assert c.p["Kp_beta"] == CONTROLLER["Kp_beta"].start


@pytest.mark.parametrize("name, value", [("Kp", 0.0), ("V_max", -1.0), ("Ts", math.inf)])
def test_current_loop_refuses_bad_parameters(name, value):
    with pytest.raises(ParameterError, match=rf"CurrentLoop: {name} ="):
        CurrentLoop({name: value})
    assert name in CURRENT_LOOP


def test_sampled_blocks_refuse_bad_steps_and_inputs():
    c = Controller()
    with pytest.raises(ModelError, match=r"Controller: step size -0.0001"):
        c.step(0.0, -1e-4)
    c.u[5] = math.inf
    with pytest.raises(ModelError, match="alpha_cmd = inf"):
        c.step(0.0, TS)
