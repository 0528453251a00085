"""The compiled stepping loop (cosim/compiled.py, cosim/native/loop.c) against the
Python loop, which is the reference: the same record bit for bit, the same FMI calls,
the same partial results when a run stops, in every transfer mode."""

import os
import shutil
import signal

import pytest

from maglev_cosim.cosim import compiled, result
from maglev_cosim.cosim.master import MODES, RunFailed, RunInterrupted, Simulation
from maglev_cosim.cosim.signals import Event, InputSignal, Noise, Signal, Sine, Step
from maglev_cosim.errors import SettingsError
from tests.ssp_cases.chain import write_chain

pytestmark = pytest.mark.skipif(compiled.available() is not None,
                                reason=f"no compiled loop: {compiled.available()}")


def both(ssp, run_kwargs, **sim_kwargs):
    out = {}
    for loop in ("python", "compiled"):
        out[loop] = Simulation(ssp, **sim_kwargs).run(loop=loop, **run_kwargs)
    return out["python"], out["compiled"]


def assert_same(a, b):
    assert a.data.dtype == b.data.dtype
    assert len(a.data) == len(b.data) > 1
    for name in a.data.dtype.names:
        # bit for bit, NaN included
        assert a.data[name].tobytes() == b.data[name].tobytes(), name
    assert a.steps == b.steps
    assert a.fmi_calls == b.fmi_calls
    assert a.complete == b.complete and a.time_reached == b.time_reached


@pytest.fixture(scope="module")
def chain(lag, tmp_path_factory):
    lt = '<ssc:LinearTransformation factor="2.0" offset="1.0"/>'
    return write_chain(tmp_path_factory.mktemp("chain"), lag, connection_body={"Lag2": lt})


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("stop, interval, base", [
    (0.6, None, None),
    (0.53, 0.03, None),  # the stop time is neither a step nor a record instant
    (0.41, 0.025, 0.005),  # a base step below every component's step
])
def test_lag_chain_is_bit_identical(chain, mode, stop, interval, base):
    a, b = both(chain, {"stop_time": stop, "output_interval": interval,
                        "record": ["Lag1.y", "Lag2.u", "Lag2.y", "Lag3.u", "Lag3.y"]},
                mode=mode, base_step=base)
    assert_same(a, b)


@pytest.mark.parametrize("mode", MODES)
def test_lag_chain_with_signals_and_events(chain, mode):
    run = {"stop_time": 0.5, "record": ["Lag1.y", "Lag1.u", "Lag2.u", "Lag3.y"],
           "signals": [InputSignal("Lag1", "u", Sine(0.5, 3.0, offset=1.0))],
           "events": [Event(0.2, "Lag1", "K", 3.0), Event(0.35, "Lag2", "K", 0.5),
                      Event(0.35, "Lag3", "K", 2.0)]}
    a, b = both(chain, run, mode=mode)
    assert_same(a, b)
    assert a["Lag1.u"].std() > 0.1  # the signal does drive it


@pytest.mark.parametrize("mode", MODES)
def test_the_lift_through_the_python_fmus_is_bit_identical(system_ssp, mode):
    # every output, over the lift-off and a stop time that cuts the controller's step
    a, b = both(system_ssp, {"stop_time": 0.01235, "output_interval": 3e-4}, mode=mode)
    assert_same(a, b)


@pytest.mark.parametrize("mode", MODES)
def test_the_lift_through_the_native_twins_is_bit_identical(native_ssp, mode):
    a, b = both(native_ssp, {"stop_time": 0.05, "output_interval": 3e-4}, mode=mode)
    assert_same(a, b)


def test_scenario_drives_on_the_lift_are_bit_identical(system_ssp):
    run = {"stop_time": 0.02,
           "signals": [InputSignal("Plant", "F_ext", Noise(50.0, 200.0, 1e-4, seed=3)),
                       InputSignal("Plant", "T_alpha", Step(0.005, 5.0))],
           "events": [Event(0.004, "Plant", "m_load", 20.0),
                      Event(0.012, "Plant", "coil_fault[2]", 1)]}
    a, b = both(system_ssp, run)
    assert_same(a, b)


def test_chunk_boundaries_of_the_record_change_nothing(chain, monkeypatch):
    monkeypatch.setattr(result, "_CHUNK_BYTES", 8 * 6 * 16)  # 16 rows a chunk
    a, b = both(chain, {"stop_time": 0.53, "record": ["Lag1.y", "Lag2.y", "Lag3.y"]},
                mode="default")
    assert_same(a, b)
    monkeypatch.setattr(compiled, "CHUNK_TICKS", 3)  # and many returns to Python
    c = Simulation(chain).run(stop_time=0.53, record=["Lag1.y", "Lag2.y", "Lag3.y"],
                              loop="compiled")
    assert_same(a, c)


def test_progress_is_reported_at_the_same_instants(chain):
    seen = {}
    for loop in ("python", "compiled"):
        calls = []
        Simulation(chain).run(stop_time=0.6, loop=loop,
                              progress=lambda t, end, _c=calls: _c.append((t, end)))
        seen[loop] = calls
    assert seen["python"] == seen["compiled"] and len(seen["python"]) >= 10


def test_a_failing_fmu_stops_both_loops_alike(system_ssp):
    out = {}
    for loop in ("python", "compiled"):
        with pytest.raises(RunFailed) as info:
            Simulation(system_ssp).run(stop_time=0.01, record=["Plant.z", "Plant.m_load"],
                                       events=[Event(0.002, "Plant", "m_load", -5.0)],
                                       loop=loop)
        out[loop] = info.value
    a, b = out["python"], out["compiled"]
    assert str(a) == str(b) and a.component == b.component == "Plant"
    assert_same(a.result, b.result)
    assert not a.result.complete


class _Interrupting(Signal):
    """Ctrl-C from inside a signal, at a given time."""

    def __init__(self, at: float) -> None:
        self.at = at

    def value(self, t: float) -> float:
        if t >= self.at:
            raise KeyboardInterrupt
        return 0.0


@pytest.mark.parametrize("mode", MODES)
def test_an_interruption_keeps_the_same_rows(chain, mode):
    out = {}
    for loop in ("python", "compiled"):
        sim = Simulation(chain, mode=mode)
        with pytest.raises(RunInterrupted) as info:
            sim.run(stop_time=0.6, record=["Lag3.y"], loop=loop,
                    signals=[InputSignal("Lag1", "u", _Interrupting(0.3))])
        out[loop] = info.value
    assert_same(out["python"].result, out["compiled"].result)
    assert out["python"].time_reached == out["compiled"].time_reached < 0.6


def test_call_times_count_the_same_calls(chain):
    timed = {loop: Simulation(chain).run(stop_time=0.3, loop=loop, time_calls=True)
             for loop in ("python", "compiled")}
    py, c = timed["python"].call_times, timed["compiled"].call_times
    for key, (n, _seconds) in py.items():
        assert c[key][0] == n, key
        assert (c[key][1] > 0) == (n > 0)


def test_without_a_compiler_auto_falls_back_and_compiled_is_refused(chain, monkeypatch,
                                                                    tmp_path):
    monkeypatch.setattr(compiled, "_lib", None)
    monkeypatch.setattr(compiled, "_why_not", None)
    monkeypatch.setenv("MAGLEV_COSIM_CACHE", str(tmp_path))
    monkeypatch.setenv("CC", str(tmp_path / "no-such-cc"))
    assert "no-such-cc" in compiled.available()
    r = Simulation(chain).run(stop_time=0.1, record=["Lag3.y"])  # auto: the Python loop
    assert r.complete
    with pytest.raises(SettingsError, match="compiled loop cannot run.*no-such-cc"):
        Simulation(chain).run(stop_time=0.1, loop="compiled")
    with pytest.raises(SettingsError, match="loop 'fast' unknown"):
        Simulation(chain).run(stop_time=0.1, loop="fast")




class _Sigint(Signal):
    """A real SIGINT from inside the run, at a given time."""

    def __init__(self, at: float) -> None:
        self.at, self.sent = at, False

    def value(self, t: float) -> float:
        if t >= self.at and not self.sent:
            self.sent = True
            os.kill(os.getpid(), signal.SIGINT)
        return 0.0


def test_sigint_stops_the_compiled_loop_within_a_chunk(system_ssp):
    before = signal.getsignal(signal.SIGINT)
    sim = Simulation(system_ssp)
    with pytest.raises(RunInterrupted) as info:
        sim.run(stop_time=1.0, record=["Plant.z"], loop="compiled",
                signals=[InputSignal("Plant", "F_ext", _Sigint(0.003))])
    exc = info.value
    assert signal.getsignal(signal.SIGINT) is before
    # Python looks at Ctrl-C between chunks: the first is 256 base steps (12.8 ms)
    assert exc.reason == "interrupted by the user" and 0.003 < exc.time_reached <= 0.02
    assert exc.result["time"][-1] <= exc.time_reached and not exc.result.complete
    assert all(c.inst is None for c in sim.comps.values())


def test_native_runs_the_native_twins_from_the_command_line(native_ssp, tmp_path, monkeypatch,
                                                            capsys):
    from maglev_cosim.ems import cli

    monkeypatch.chdir(tmp_path)
    args = ["run", "lift", "--native", "--stop-time", "0.02", "--no-plot", "--quiet"]
    assert cli.main(args) == 2  # not built here yet: said in one line
    assert "build/EMSVehicle-native.ssp not found" in capsys.readouterr().err
    (tmp_path / "build").mkdir()
    shutil.copy(native_ssp, tmp_path / "build" / "EMSVehicle-native.ssp")
    assert cli.main(args) == 0
    summary = (tmp_path / "out" / "summary.json").read_text()
    assert "EMSVehicle-native.ssp" in summary
    assert cli.main([*args, "--ssp", str(native_ssp)]) == 2  # one or the other
    assert "give one of them" in capsys.readouterr().err


def test_a_damaged_cached_loop_is_compiled_again(tmp_path):
    import subprocess
    import sys

    env = {**os.environ, "MAGLEV_COSIM_CACHE": str(tmp_path)}
    probe = [sys.executable, "-c", "from maglev_cosim.cosim import compiled; "
             "print(compiled.available())"]
    assert subprocess.run(probe, env=env, capture_output=True, text=True,
                          check=True).stdout.strip() == "None"
    (lib,) = tmp_path.glob("loop-*.so")
    lib.write_bytes(b"not a shared library")  # e.g. a disk that filled up mid-copy
    assert subprocess.run(probe, env=env, capture_output=True, text=True,
                          check=True).stdout.strip() == "None"
    assert lib.stat().st_size > 1000  # compiled again, in place of the damaged one
