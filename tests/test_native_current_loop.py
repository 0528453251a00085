"""The CurrentLoop's native twin (model/current_loop.c over model/sampling.h) against the
Python CurrentLoop, bit for bit, without the FMI layer; and sampling.h's rule on its own,
through a small probe block that also has state and can produce non-finite outputs."""

import math
import random

import pytest

from maglev_cosim.errors import ModelError
from maglev_cosim.model.current_loop import CurrentLoop
from maglev_cosim.model.current_loop_interface import CURRENT_LOOP
from maglev_cosim.model.declaration import INPUT, OUTPUT, BlockInterface, Variable, param
from maglev_cosim.model.sampling import MAX_SAMPLES, SampledBlock
from tests.native_models import NativeModel, compile_model, step_both

TS = CURRENT_LOOP["Ts"].start


@pytest.fixture(scope="module")
def lib():
    return compile_model(CURRENT_LOOP, ["current_loop.c"])


def bits(y):
    return [float(x).hex() for x in y]


def pair(lib, params=None, t0=0.0):
    py, c = CurrentLoop(params), NativeModel(CURRENT_LOOP, lib, params)
    py.reset()
    py.start(t0)
    c.restart(t0)
    return py, c


def random_dt(rnd, ts):
    kind = rnd.random()
    if kind < 0.3:
        return ts
    if kind < 0.5:
        return ts / rnd.choice((2, 3, 4, 7, 10))  # integer fractions
    if kind < 0.7:
        return ts * rnd.choice((2, 3, 5, 11))  # multiples
    return ts * rnd.uniform(0.01, 6.0)  # anything


def set_inputs(models, rnd, itf=CURRENT_LOOP):
    for k, v in enumerate(itf.inputs):
        x = rnd.uniform(-5.0, 30.0) if v.unit == "A" else rnd.uniform(-3.0, 3.0)
        for m in models:
            m.u[k] = x


@pytest.mark.parametrize("seed", range(6))
def test_random_inputs_steps_start_times_and_tuning_agree_bit_for_bit(lib, seed):
    rnd = random.Random(seed)
    t0 = rnd.choice((0.0, 0.0123, 1.0, 7 * TS, 2.5 * TS, -0.001))
    py, c = pair(lib, t0=t0)
    assert bits(c.outputs()) == bits(py.outputs())
    t, stop = t0, t0 + 400 * TS
    while t < stop:
        set_inputs((py, c), rnd)
        dt = min(random_dt(rnd, TS), stop - t)  # the stop time shortens the last step
        if dt <= 0.0:
            break
        if rnd.random() < 0.05:
            name = rnd.choice(("Kp", "V_max", "I_max"))
            value = CURRENT_LOOP[name].start * rnd.uniform(0.2, 3.0)
            py.set_parameter(name, value)
            c.set_parameter(name, value)
        assert step_both(py, c, t, dt) is None
        t += dt
        assert bits(c.outputs()) == bits(py.outputs()), (t, dt)


def test_clamps_and_edges_agree(lib):
    py, c = pair(lib, {"Kp": 1e300})
    cases = [[0.0] * 8, [-1.0, 25.0, 20.0, 19.999] + [0.0, 30.0, -30.0, 20.0],
             [1e-300, 5e-324, -0.0, 0.0] + [-0.0, 0.0, 5e-324, -5e-324]]
    t = 0.0
    for u in cases:
        for m in (py, c):
            m.u[:] = u
        step_both(py, c, t, TS)
        t += TS
        step_both(py, c, t, TS)
        t += TS
        assert bits(c.outputs()) == bits(py.outputs())


def test_state_get_and_set_reproduce_the_run(lib):
    rnd = random.Random(3)
    py, c = pair(lib)
    t = 0.0
    for _ in range(25):
        set_inputs((py, c), rnd)
        dt = TS * 0.37  # mid-sample: a pending output is part of the state
        step_both(py, c, t, dt)
        t += dt
    sp, sc, t_saved = py.get_state(), c.get_state(), t
    rows = []
    for _ in range(30):
        set_inputs((py, c), rnd)
        step_both(py, c, t, TS * 0.8)
        t += TS * 0.8
        rows.append((bits(py.outputs()), bits(c.outputs())))
    py.set_state(sp)
    c.set_state(sc)
    rnd = random.Random(3)
    for _ in range(25):
        set_inputs((), rnd)
    t = t_saved
    for want_py, want_c in rows:
        set_inputs((py, c), rnd)
        step_both(py, c, t, TS * 0.8)
        t += TS * 0.8
        assert (bits(py.outputs()), bits(c.outputs())) == (want_py, want_c)
        assert want_py == want_c


@pytest.mark.parametrize("dt, match", [
    (0.0, "step size 0.0 s must be positive and finite"),
    (-TS, "step size -5e-05 s must be positive and finite"),
    (math.nan, "step size nan s must be positive and finite"),
    (math.inf, "step size inf s must be positive and finite"),
    (1e6, f"step size 1000000.0 s holds more than {MAX_SAMPLES} samples of Ts = 5e-05 s"),
    ((MAX_SAMPLES + 1) * TS, "holds more than"),
])
def test_bad_steps_fail_alike_and_change_nothing(lib, dt, match):
    py, c = pair(lib)
    for m in (py, c):
        m.u[:] = [5.0] * 4 + [1.0] * 4
    step_both(py, c, 0.0, TS * 1.5)
    before = c.get_state()
    assert match in step_both(py, c, TS * 1.5, dt)
    assert c.get_state() == before
    assert step_both(py, c, TS * 1.5, TS) is None
    assert bits(c.outputs()) == bits(py.outputs())


def test_max_samples_boundary_agrees(lib):
    for n in (MAX_SAMPLES - 1, MAX_SAMPLES, MAX_SAMPLES + 1):
        py, c = pair(lib)
        for m in (py, c):
            m.u[:] = [5.0] * 4 + [1.0] * 4
        step_both(py, c, 0.0, n * TS)
        assert bits(c.outputs()) == bits(py.outputs())


@pytest.mark.parametrize("k, value", [(0, math.nan), (5, math.inf), (7, -math.inf)])
def test_non_finite_input_fails_alike(lib, k, value):
    py, c = pair(lib)
    for m in (py, c):
        m.u[k] = value
    name = CURRENT_LOOP.inputs[k].name
    assert step_both(py, c, 0.0, TS) == f"CurrentLoop: input {name} = {value!r} is not finite"


# ------------------------------------------------ sampling.h through a probe block
PROBE = BlockInterface(
    name="Probe",
    description="sampling.h test block",
    default_step=1e-3,
    variables=(
        param("Ts", "s", "Sample period", start=1e-3, min=0.0, min_exclusive=True),
        param("gain", "", "Output gain", "tunable", start=2.0),
        Variable("a", INPUT, "continuous", "", "first input"),
        Variable("b", INPUT, "continuous", "", "second input"),
        Variable("sum", OUTPUT, "discrete", "", "gain * running sum of a"),
        Variable("steps", OUTPUT, "discrete", "", "doStep calls", type="Integer"),
        Variable("y", OUTPUT, "discrete", "", "a * b * gain"),
    ),
)

PROBE_C = r"""
#include "model.h"
#include "sampling.h"
struct Model { double p[N_PARAMETERS]; double acc; SampledState s; };
const size_t MODEL_SIZE = sizeof(Model);
static int compute(Model *m, const double u[], double y[], char *why, size_t n) {
    if (u[U_a] == 13.0) return sampled_fail(why, n, "Probe: a = 13.0 is unlucky");
    m->acc = m->acc + u[U_a];
    y[Y_y] = u[U_a] * u[U_b] * m->p[P_gain];
    y[Y_sum] = m->acc * m->p[P_gain];
    return 0;
}
static void reset(Model *m, const double u[]) {
    sampled_reset(&m->s);
    m->s.y[Y_y] = u[U_a];
    m->acc = 0.0;
}
int model_init(Model *m, const double p[], const double u[], char *why, size_t n) {
    (void)why; (void)n;
    for (int j = 0; j < N_PARAMETERS; ++j) m->p[j] = p[j];
    reset(m, u);
    return 0;
}
int model_restart(Model *m, const double u[], double t0, char *why, size_t n) {
    reset(m, u);
    return sampled_start(&m->s, m->p[P_Ts], t0, why, n);
}
int model_outputs(Model *m, const double u[], double y[], char *why, size_t n) {
    (void)u; (void)why; (void)n;
    sampled_outputs(&m->s, y);
    return 0;
}
int model_step(Model *m, const double u[], double t, double dt, char *why, size_t n) {
    Model before;
    return sampled_step(m, &before, &m->s, m->p[P_Ts], u, t, dt, compute, why, n);
}
int model_set_parameter(Model *m, int k, double v, char *why, size_t n) {
    (void)why; (void)n;
    m->p[k] = v;
    return 0;
}
"""


class Probe(SampledBlock):
    interface = PROBE
    computes = ("sum", "y")

    def reset_state(self):
        self.acc = 0.0

    def initial_outputs(self):
        return [0.0, self.u[0]]

    def compute(self):
        a, b = self.u
        if a == 13.0:
            raise ModelError("Probe: a = 13.0 is unlucky")
        self.acc = self.acc + a
        return [self.acc * self.p["gain"], a * b * self.p["gain"]]

    def dynamic_state(self):
        return (self.acc,)

    def set_dynamic_state(self, state):
        (self.acc,) = state


@pytest.fixture(scope="module")
def probe_lib(tmp_path_factory):
    src = tmp_path_factory.mktemp("probe") / "probe.c"
    src.write_text(PROBE_C)
    return compile_model(PROBE, [str(src)])


def probe_pair(probe_lib, t0=0.0, u=(0.5, 0.25)):
    py, c = Probe(), NativeModel(PROBE, probe_lib)
    for m in (py, c):
        m.u[:] = list(u)
    py.reset()
    py.start(t0)
    c.restart(t0)
    return py, c


@pytest.mark.parametrize("seed", range(4))
def test_sampling_rule_with_state_agrees_on_random_steps(probe_lib, seed):
    rnd = random.Random(100 + seed)
    t0 = rnd.choice((0.0, 0.0105, 3e-3, 2.9999999e-3))
    py, c = probe_pair(probe_lib, t0)
    assert bits(c.outputs()) == bits(py.outputs())
    t = t0
    for _ in range(300):
        set_inputs((py, c), rnd, PROBE)
        dt = random_dt(rnd, 1e-3)
        assert step_both(py, c, t, dt) is None
        # a master's time may wander off the sample grid by rounding
        t += dt
        assert bits(c.outputs()) == bits(py.outputs())
        assert len(py._pending) <= 1  # the bound sampling.h relies on


def test_steps_that_go_back_or_stand_still_agree(probe_lib):
    """The model itself does not check the communication point (the wrapper does)."""
    py, c = probe_pair(probe_lib)
    rnd = random.Random(5)
    for t, dt in [(0.0, 2.5e-3), (0.0, 1e-4), (1e-3, 1e-4), (2.5e-3, 0.7e-3), (0.0, 5e-3),
                  (1e-2, 3.3e-3), (1e-2, 1e-9)]:
        set_inputs((py, c), rnd, PROBE)
        assert step_both(py, c, t, dt) is None
        assert bits(c.outputs()) == bits(py.outputs())
        assert len(py._pending) <= 1


def test_non_finite_output_fails_alike_and_changes_nothing(probe_lib):
    py, c = probe_pair(probe_lib)
    step_both(py, c, 0.0, 2.5e-3)
    state_py, state_c = py.get_state(), c.get_state()
    for m in (py, c):
        m.u[:] = [1e200, 1e200]
    msg = step_both(py, c, 2.5e-3, 3e-3)
    assert msg == ("Probe: output y = inf is not finite at sample 3 (inputs {'a': 1e+200, "
                   "'b': 1e+200})")
    assert py.get_state() == state_py and c.get_state() == state_c
    for m in (py, c):
        m.u[:] = [1.0, 2.0]
    step_both(py, c, 2.5e-3, 3e-3)
    assert bits(c.outputs()) == bits(py.outputs())


def test_failing_compute_rolls_the_whole_step_back(probe_lib):
    py, c = probe_pair(probe_lib)
    step_both(py, c, 0.0, 1.5e-3)
    before = c.get_state()
    for m in (py, c):
        m.u[:] = [13.0, 1.0]
    assert step_both(py, c, 1.5e-3, 4e-3) == "Probe: a = 13.0 is unlucky"
    assert c.get_state() == before  # (Python keeps what the samples before it did)


def test_start_time_rule_agrees(probe_lib):
    for t0 in (0.0, 1e-3, 1e-3 - 1e-10, 1e-3 + 1e-10, 0.0105, -5.0, 1e6, 123.4567891):
        py, c = probe_pair(probe_lib, t0)
        step_both(py, c, t0, 1e-3)
        assert bits(c.outputs()) == bits(py.outputs()), t0


def test_start_time_beyond_exact_sample_indices_is_refused(probe_lib):
    c = NativeModel(PROBE, probe_lib)
    with pytest.raises(ModelError, match=r"Probe: start time 1e\+20 s lies beyond 2\*\*53"):
        c.restart(1e20)
    with pytest.raises(ModelError, match=r"Probe: start time inf s has no sample index"):
        c.restart(math.inf)
