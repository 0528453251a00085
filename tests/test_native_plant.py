"""The Plant's native twin (model/plant.c with contact.c and sensors.c) against the
Python Plant, bit for bit, without the FMI layer: the same inputs, every output the
same double; the same errors with the same texts; and sensors.c's generator against
CPython's random."""

import ctypes
import math
import random

import pytest

from maglev_cosim.errors import ModelError, ParameterError
from maglev_cosim.model import params
from maglev_cosim.model.plant import Plant
from maglev_cosim.model.plant_interface import PLANT
from tests import native_models
from tests.native_models import NativeModel, compile_model

SOURCES = ["plant.c", "contact.c", "sensors.c"]
P = params.VEHICLE
DT = params.PLANT_STEP
INPUTS = [v.name for v in PLANT.inputs]
OUTPUTS = [v.name for v in PLANT.outputs]
COMPARED = [k for k, name in enumerate(OUTPUTS) if name != "steps"]  # steps: the layer's


@pytest.fixture(scope="module")
def lib():
    return compile_model(PLANT, SOURCES)


def bits(y):
    return {OUTPUTS[k]: float(y[k]).hex() for k in COMPARED}


def pair(lib, parameters=None, inputs=None, t0=0.0):
    """Both models built and (re)started like the FMU wrapper does, with `inputs` set."""
    py, c = Plant(parameters), NativeModel(PLANT, lib, parameters)
    set_inputs((py, c), inputs or {})
    py.reset()
    py.start(t0)
    c.restart(t0)
    assert bits(c.outputs()) == bits(py.outputs())
    return py, c


def set_inputs(models, inputs):
    for name, value in inputs.items():
        for m in models:
            m.u[INPUTS.index(name)] = float(value)


def step_both(py, c, t, dt):
    """One step of each: both fail with the same text or neither does; then every
    output is the same double."""
    err = native_models.step_both(py, c, t, dt)
    assert bits(c.outputs()) == bits(py.outputs()), f"t = {t!r}"
    return err


def run(py, c, schedule, dt=DT, t0=0.0, steps=None):
    """Step both; `schedule(k)` gives the inputs changed before step k (or None)."""
    n = steps if steps is not None else len(schedule)
    for k in range(n):
        change = schedule(k) if callable(schedule) else schedule[k]
        if change:
            set_inputs((py, c), change)
        step_both(py, c, t0 + k * dt, dt)


def volts(v):
    vs = v if isinstance(v, (list, tuple)) else [v] * 4
    return {f"v[{n}]": vs[n - 1] for n in range(1, 5)}


# ----------------------------------------------------------------- the physics


def test_lift_like_voltages_from_rest_lift_off_fly_and_hit_the_catcher(lib):
    py, c = pair(lib)
    run(py, c, lambda k: volts(min(40.0, 0.1 * k)) if k % 10 == 0 else None, steps=2400)
    assert py.contacts() != [1, 1, 1, 1]  # it left the skids


@pytest.mark.parametrize("seed", range(4))
def test_random_voltages_forces_step_sizes_and_start_times(lib, seed):
    rnd = random.Random(seed)
    t0 = rnd.choice((0.0, 0.0123, 1.7, -0.25))
    par = {"z0": rnd.choice((5e-3, 8e-3, 11e-3))}
    if seed % 2:
        par.update({"x_cg": 0.03, "y_cg": -0.02, "dx[3]": 0.02, "dy[2]": -0.01,
                    "dk[1]": -0.05, "h_max": 3e-5})
    py, c = pair(lib, par, t0=t0)
    t = t0
    for _ in range(250):
        set_inputs((py, c), volts([rnd.uniform(-10.0, 70.0) for _ in range(4)]))
        if rnd.random() < 0.1:
            set_inputs((py, c), {"F_ext": rnd.uniform(-800, 800),
                                 "T_alpha": rnd.uniform(-30, 30), "T_beta": rnd.uniform(-30, 30)})
        dt = rnd.choice((DT, 1e-4, 2e-4, 3.3e-5, 1.7e-4, 1e-3))
        step_both(py, c, t, dt)
        t += dt


def test_landing_hard_on_the_skids_after_a_free_fall(lib):
    py, c = pair(lib, {"z0": 5e-3})
    run(py, c, [None] * 800)  # 35 ms of free fall, the impact, then at rest
    assert py.contacts() == [1, 1, 1, 1] and py.qd == [0.0, 0.0, 0.0]


def test_tilted_landing_and_one_sided_lift_onto_the_catcher(lib):
    py, c = pair(lib, {"z0": 5e-3, "alpha0": 1e-3, "beta0": -2e-3})
    run(py, c, [None] * 400 + [volts([60.0, 0.0, 60.0, 10.0])] + [None] * 1400)
    assert py.contacts() == [-1, 1, -1, 1]  # pivoting on two skids up to the catcher


def test_large_internal_steps_locate_the_catcher_impact(lib):
    """Trial RK4 stages go through the catcher (a gap <= 0, caught) and the impact is
    bisected."""
    py, c = pair(lib, {"h_max": 1e-3}, volts(150.0))
    run(py, c, [None] * 60, dt=1e-3)
    assert py.contacts() == [-1] * 4


def test_rail_steps_move_the_stops_under_the_resting_and_the_flying_body(lib):
    py, c = pair(lib)
    run(py, c, {0: {f"rail[{n}]": 0.3e-3 for n in range(1, 5)}, 50: {"rail[2]": -2e-3},
                100: {"rail[1]": 5e-4}, 150: volts(30.0), 900: {"rail[3]": -4e-3},
                1000: {"rail[4]": 1e-3}}.get, steps=1200)


def test_resting_on_a_warped_rail_sits_on_three_skids(lib):
    py, c = pair(lib)

    def rail(k):
        t = k * DT
        return {f"rail[{n}]": 1e-9 * math.sin(2 * math.pi * (3 + n) * t)
                + (2e-5 if n == 4 else 0.0) for n in range(1, 5)}

    run(py, c, rail, steps=400)
    assert py.contacts().count(1) >= 3


def test_warped_rail_with_placement_errors_uses_the_general_three_point_pose(lib):
    py, c = pair(lib, {"dx[1]": 0.01})
    run(py, c, {0: {"rail[4]": 2e-5}, 100: {"rail[4]": 4e-5}}.get, steps=200)
    assert py.contacts().count(1) >= 3 and py.qd == [0.0, 0.0, 0.0]
    run(py, c, {0: {"rail[1]": 1e-5, "rail[2]": -1e-5}}.get, t0=200 * DT, steps=100)


def test_payload_dropped_moved_off_centre_and_lifted_off_mid_run(lib):
    py, c = pair(lib, {"z0": 6e-3})
    run(py, c, {0: volts(27.0), 100: {"m_load": 50.0}, 300: {"x_load": 0.3, "y_load": -0.2},
                500: {"m_load": 20.0}, 700: {"m_load": 0.0}, 750: {"m_load": 80.0,
                                                                   "x_load": -0.4}}.get,
        steps=900)


def test_payload_put_down_on_the_vehicle_at_rest(lib):
    py, c = pair(lib, None, {"m_load": 30.0, "x_load": 0.1, "y_load": 0.1})
    run(py, c, {5: {"m_load": 0.0}, 10: {"m_load": 500.0, "y_load": 0.3}}.get, steps=30)


def test_coil_faults_open_and_close_during_the_flight(lib):
    py, c = pair(lib, {"z0": 6e-3}, volts(26.0))
    run(py, c, {100: {"coil_fault[2]": 1.0}, 250: {"coil_fault[4]": 1.0},
                400: {"coil_fault[2]": 0.0, "coil_fault[4]": 0.0, "coil_fault[1]": 1.0}}.get,
        steps=600)


@pytest.mark.parametrize("b_sat", [params.B_SAT, 0.4])
def test_saturation_with_20_amperes_at_small_gaps(lib, b_sat):
    py, c = pair(lib, {"z0": 2e-3, "B_sat": b_sat}, volts(40.0))
    run(py, c, [None] * 300 + [volts(0.0)] + [None] * 200)
    assert max(py.currents()) > 0.0


SENSOR_CASES = [  # (parameters, dt, t0)
    ({"gap_sensor_noise": 1e-5, "sensor_seed": 0}, DT, 0.0),
    ({"gap_sensor_noise": 1e-5, "gap_sensor_T": 3e-5, "i_sensor_noise": 0.02,
      "sensor_seed": 7}, 1e-4, 0.0),
    ({"i_sensor_T": 1e-4, "sensor_Ts": 3e-5, "sensor_seed": 2**31 - 1}, 7e-5, 0.31),
    ({"gap_sensor_T": 2e-5, "i_sensor_noise": 0.05, "sensor_Ts": 1e-4, "sensor_seed": 3},
     DT, 1.25e-4),
    ({"gap_sensor_noise": 2e-6, "gap_sensor_T": 1e-4, "i_sensor_noise": 0.01,
      "i_sensor_T": 5e-5, "sensor_Ts": 2e-5, "sensor_seed": 12345}, 1.3e-4, 2.0),
]


@pytest.mark.parametrize("par, dt, t0", SENSOR_CASES)
def test_sensors_with_noise_and_lag_split_the_steps_at_their_samples(lib, par, dt, t0):
    py, c = pair(lib, {"z0": 7e-3, **par}, volts(25.0), t0=t0)
    run(py, c, {0: None, 40: volts([30.0, 20.0, 25.0, 27.0])}.get, dt=dt, t0=t0, steps=200)


def test_state_round_trip_replays_the_same_outputs(lib):
    par = {"gap_sensor_noise": 1e-5, "i_sensor_noise": 0.02, "sensor_seed": 5, "z0": 8e-3}
    py, c = pair(lib, par, volts(28.0))
    run(py, c, {0: None, 50: {"m_load": 40.0, "rail[3]": 1e-4}}.get, steps=100)
    state_py, state_c = py.get_state(), c.get_state()

    def onward(t0):
        out = []
        for k in range(150):
            set_inputs((py, c), volts(28.0 + 10.0 * math.sin(k / 10)))
            step_both(py, c, t0 + k * DT, DT)
            out.append(bits(c.outputs()))
        return out

    first = onward(100 * DT)
    py.set_state(state_py)
    c.set_state(state_c)
    assert bits(c.outputs()) == bits(py.outputs())
    assert onward(100 * DT) == first


def test_restart_at_another_time_after_a_run(lib):
    par = {"gap_sensor_noise": 1e-5, "sensor_seed": 9, "z0": 6e-3}
    py, c = pair(lib, par, volts(25.0))
    run(py, c, [None] * 50)
    set_inputs((py, c), {"m_load": 10.0, "rail[2]": 2e-4})
    py.reset()
    py.start(0.5)
    c.restart(0.5)
    assert bits(c.outputs()) == bits(py.outputs())
    run(py, c, [None] * 50, t0=0.5)


def test_inputs_already_set_at_the_restart(lib):
    """reset() takes up the rail, the payload and the faults as the inputs are then."""
    inputs = {"rail[4]": 2e-5, "rail[1]": -1e-5, "m_load": 20.0, "x_load": 0.2,
              "coil_fault[3]": 1.0, **volts(24.0)}
    py, c = pair(lib, {"dx[1]": 0.01}, inputs)
    run(py, c, [None] * 200)


def scenario(seed):
    """Parameters, a step size, a start time and per-step input changes of every kind,
    rails of millimetres included (which drive the stops into their limits)."""
    rnd = random.Random(seed)
    par = {}
    if rnd.random() < 0.3:
        par["z0"] = rnd.choice((5e-3, 8e-3, 1e-3))
    if rnd.random() < 0.3:
        par["h_max"] = rnd.choice((1e-3, 3e-5))
    if rnd.random() < 0.3:
        par.update({"x_cg": rnd.uniform(-0.05, 0.05), "y_cg": rnd.uniform(-0.05, 0.05)})
    if rnd.random() < 0.3:
        par.update({f"dx[{n}]": rnd.uniform(-0.02, 0.02) for n in range(1, 5)})
    if rnd.random() < 0.2:
        par.update({f"dk[{n}]": rnd.uniform(-0.1, 0.1) for n in range(1, 5)})
    if rnd.random() < 0.3:
        par.update({"gap_sensor_noise": 1e-5, "gap_sensor_T": rnd.choice((0.0, 3e-5)),
                    "i_sensor_noise": rnd.choice((0.0, 0.02)),
                    "sensor_Ts": rnd.choice((5e-5, 3e-5, 1e-4)), "sensor_seed": seed})
    dt = rnd.choice((DT, 1e-4, 2e-4, 3.3e-5, 1e-3))
    t0 = rnd.choice((0.0, 0.123, 1.7))
    changes = []
    for k in range(300):
        x, u = rnd.random(), {}
        if x < 0.1:
            u = volts([rnd.choice((0.0, 24.3, 30.0, 60.0, 150.0, rnd.uniform(-20.0, 100.0)))
                       for _ in range(4)])
        elif x < 0.13:
            u = {f"rail[{n}]": rnd.choice((0.0, 1e-4, -2e-3, 3e-4, -5e-3, 1e-9 * k))
                 for n in range(1, 5)}
        elif x < 0.15:
            u = {f"rail[{rnd.randint(1, 4)}]": rnd.uniform(-6e-3, 6e-3)}
        elif x < 0.17:
            u = {"m_load": rnd.choice((0.0, 50.0, 20.0)), "x_load": rnd.uniform(-0.4, 0.4),
                 "y_load": rnd.uniform(-0.3, 0.3)}
        elif x < 0.19:
            u = {f"coil_fault[{rnd.randint(1, 4)}]": float(rnd.randint(0, 1))}
        elif x < 0.22:
            u = {"F_ext": rnd.uniform(-2000, 2000), "T_alpha": rnd.uniform(-50, 50),
                 "T_beta": rnd.uniform(-50, 50)}
        changes.append(u)
    return par, dt, t0, changes


@pytest.mark.parametrize("seed", [
    1, 17, 18,  # 17: rails through every stop (once a TypeError); 18: rails beyond the twist
    *[pytest.param(s, marks=pytest.mark.slow) for s in range(100, 130)]])
def test_random_scenarios_agree_through_every_failure(lib, seed):
    """Both models fail at the same steps with the same texts (only ModelErrors), and go
    on alike (a failed step changes nothing)."""
    par, dt, t0, changes = scenario(seed)
    py, c = pair(lib, par, t0=t0)
    for k, u in enumerate(changes):
        set_inputs((py, c), u)
        try:
            py.step(t0 + k * dt, dt)
        except ModelError as exc:
            with pytest.raises(ModelError) as err:
                c.step(t0 + k * dt, dt)
            assert str(err.value) == str(exc)
        else:
            c.step(t0 + k * dt, dt)
        assert bits(c.outputs()) == bits(py.outputs()), f"step {k}"


# ------------------------------------------------------------------ the errors


def native_error(lib, parameters):
    with pytest.raises(ModelError) as err:
        NativeModel(PLANT, lib, parameters)
    return str(err.value)


@pytest.mark.parametrize("par", [
    {"gap_min": 0.011}, {"gap_min": 0.02, "gap_land": 0.015},
    {"z0": 0.02}, {"z0": 1e-3, "alpha0": 0.01}, {"beta0": -1e-3},
    {"y_cg": math.sqrt(12 / 200)}, {"x_cg": math.sqrt(25 / 200)},
])
def test_bad_parameters_fail_with_the_python_text(lib, par):
    with pytest.raises(ParameterError) as err:
        Plant(par)
    assert native_error(lib, par) == str(err.value)


def expect_same_failure(py, c, t, dt):
    """Both steps fail with the same text and change nothing."""
    before_py, before_c = py.get_state(), c.get_state()
    y = bits(c.outputs())
    assert step_both(py, c, t, dt) is not None
    assert py.get_state() == before_py and c.get_state() == before_c
    assert bits(c.outputs()) == y


@pytest.mark.parametrize("dt", [0.0, -DT, math.inf, math.nan, 6.0])
def test_bad_step_sizes_and_too_many_substeps(lib, dt):
    py, c = pair(lib)
    expect_same_failure(py, c, 0.0, dt)


def test_negative_and_singular_payloads_are_refused(lib):
    py, c = pair(lib)
    run(py, c, [volts(20.0)] * 10)
    for bad in ({"m_load": -5.0}, {"m_load": 1e300, "y_load": 1e10}):
        set_inputs((py, c), bad)
        expect_same_failure(py, c, 10 * DT, DT)
    set_inputs((py, c), {"m_load": 0.0, "y_load": 0.0})
    run(py, c, [None] * 10, t0=10 * DT)


def test_a_rail_up_to_the_twist_the_stops_allow_pushes_the_flying_body(lib):
    """A rail rising 19 mm under magnet 1 pushes it down onto its catcher, the opposite
    magnet up against its own; 21 mm is more twist than 2 (gap_land - gap_min): no pose
    fits, the step fails in both with the rails named and changes nothing."""
    py, c = pair(lib, {"z0": 5e-3})
    set_inputs((py, c), {"rail[1]": -0.019})
    run(py, c, [None] * 20)
    assert min(py.gaps()) >= P["gap_min"] - 1e-12
    set_inputs((py, c), {"rail[1]": -0.021})
    expect_same_failure(py, c, 20 * DT, DT)
    with pytest.raises(ModelError, match=r"no pose .* rail \[-0.021, 0.0, 0.0, 0.0\] m"):
        py.step(20 * DT, DT)
    set_inputs((py, c), {"rail[1]": 0.0})
    run(py, c, [None] * 5, t0=20 * DT)


@pytest.mark.parametrize("name, value, fails", [
    ("F_ext", 1e308, False),  # pressed onto the skids
    ("F_ext", -1e308, True), ("T_alpha", 1e308, True),  # through the catcher: a gap <= 0
    ("v[1]", 1e308, True),  # the flux overflows: a non-finite state
])
def test_huge_forces_and_voltages(lib, name, value, fails):
    py, c = pair(lib, {"z0": 5e-3})
    set_inputs((py, c), {name: value})
    errors = [step_both(py, c, k * DT, DT) for k in range(3)]
    assert (errors[0] is not None) is fails


def test_times_and_steps_beyond_an_integer_sample_count(lib):
    """An infinite substep count or sample index (math.ceil would raise OverflowError) is
    a ModelError with the same text in both, and changes nothing."""
    py, c = pair(lib, {"h_max": 1e-9})
    expect_same_failure(py, c, 0.0, 1e300)
    with pytest.raises(ModelError, match=r"^Plant: step size 1e\+300 s needs more than 50000 "):
        py.step(0.0, 1e300)
    for t0 in (1e305, math.inf, -math.inf, math.nan):
        state = py.get_state()
        with pytest.raises(ModelError) as err:
            py.start(t0)  # the sensors' sample index
        assert py.get_state() == state
        assert str(err.value).startswith(f"Plant: start time {t0!r} s is not on the sensors'")
        before = c.get_state()
        with pytest.raises(ModelError) as native:
            c.restart(t0)
        assert str(native.value) == str(err.value)
        assert c.get_state() == before


def test_a_restart_that_fails_fails_alike_and_changes_nothing(lib):
    py, c = pair(lib, {"z0": 1e-3})
    run(py, c, [volts(40.0)] + [None] * 20)
    set_inputs((py, c), {"rail[1]": 0.012, "rail[4]": 0.01})  # 22 mm of twist: no pose
    state = py.get_state()
    with pytest.raises(ModelError) as err:
        py.reset()
    assert py.get_state() == state
    assert "rail [0.012, 0.0, 0.0, 0.01] m" in str(err.value)
    before = c.get_state()
    with pytest.raises(ModelError) as native:
        c.restart(0.0)
    assert str(native.value) == str(err.value)
    assert c.get_state() == before
    assert bits(c.outputs()) == bits(py.outputs())


def test_resting_on_the_catcher_a_rail_at_the_restart_respects_every_stop(lib):
    """z0 on the catcher, the rail rising 2 mm under magnet 1: the catcher pushes magnet
    1 down without the opposite magnet going through its own (once a gap error)."""
    py, c = pair(lib, {"z0": 1e-3}, {"rail[1]": -2e-3})
    assert min(py.gaps()) >= P["gap_min"] - 1e-12
    run(py, c, [None] * 100)


def test_non_finite_inputs_are_refused_by_name(lib):
    py, c = pair(lib)
    set_inputs((py, c), {"T_beta": math.inf})
    expect_same_failure(py, c, 0.0, DT)


def test_outputs_at_a_zero_gap_fail_alike(lib):
    py, c = pair(lib, {"z0": 5e-3, "i_sensor_noise": 0.01})
    set_inputs((py, c), {"rail[1]": -5e-3})  # the outputs see the gap 0.0 exactly
    with pytest.raises(ModelError) as err:
        py.outputs()
    assert str(err.value) == ("Plant: gap[1] = 0.0 m leaves the current and force of magnet 1 "
                              "undefined (rail[1] = -0.005 m)")
    with pytest.raises(ModelError) as native:
        c.outputs()
    assert str(native.value) == str(err.value)
    state = py.get_state()
    with pytest.raises(ModelError, match=r"^Plant: gap\[1\] = 0.0 m leaves"):
        py.start(0.0)  # the current sensors' first sample
    assert py.get_state() == state


@pytest.mark.parametrize("rail", [-0.0099, -0.01, -0.011, -0.015, 0.015, 0.019, 0.02])
def test_rails_of_centimetres_at_rest_give_the_same_pose_in_both(lib, rail):
    """Once no three-stop pose was clear and the four-stop compliance singular (Python's
    TypeError): now both find the pose between the stops, bit for bit."""
    py, c = pair(lib)
    set_inputs((py, c), {"rail[1]": rail})
    run(py, c, [None] * 50)
    assert P["gap_min"] - 1e-12 <= min(py.gaps()) <= max(py.gaps()) <= P["gap_land"] + 1e-12


@pytest.mark.parametrize("rail", [0.021, -0.021])
def test_rails_beyond_the_twist_the_stops_allow_fail_in_both(lib, rail):
    py, c = pair(lib)
    set_inputs((py, c), {"rail[1]": rail})
    expect_same_failure(py, c, 0.0, DT)


@pytest.mark.parametrize("seed", range(6))
def test_millimetre_rail_jumps_in_flight_agree_and_respect_every_stop(lib, seed):
    rnd = random.Random(seed)
    par = {"z0": rnd.choice((5e-3, 1e-3, 8e-3))}
    if seed % 2:
        par.update({"x_cg": 0.04, "y_cg": -0.03, "dx[2]": 0.015, "dy[3]": -0.01})
    py, c = pair(lib, par, volts(rnd.choice((24.3, 30.0, 60.0))))
    for k in range(300):
        if rnd.random() < 0.1:
            set_inputs((py, c), {f"rail[{rnd.randint(1, 4)}]": rnd.uniform(-6e-3, 6e-3)})
        if step_both(py, c, k * DT, DT) is None:
            gaps = py.gaps()
            assert P["gap_min"] - 1e-12 <= min(gaps) <= max(gaps) <= P["gap_land"] + 1e-12


def test_a_rail_given_at_the_restart_gives_the_first_steps_rest_pose(lib):
    rail = {"rail[1]": 2e-4, "rail[3]": -1e-3}
    py, c = pair(lib, None, rail)
    run(py, c, [None] * 100)
    late_py, late_c = pair(lib)
    run(late_py, late_c, [rail] + [None] * 99)
    assert py.q == late_py.q and py.contacts() == late_py.contacts() == [1, 1, 0, 1]


def test_no_parameter_is_tunable(lib):
    c = NativeModel(PLANT, lib)
    assert all(v.variability == "fixed" for v in PLANT.parameters)
    with pytest.raises(ModelError, match=r"^Plant: M = 210.0 is a fixed parameter"):
        c.set_parameter("M", 210.0)


# ------------------------------------------------------------------ the generator


@pytest.mark.parametrize("seed", [0, 1, 6, 7, 2**31 - 2, 2**32 - 1, 2**32 + 5, 2**63 + 1])
def test_generator_is_cpythons_random_with_an_integer_seed(lib, seed):
    dll = ctypes.CDLL(str(lib))
    dll.pyrandom_gauss.restype = ctypes.c_double
    dll.pyrandom_random.restype = ctypes.c_double
    state = ctypes.create_string_buffer(8 * 1024)
    dll.pyrandom_seed(state, ctypes.c_uint64(seed))
    rng = random.Random(seed)
    gauss = [dll.pyrandom_gauss(state, ctypes.c_double(0.0), ctypes.c_double(1.0))
             for _ in range(1000)]
    assert [x.hex() for x in gauss] == [rng.gauss(0.0, 1.0).hex() for _ in range(1000)]
    assert [dll.pyrandom_random(state) for _ in range(100)] == [rng.random()
                                                               for _ in range(100)]
