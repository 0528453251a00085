"""The Controller's native twin (src/maglev_cosim/model/controller.c) against the Python
Controller, bit for bit: both are stepped with the same inputs (from a closed loop with
the Python Plant and CurrentLoop, recorded, or random) and every output but the
wrapper's `steps` must have the same bits after every call; errors must carry the same
text and leave both models as they were."""

from __future__ import annotations

import math
import random
import struct

import pytest

from maglev_cosim.ems.system import CONNECTIONS, INTERFACES
from maglev_cosim.errors import ModelError
from maglev_cosim.model.controller import (
    FAULT_HOLD,
    FAULT_LANDING,
    LANDING,
    LEVITATING,
    LIFTING,
    PARKED,
    Controller,
    modes_to_gaps,
)
from maglev_cosim.model.controller_interface import CONTROLLER
from maglev_cosim.model.current_loop import CurrentLoop
from maglev_cosim.model.plant import Plant
from tests.native_models import NativeModel, compile_model

TS = CONTROLLER["Ts"].start
H = INTERFACES["Plant"].default_step  # the plant's and the current loop's step
EVERY = round(TS / H)  # plant steps per controller step
INPUTS = [v.name for v in CONTROLLER.inputs]
TUNABLE = [v for v in CONTROLLER.parameters if v.variability == "tunable"]
# a faster prefilter and landing keep the closed loops short
FAST = {"w_ref": 30.0, "v_land": 0.1}


@pytest.fixture(scope="module")
def lib():
    return compile_model(CONTROLLER, ["controller.c"])


def bits(y: list[float]) -> bytes:
    return struct.pack(f"{len(y)}d", *y)


class Twin:
    """The Python Controller and its C twin with one input list (`u`, the Python model's):
    every call goes to both, and their outputs (or error texts) must agree."""

    def __init__(self, lib, parameters: dict[str, float] | None = None) -> None:
        self.py = Controller(parameters)
        self.c = NativeModel(CONTROLLER, lib, parameters)
        self.u = self.py.u
        self.log: list[tuple[float, float, list[float]]] = []  # (t, dt, u) of each step
        self.modes: set[int] = set()
        self.check()

    def check(self) -> list[float]:
        a = list(self.py.outputs())
        self.c.u = list(self.u)
        b = self.c.outputs()
        assert bits(a[:-1]) == bits(b[:-1]), (self.py.k, a, b)
        self.modes.add(self.py.mode)
        return a

    def _both(self, call_py, call_c) -> None:
        self.c.u = list(self.u)
        try:
            call_py()
        except Exception as exc:
            with pytest.raises(ModelError) as got:
                call_c()
            assert str(got.value) == str(exc)
            raise
        call_c()
        self.check()

    def restart(self, t0: float = 0.0) -> None:
        def py():
            self.py.reset()
            self.py.start(t0)

        self._both(py, lambda: self.c.restart(t0))

    def step(self, t: float, dt: float) -> None:
        self.log.append((t, dt, list(self.u)))
        self._both(lambda: self.py.step(t, dt), lambda: self.c.step(t, dt))

    def set_parameter(self, name: str, value: float) -> None:
        self._both(lambda: self.py.set_parameter(name, value),
                   lambda: self.c.set_parameter(name, value))

    def get_state(self) -> tuple:
        return self.py.get_state(), self.c.get_state()

    def set_state(self, state: tuple) -> None:
        self.py.set_state(state[0])
        self.c.set_state(state[1])
        self.check()

    def outputs(self) -> list[float]:
        return self.check()


def closed_loop(twin: Twin, stop: float, events=(), t0: float = 0.0,
                plant: dict[str, float] | None = None) -> Twin:
    """The twin closing the loop around the Python Plant and CurrentLoop (the plain closed
    loop's schedule: the controller every EVERY plant steps). `events`: (time,
    "Block.name", value), an input, or a Controller parameter set during the run."""
    blocks = {"Plant": Plant(plant), "Controller": twin, "CurrentLoop": CurrentLoop()}
    slot = {n: {v.name: k for k, v in enumerate(INTERFACES[n].inputs)} for n in blocks}
    oslot = {n: {v.name: k for k, v in enumerate(INTERFACES[n].outputs)} for n in blocks}
    wires = [(dst, slot[dst][di], src, oslot[src][so]) for src, so, dst, di in CONNECTIONS]
    for dst, k, src, j in wires:
        blocks[dst].u[k] = blocks[src].outputs()[j]
    blocks["Plant"].reset()
    blocks["Plant"].start(t0)
    blocks["CurrentLoop"].reset()
    blocks["CurrentLoop"].start(t0)
    twin.restart(t0)
    pending = sorted(events, key=lambda e: e[0])
    pub = {n: list(b.outputs()) for n, b in blocks.items()}  # as published at its step end
    for tick in range(round(stop / H)):
        t = t0 + tick * H
        while pending and pending[0][0] <= tick * H + 1e-12:
            _, target, value = pending.pop(0)
            name, var = target.split(".", 1)
            if var in slot[name]:
                blocks[name].u[slot[name][var]] = float(value)
            else:
                twin.set_parameter(var, value)
        due = ["Plant", "CurrentLoop"] + (["Controller"] if tick % EVERY == 0 else [])
        for n in due:
            pub[n] = list(blocks[n].outputs())
        for dst, k, src, j in wires:
            if dst in due:
                blocks[dst].u[k] = pub[src][j]
        for n in due:
            blocks[n].step(t, (EVERY if n == "Controller" else 1) * H)
    return twin


PAYLOAD = [(0.0, "Plant.m_load", 40.0), (0.0, "Plant.x_load", -0.45),
           (0.0, "Plant.y_load", -0.15)]


@pytest.fixture(scope="module")
def paper_land(lib):
    """Paper structure: lift from 11 mm, gains changed on the way, land, park, lift again."""
    twin = Twin(lib, {"w_ref": 30.0})
    return closed_loop(twin, 0.62, [
        (0.10, "Controller.Kp_z", CONTROLLER["Kp_z"].start * 1.15),
        (0.12, "Controller.Ki_alpha", CONTROLLER["Ki_alpha"].start * 0.8),
        (0.14, "Controller.I_bias", CONTROLLER["I_bias"].start * 1.02),
        (0.20, "Controller.v_land", 0.1),
        (0.30, "Controller.land", 1), (0.56, "Controller.land", 0)])


@pytest.fixture(scope="module")
def two_dof_hold(lib):
    """Two degrees of freedom, off-centre payload, coil 4 opens: three magnets hold."""
    return closed_loop(Twin(lib, {"structure": 1, **FAST}), 0.42,
                       PAYLOAD + [(0.3, "Plant.coil_fault[4]", 1)])


@pytest.fixture(scope="module")
def two_dof_fault_landing(lib):
    """Two degrees of freedom, centred, coil 2 opens: the supervisor lands; then it
    stays parked (a dead coil keeps it there) although z_cmd asks to lift."""
    return closed_loop(Twin(lib, {"structure": 1, **FAST}), 0.36,
                       [(0.25, "Plant.coil_fault[2]", 1),
                        (0.32, "Controller.fault_ratio", 0.5)])


def test_paper_lift_land_and_lift_again_bit_for_bit(paper_land):
    assert {PARKED, LIFTING, LEVITATING, LANDING} <= paper_land.modes
    assert paper_land.py.mode == LIFTING  # lifting again after the parked phase


def test_two_dof_three_magnet_hold_bit_for_bit(two_dof_hold):
    assert {LIFTING, LEVITATING, FAULT_HOLD} <= two_dof_hold.modes
    assert two_dof_hold.py._dead == [False, False, False, True]


def test_two_dof_fault_landing_bit_for_bit(two_dof_fault_landing):
    assert {LIFTING, LEVITATING, FAULT_LANDING, PARKED} <= two_dof_fault_landing.modes
    assert two_dof_fault_landing.py.mode == PARKED


@pytest.mark.parametrize("structure", [0, 1])
def test_control_law_alone_from_a_start_time_off_the_grid(lib, structure):
    twin = Twin(lib, {"structure": structure, "supervisor": 0, **FAST})
    closed_loop(twin, 0.2, [(0.1, "Controller.Kd_beta", 20.0)], t0=0.0123)
    assert twin.py.k == math.ceil(0.2123 / TS - 1e-6)
    assert twin.modes == {PARKED}  # no supervisor: mode stays 0


@pytest.mark.slow
def test_fault_while_lifting_and_while_landing_bit_for_bit(lib):
    twin = Twin(lib, FAST)
    closed_loop(twin, 0.25, [(0.05, "Plant.coil_fault[1]", 1)])
    assert {LIFTING, FAULT_LANDING, PARKED} <= twin.modes
    twin = Twin(lib, {"structure": 1, **FAST})
    closed_loop(twin, 0.5, PAYLOAD + [(0.25, "Controller.land", 1),
                                      (0.28, "Plant.coil_fault[3]", 1)])
    assert {LANDING} <= twin.modes and any(twin.py._dead)


def replay(twin: Twin, log, dts, events=None) -> None:
    """Step `twin` with the steps `dts` (cycled) through the inputs of a recorded run
    (the inputs recorded for the sample the step's start lies in)."""
    t0, t_stop = log[0][0], log[-1][0] + log[-1][1]
    t, k = t0, 0
    events = dict(events or {})
    while t < t_stop - 1e-12:
        j = min(len(log) - 1, max(0, int((t - t0) / TS + 1e-9)))
        twin.u[:] = log[j][2]
        if k in events:
            twin.set_parameter(*events[k])
        dt = dts[k % len(dts)]
        twin.step(t, dt)
        t, k = t + dt, k + 1


@pytest.mark.parametrize("dts", [[TS / 4], [TS / 3], [3 * TS], [2.5 * TS],
                                 [TS / 2, 1.7 * TS, 0.3 * TS, 4 * TS, TS]],
                         ids=["quarter", "third", "3Ts", "2.5Ts", "mixed"])
def test_other_step_sizes_bit_for_bit(lib, two_dof_hold, dts):
    twin = Twin(lib, {"structure": 1, **FAST})
    twin.u[:] = two_dof_hold.log[0][2]
    twin.restart()
    replay(twin, two_dof_hold.log[::3], dts)  # every third sample: a shorter run
    assert FAULT_HOLD in twin.modes


def test_every_tunable_parameter_changed_mid_run(lib, paper_land):
    rnd = random.Random(7)
    events = {}
    for n, v in enumerate(TUNABLE):
        hi = v.max if v.max is not None else v.start * 1.5 + 1e-3
        events[40 + 37 * n] = (v.name, rnd.uniform(max(v.start * 0.7, 1e-4), hi))
    twin = Twin(lib, {"w_ref": 30.0})
    twin.u[:] = paper_land.log[0][2]
    twin.restart()
    replay(twin, paper_land.log, [TS], events)
    assert twin.py.p["hold_margin"] != CONTROLLER["hold_margin"].start


def test_state_round_trip(lib, two_dof_hold):
    log = two_dof_hold.log
    twin = Twin(lib, {"structure": 1, **FAST})
    twin.u[:] = log[0][2]
    twin.restart()
    cut = next(j for j, (t, _, _) in enumerate(log) if t >= 0.3)  # at the fault
    replay(twin, log[:cut], [TS / 2, TS, 1.5 * TS])
    t = log[cut][0]
    twin.u[:] = log[cut][2]
    twin.step(t, TS / 2)  # leaves a sample pending
    assert twin.py._pending
    state = twin.get_state()

    def finish(tw: Twin) -> list[float]:
        tw.u[:] = log[cut][2]
        tw.step(t + TS / 2, TS / 2)
        replay(tw, log[cut + 1:cut + 150], [TS])
        return tw.check()

    other = Twin(lib, {"structure": 1, **FAST})
    other.set_state(state)
    first = finish(other)
    twin.set_state(state)
    assert bits(finish(twin)) == bits(first)
    assert FAULT_HOLD in twin.modes


def test_random_inputs_and_steps_bit_for_bit(lib):
    """Random regimes (on the skids, levitating, tilted, far from the command so that the
    loops saturate), coil currents that follow the references or stay low, landing
    requests, random step sizes and restarts."""
    rnd = random.Random(11)
    a, b = CONTROLLER["a_model"].start, CONTROLLER["b_model"].start
    for structure, supervisor, ts in ((0, 1, TS), (1, 1, 1.7e-4), (1, 0, TS)):
        # (other numbers than the defaults, lest a wrong order round alike by chance)
        twin = Twin(lib, {"structure": structure, "supervisor": supervisor, "Ts": ts,
                          "fault_time": 0.001, "w_ref": 13.7, "fault_ramp": 0.037})
        t = 0.0
        for k in range(4000):
            if k % 600 == 599:
                twin.restart(t)
            if k % 40 == 0:  # a new regime
                regime = rnd.choice(["skids", "resting", "levitating", "tilted", "far"])
                z_cmd = rnd.choice([5e-3, 12e-3])
                tilt = 1e-4
                if regime == "skids":
                    z = rnd.uniform(10.9e-3, 11.2e-3)
                elif regime == "resting":  # commanded to stay: the lift-off feedforward
                    z = z_cmd = rnd.uniform(10.95e-3, 11e-3)
                elif regime == "levitating":
                    z, z_cmd = rnd.uniform(4.9e-3, 5.1e-3), 5e-3
                elif regime == "tilted":
                    z, tilt = rnd.uniform(3e-3, 8e-3), 1e-2
                else:  # the loops saturate
                    z, z_cmd = 11e-3, 2e-3
                land = float(rnd.random() < 0.2)
                follow = [rnd.choice([1.0, 1.0, 1.0, 0.05]) for _ in range(4)]
            q = (z + rnd.uniform(-5e-5, 5e-5), rnd.uniform(-tilt, tilt),
                 rnd.uniform(-tilt, tilt))
            refs = twin.check()[:4]
            twin.u[:] = (modes_to_gaps(*q, a, b)
                         + [z_cmd, rnd.uniform(-1e-3, 1e-3), rnd.uniform(-1e-3, 1e-3)]
                         + [r * f for r, f in zip(refs, follow, strict=True)] + [land])
            dt = rnd.choice([ts, ts, ts / 2, 2 * ts, 0.37 * ts])
            twin.step(t, dt)
            t += dt
        if supervisor:
            assert {PARKED, LIFTING, LEVITATING, LANDING, FAULT_LANDING} <= twin.modes


def fresh(lib, **kw) -> Twin:
    twin = Twin(lib, {**FAST, **kw})
    twin.u[:] = [5e-3] * 4 + [5e-3, 0.0, 0.0] + [5.0] * 4 + [0.0]
    twin.restart()
    for k in range(20):
        twin.step(k * TS, TS)
    return twin


def refused(twin: Twin, t: float, dt: float) -> str:
    before = twin.get_state()
    with pytest.raises(ModelError) as exc:
        twin.step(t, dt)
    twin.log.pop()
    after = twin.get_state()
    assert after[0] == before[0] and after[1] == before[1]  # nothing changed
    return str(exc.value)


@pytest.mark.parametrize("name", INPUTS)
@pytest.mark.parametrize("bad", [math.inf, -math.inf, math.nan])
def test_non_finite_input_is_refused_alike(lib, name, bad):
    twin = fresh(lib)
    k = INPUTS.index(name)
    twin.u[k] = bad
    assert refused(twin, 20 * TS, TS) == f"Controller: input {name} = {bad!r} is not finite"
    twin.u[k] = 5e-3
    twin.step(20 * TS, TS)  # and it goes on as if nothing had happened


@pytest.mark.parametrize("dt", [0.0, -0.0, -1e-4, math.nan, math.inf, -math.inf])
def test_bad_step_size_is_refused_alike(lib, dt):
    twin = fresh(lib)
    assert refused(twin, 20 * TS, dt) == (f"Controller: step size {dt!r} s must be positive "
                                          "and finite")


def test_too_many_samples_are_refused_alike(lib):
    twin = fresh(lib)
    msg = refused(twin, 20 * TS, 50_001 * TS)
    assert "holds more than 50000 samples of Ts = 0.0002 s" in msg
    twin.restart(3.0)  # from a start time the limit counts from its first sample
    refused(twin, 3.0, 50_000.5 * TS)
    twin.step(3.0, 2 * TS)


def test_non_finite_outputs_roll_the_step_back_alike(lib):
    for structure in (0, 1):
        twin = fresh(lib, structure=structure)
        good = list(twin.u)
        twin.u[0:4] = [1e308] * 4  # finite gaps whose mean overflows
        msg = refused(twin, 20 * TS, 3 * TS)
        assert msg.startswith("Controller: output z_est = inf is not finite at sample 20 "
                              "(inputs {'gap[1]': 1e+308, 'gap[2]': 1e+308")
        twin.u[:] = good
        for k in range(20, 30):
            twin.step(k * TS, TS)
    twin = Twin(lib, {"supervisor": 0})
    twin.u[0:4] = [1e308] * 4
    refused(twin, 0.0, TS)


def test_division_by_zero_is_reported(lib):
    """Python raises ZeroDivisionError (no ModelError, so the wrapper reports an internal
    error and the FMU fails); the C twin says the same and keeps its state."""
    twin = fresh(lib)
    twin.u[0] = 0.0  # a zero gap: the supervisor's force estimate divides by gap**2
    with pytest.raises(ZeroDivisionError):
        twin.py.step(20 * TS, TS)
    twin.c.u = list(twin.u)
    before = twin.c.get_state()
    with pytest.raises(ModelError, match=r"^Controller: internal error: ZeroDivisionError"
                                          r"\('float division by zero'\)$"):
        twin.c.step(20 * TS, TS)
    assert twin.c.get_state() == before


def test_two_instances_are_independent(lib):
    a, b = fresh(lib), fresh(lib, structure=1)
    a.u[0] = 6e-3
    for k in range(20, 40):
        a.step(k * TS, TS)
        b.step(k * TS, TS)
