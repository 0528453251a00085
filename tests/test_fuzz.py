"""Random sequences of FMI calls and values against each FMU, each in a process of its own:
the process never crashes, and no output is non-finite with fmi2OK."""

import json
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from maglev_cosim.ems.system import INTERFACES as BLOCKS

DRIVER = Path(__file__).resolve().parent / "fuzz_driver.py"

values = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, 1e-300, -1.0, 1e300, -1e300, float("nan"), float("inf")]),
    st.floats(min_value=-100.0, max_value=100.0),
)


def calls_for(block):
    itf = BLOCKS[block]
    names = [v.name for v in itf.parameters + itf.inputs]
    dt = itf.default_step
    step = st.tuples(st.just("step"),
                     st.one_of(st.integers(0, 50).map(lambda k: k * dt), values),
                     st.one_of(st.just(dt), st.sampled_from([dt / 4, 4 * dt, 0.0, -dt, 1.0]),
                               values))
    call = st.one_of(
        st.tuples(st.just("set"), st.sampled_from(names), values),
        step, step, step,
        st.sampled_from([("setup", 0.0), ("enter",), ("exit",), ("reset",), ("get_state",),
                         ("set_state",), ("serialize",), ("terminate",)]),
    )
    start = [("setup", 0.0), ("enter",), ("exit",)]
    return st.lists(call, min_size=1, max_size=40).map(
        lambda seq: start + [list(c) for c in seq] if len(seq) % 2 else [list(c) for c in seq])


def run(fmu, calls, tmp):
    path = tmp / "calls.json"
    path.write_text(json.dumps(calls))
    proc = subprocess.run([sys.executable, str(DRIVER), str(fmu), str(path)],
                          capture_output=True, text=True, timeout=120)
    return proc


@pytest.mark.slow
@pytest.mark.parametrize("block", list(BLOCKS))
def test_random_call_sequences_never_crash_nor_return_nonfinite_ok(fmu_dir, block,
                                                                    tmp_path_factory):
    tmp = tmp_path_factory.mktemp(f"fuzz_{block}")

    @settings(max_examples=25, deadline=None, derandomize=True,
              suppress_health_check=[HealthCheck.too_slow])
    @given(calls_for(block))
    def check(calls):
        proc = run(fmu_dir / f"{block}.fmu", calls, tmp)
        assert proc.returncode == 0, (calls, proc.returncode, proc.stderr[-1500:])
        assert proc.stdout.strip().endswith("done"), (calls, proc.stdout[-1500:])
        assert "NONFINITE" not in proc.stdout, (calls, proc.stdout[-1500:])

    check()
