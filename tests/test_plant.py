"""The plant as a plain model: force law, coils, mechanics, stops."""

import math

import numpy as np
import pytest

from maglev_cosim.errors import ModelError, ParameterError
from maglev_cosim.model import magnet, params
from maglev_cosim.model.plant import Plant

P = params.VEHICLE
DT = 5e-5


def run(plant, seconds, dt=DT, every=None):
    """Step `plant` with held inputs; returns the list of (q, qd) after each step."""
    out = []
    for k in range(round(seconds / dt)):
        plant.step(k * dt, dt)
        out.append((list(plant.q), list(plant.qd)))
    return out


def test_derived_constants_match_reference():
    assert magnet.force_constant(P) == pytest.approx(4.021e-4, rel=1e-3)
    assert magnet.inductance(P, 5e-3) == pytest.approx(0.181, rel=2e-3)
    assert magnet.inductance(P, 11e-3) == pytest.approx(0.093, rel=2e-3)
    assert magnet.equilibrium_current(P, 11e-3) == pytest.approx(12.15, rel=1e-3)


def test_equilibrium_current_at_5mm():
    plant = Plant({"z0": 5e-3})
    q = [5e-3, 0.0, 0.0]
    lo, hi = 1.0, 10.0  # bisection on the heave acceleration of the plant itself
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        if plant.accelerations(q, [mid] * 4)[0] > 0.0:  # still falling
            lo = mid
        else:
            hi = mid
    assert lo == pytest.approx(5.52, rel=1e-3)
    acc = plant.accelerations(q, [lo] * 4)
    assert abs(acc[1]) < 1e-12 and abs(acc[2]) < 1e-12


def test_coil_on_skids_follows_first_order_response():
    plant = Plant()
    volts = 10.0  # V / R = 5 A, below the 12.15 A that would lift the vehicle
    plant.u[0:4] = [volts] * 4
    tau = magnet.inductance(P, P["gap_land"]) / P["R"]
    worst = 0.0
    for k in range(4000):
        plant.step(k * DT, DT)
        expected = volts / P["R"] * (1.0 - math.exp(-(k + 1) * DT / tau))
        worst = max(worst, max(abs(i - expected) for i in plant.currents()))
        assert plant.q == [P["gap_land"], 0.0, 0.0]
    assert worst < 1e-6 * volts / P["R"]


def test_open_loop_poles_with_currents_held():
    plant = Plant({"z0": 5e-3})
    i0 = magnet.equilibrium_current(P, 5e-3)
    q0 = [5e-3, 0.0, 0.0]
    jac = np.zeros((6, 6))
    jac[0:3, 3:6] = np.eye(3)
    for c, h in enumerate((1e-7, 1e-5, 1e-5)):
        qp, qm = list(q0), list(q0)
        qp[c] += h
        qm[c] -= h
        ap, am = plant.accelerations(qp, [i0] * 4), plant.accelerations(qm, [i0] * 4)
        jac[3:6, c] = (np.array(ap) - np.array(am)) / (2 * h)
    unstable = sorted(e.real for e in np.linalg.eigvals(jac) if e.real > 1.0)
    assert unstable == pytest.approx(sorted([62.6, 89.5, 88.6]), rel=1e-2)


def test_released_at_5mm_without_current_falls_onto_skids_and_stays():
    plant = Plant({"z0": 5e-3})
    traj = run(plant, 0.3)
    gaps = np.array([[q[0] + s * P["b"] * q[1] + r * P["a"] * q[2]
                      for s, r in ((1, -1), (-1, -1), (1, 1), (-1, 1))] for q, _ in traj])
    assert gaps.max() <= P["gap_land"]  # no penetration, ever
    landed = np.argmax(gaps[:, 0] >= P["gap_land"])
    # free fall over 6 mm takes sqrt(2 * 6e-3 / g) = 35 ms
    assert landed * DT == pytest.approx(math.sqrt(2 * 6e-3 / P["g"]), abs=2 * DT)
    for q, qd in traj[landed:]:
        assert q == [P["gap_land"], 0.0, 0.0]
        assert qd == [0.0, 0.0, 0.0]
    assert plant.contacts() == [1, 1, 1, 1]


def test_vehicle_leaves_the_skids_only_when_the_magnets_carry_it():
    hold = magnet.equilibrium_current(P, P["gap_land"])  # 12.15 A
    for factor, lifts in ((0.995, False), (1.005, True)):
        plant = Plant()
        plant.set_currents([factor * hold] * 4)
        plant.u[0:4] = [P["R"] * factor * hold] * 4  # v = R i holds the current
        run(plant, 0.05)
        assert (plant.q[0] < P["gap_land"]) is lifts
        if not lifts:
            assert plant.q == [P["gap_land"], 0.0, 0.0]
            assert plant.contacts() == [1, 1, 1, 1]


def test_strong_current_lifts_onto_the_catcher_without_penetration():
    plant = Plant()
    plant.u[0:4] = [60.0] * 4  # 30 A steady state: far more than needed
    traj = run(plant, 0.4)
    zs = [q[0] for q, _ in traj]
    assert min(zs) >= P["gap_min"]
    assert zs[-1] == P["gap_min"]
    assert plant.contacts() == [-1, -1, -1, -1]
    assert traj[-1][1] == [0.0, 0.0, 0.0]


def test_one_sided_lift_rotates_about_the_skids():
    plant = Plant()
    hold = magnet.equilibrium_current(P, P["gap_land"])
    # magnets 1 and 3 (y = +b) pull hard, 2 and 4 are off: the +b side rises
    plant.set_currents([1.5 * hold, 0.0, 1.5 * hold, 0.0])
    plant.u[0:4] = [P["R"] * 1.5 * hold, 0.0, P["R"] * 1.5 * hold, 0.0]
    run(plant, 0.02)
    gaps = plant.gaps()
    assert gaps[1] == pytest.approx(P["gap_land"], abs=1e-12)
    assert gaps[3] == pytest.approx(P["gap_land"], abs=1e-12)
    assert gaps[0] < P["gap_land"] - 1e-4 and gaps[2] < P["gap_land"] - 1e-4
    assert plant.contacts()[1] == 1 and plant.contacts()[3] == 1
    assert plant.contacts()[0] == 0


def test_off_centre_gravity_and_placement_errors_couple_the_modes():
    q = [5e-3, 0.0, 0.0]
    i0 = magnet.equilibrium_current(P, 5e-3)
    off = Plant({"z0": 5e-3, "y_cg": 0.05}).accelerations(q, [i0] * 4)
    # the weight acting 5 cm off the x axis gives a roll moment M g y_cg
    mass = np.array([[P["M"], P["M"] * 0.05, 0], [P["M"] * 0.05, P["J_alpha"], 0],
                     [0, 0, P["J_beta"]]])
    assert mass @ np.array(off) == pytest.approx([0.0, P["M"] * P["g"] * 0.05, 0.0], abs=1e-9)
    weak = Plant({"z0": 5e-3, "dk[1]": -0.1}).accelerations(q, [i0] * 4)
    assert weak[0] > 0 and weak[1] != 0 and weak[2] != 0
    moved = Plant({"z0": 5e-3, "dx[3]": 0.02}).accelerations(q, [i0] * 4)
    assert moved[2] != 0.0


def test_rail_irregularity_adds_to_the_gap_and_force():
    plant = Plant({"z0": 5e-3})
    plant.set_currents([5.0] * 4)
    f0 = plant.forces()
    plant.u[7] = 1e-4
    assert plant.gaps()[0] == pytest.approx(5.1e-3, abs=1e-15)
    assert plant.gaps()[1] == 5e-3
    assert plant.outputs()[0] == plant.gaps()[0]
    assert plant.outputs()[8] == 5e-3
    f1 = plant.forces()
    assert f1[0] < f0[0] and f1[1:] == f0[1:]  # a larger gap pulls less


@pytest.mark.parametrize("name, value", [
    ("M", 0.0), ("M", -1.0), ("A", 0.0), ("R", -2.0), ("M", math.nan), ("J_alpha", math.inf),
    ("gap_min", 0.011), ("gap_min", 0.02), ("h_max", 0.0), ("z0", 0.02), ("dk[2]", -1.0),
])
def test_bad_parameters_are_refused_with_name_and_value(name, value):
    with pytest.raises(ParameterError) as err:
        Plant({name: value})
    assert "Plant" in str(err.value) and name in str(err.value)
    assert err.value.name == name and (err.value.value == value or math.isnan(value))


def test_unknown_parameter_is_refused():
    with pytest.raises(ParameterError, match="Plant: mass"):
        Plant({"mass": 200.0})


def test_bad_inputs_and_steps_are_refused():
    plant = Plant()
    with pytest.raises(ModelError, match=r"step size 0.0"):
        plant.step(0.0, 0.0)
    plant.u[2] = math.nan
    with pytest.raises(ModelError, match=r"v\[3\] = nan"):
        plant.step(0.0, DT)


def test_internal_step_makes_result_independent_of_communication_step():
    """Held inputs: the plant's own integration does not depend on how a master cuts time."""
    a, b = Plant({"z0": 8e-3}), Plant({"z0": 8e-3})
    for p in (a, b):
        p.u[0:4] = [40.0, 30.0, 35.0, 25.0]
    for k in range(40):
        a.step(k * 5e-5, 5e-5)
    b.step(0.0, 2e-3)
    assert b.q == pytest.approx(a.q, abs=1e-12)
    assert b.currents() == pytest.approx(a.currents(), abs=1e-9)


def test_state_round_trip():
    plant = Plant({"z0": 8e-3})
    plant.u[0:4] = [40.0] * 4
    run(plant, 0.01)
    state = plant.get_state()
    run(plant, 0.01)
    after = (list(plant.q), list(plant.lam))
    plant.set_state(state)
    run(plant, 0.01)
    assert (list(plant.q), list(plant.lam)) == after


def test_large_internal_step_still_locates_the_catcher_impact():
    plant = Plant({"h_max": 1e-3})
    plant.u[0:4] = [150.0] * 4
    for k in range(100):
        plant.step(k * 1e-3, 1e-3)
        assert min(plant.gaps()) >= P["gap_min"]
    assert plant.q == [P["gap_min"], 0.0, 0.0] and plant.contacts() == [-1] * 4


def test_unbounded_step_counts_and_start_times_are_model_errors():
    """math.ceil of an infinite ratio raised OverflowError (NaN: ValueError) through
    step and start; now a ModelError that changes nothing."""
    plant = Plant({"h_max": 1e-9})
    before = plant.get_state()
    with pytest.raises(ModelError, match=r"^Plant: step size 1e\+300 s needs more than 50000 "
                                         r"internal steps of at most h_max = 1e-09 s$"):
        plant.step(0.0, 1e300)
    for t0 in (math.inf, -math.inf, math.nan, 1e305):
        with pytest.raises(ModelError, match=r"^Plant: start time .* s is not on the sensors' "
                                             r"sample grid \(t0 / sensor_Ts = "):
            plant.start(t0)
        assert plant.get_state() == before


def test_outputs_at_a_gap_of_zero_are_a_model_error():
    """A rail set onto a magnet after the step (the next step would push it back):
    once a ZeroDivisionError from the coil law."""
    plant = Plant({"z0": 5e-3})
    plant.u[7] = -5e-3  # rail[1]: the gap of magnet 1 is 0.0 exactly
    with pytest.raises(ModelError, match=r"^Plant: gap\[1\] = 0.0 m leaves the current and "
                                         r"force of magnet 1 undefined \(rail\[1\] = -0.005 m\)"):
        plant.outputs()
    plant.step(0.0, DT)  # the catcher pushes magnet 1 back to gap_min, then it falls
    assert P["gap_min"] <= plant.gaps()[0] < P["gap_min"] + 1e-7
    assert len(plant.outputs()) > 0
