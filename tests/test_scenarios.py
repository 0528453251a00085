"""Scenarios: the library's physics against analytic answers, the same runs in libcosim and
from an exported package, and bad scenario files refused in one line."""

import dataclasses
import json
import math
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from scipy.optimize import fsolve

from maglev_cosim.ems import analysis, cli
from maglev_cosim.ems import scenario as sc
from maglev_cosim.ems.system import INTERFACES
from maglev_cosim.errors import UserError
from maglev_cosim.model import design, magnet, params

P = params.VEHICLE
GAPS = [f"Plant.gap[{n}]" for n in range(1, 5)]
CURRENTS = [f"Plant.i[{n}]" for n in range(1, 5)]
LIBRARY = ["lift", "lift-paper", "land", "payload-drop", "payload-offcentre", "force-step",
           "rail-step", "sensor-noise", "coil-fault"]


# every output of every block, beside the scenario's own columns
EVERY_OUTPUT = [f"{block}.{v.name}" for block, itf in INTERFACES.items() for v in itf.outputs]


class Runs:
    """Each scenario run once per engine when first asked for, recording every output."""

    def __init__(self, system_ssp):
        self.ssp, self.cache = system_ssp, {}

    def __call__(self, name, engine="internal"):
        if (name, engine) not in self.cache:
            scn = sc.find(name)
            scn = dataclasses.replace(scn, record=scn.record + EVERY_OUTPUT)
            self.cache[name, engine] = sc.run(scn, ssp=self.ssp, engine=engine)
        return self.cache[name, engine]


@pytest.fixture(scope="module")
def runs(system_ssp):
    return Runs(system_ssp)


@pytest.fixture(scope="module")
def native_runs(native_ssp):
    return Runs(native_ssp)


def final(outcome, names):
    return np.array([outcome.result[n][-1] for n in names])


def test_the_library_has_the_named_scenarios_each_with_source_and_limits():
    lib = sc.library()
    assert set(LIBRARY) <= set(lib)
    for name in LIBRARY:
        scn = sc.load(lib[name])
        assert scn.description and scn.source and scn.limits_note, name
        assert scn.limits, name
        # every scenario runs at least 1 s past its last event
        assert scn.stop_time >= scn.last_event + 1.0 - 1e-12, name


@pytest.mark.slow
def test_force_step_peak_is_the_linear_sampled_data_prediction(runs):
    o = runs("force-step")
    g = design.design_controller(P, params.CURRENT_LOOP)
    t = np.linspace(0.0, 0.3, 301)
    y = analysis.disturbance_response(P, params.CURRENT_LOOP, params.CONTROLLER["Ts"], "z",
                                      g["z"], t)
    predicted = 490.5 * y.max()
    measured = o.metrics["gap_error_peak"]["value"]
    assert measured == pytest.approx(predicted, rel=0.10)
    assert predicted > 0.3e-3  # a real disturbance, not a rounding error


@pytest.mark.slow
def test_payload_drop_settles_at_the_new_equilibrium_current(runs):
    o = runs("payload-drop")
    want = 5e-3 * math.sqrt((P["M"] + 50.0) * P["g"] / (4.0 * magnet.force_constant(P)))
    assert final(o, CURRENTS) == pytest.approx([want] * 4, rel=1e-3)
    assert final(o, GAPS) == pytest.approx([5e-3] * 4, abs=1e-7)


def offcentre_statics(m, x, y, gap=5e-3):
    """Coil currents whose forces carry (M + m) g with the moments of the load at (x, y),
    with the allocation's no-warp pattern (i1 - i2 - i3 + i4 = 0)."""
    k, g = magnet.force_constant(P), P["g"]
    xs, ys = (-P["a"], -P["a"], P["a"], P["a"]), (P["b"], -P["b"], P["b"], -P["b"])

    def eqs(i):
        f = [k * i[n] ** 2 / gap ** 2 for n in range(4)]
        return [sum(f) - (P["M"] + m) * g, sum(ys[n] * f[n] for n in range(4)) - m * g * y,
                sum(xs[n] * f[n] for n in range(4)) - m * g * x, i[0] - i[1] - i[2] + i[3]]

    return fsolve(eqs, [6.0] * 4, xtol=1e-14)


@pytest.mark.slow
def test_payload_offcentre_settles_at_the_statics_of_the_shifted_centre(runs):
    o = runs("payload-offcentre")
    want = offcentre_statics(40.0, 0.3, 0.2)
    assert final(o, CURRENTS) == pytest.approx(want, rel=5e-3)
    assert want[2] > want[0] and want[2] > want[3]  # magnet 3 (+a, +b) carries most


@pytest.mark.slow
def test_rail_step_returns_the_gaps_and_lowers_the_body(runs):
    o = runs("rail-step")
    d = o.result.data
    assert final(o, GAPS) == pytest.approx([5e-3] * 4, abs=2e-8)
    # the rail came 0.3 mm closer: the body follows it, 0.3 mm lower (z grows downward)
    assert d["Plant.z"][-1] == pytest.approx(5e-3 + 0.3e-3, abs=2e-8)
    t, beta = d["time"], d["Plant.beta"]
    a = params.VEHICLE["a"]
    # the front magnets (x = +a) meet the step first: the body pitches to follow the
    # rail's slope between the two steps (0.3 mm over 2a), its peak right after 1.5 s ...
    between = (t >= 1.5) & (t < 2.5)
    k1 = np.argmax(np.abs(beta) * between)
    assert 1.5 <= t[k1] < 1.7
    assert beta[(t > 2.3) & (t < 2.5)].mean() == pytest.approx(0.3e-3 / (2 * a), rel=1e-3)
    # ... and levels out again once the rear magnets (x = -a) have passed it at 2.5 s
    assert abs(beta[np.searchsorted(t, 2.6)]) < 0.5 * 0.3e-3 / (2 * a)
    assert abs(beta[-1]) < 1e-8
    assert np.abs(beta[t < 1.5]).max() < 1e-9


def sensor_run(system_ssp, seed):
    scn = sc.find("sensor-noise")
    return sc.run(scn, ssp=system_ssp, stop_time=0.3,
                  overrides={"Plant.sensor_seed": seed}).result.data


@pytest.mark.slow
def test_sensor_noise_is_reproducible_by_seed(system_ssp):
    a, b, c = (sensor_run(system_ssp, s) for s in (1, 1, 2))
    for name in a.dtype.names:
        assert np.array_equal(a[name], b[name]), name
    assert not np.array_equal(a["Plant.gap_meas[1]"], c["Plant.gap_meas[1]"])
    assert not np.array_equal(a["Plant.gap[1]"], c["Plant.gap[1]"])  # the noise acts


@pytest.mark.slow
def test_sensor_noise_reports_the_true_gap_rms_beside_the_measured_one(runs):
    m = runs("sensor-noise").metrics
    true, meas = m["true_gap_error_rms"]["value"], m["measured_gap_error_rms"]["value"]
    assert 0 < true < meas  # the loop filters what it sees; the sensors' noise adds
    assert meas == pytest.approx(math.hypot(true, 10e-6 * math.sqrt(
        (1 - math.exp(-5e-5 / 3.1831e-5)) / (1 + math.exp(-5e-5 / 3.1831e-5)))), rel=0.5)


@pytest.mark.slow
def test_coil_fault_with_the_papers_controller_alone_misses_its_limits(system_ssp):
    """Without the supervisor (the paper's controller alone) the vehicle bangs against the
    catcher; with it (the scenario as written) it lands: test_control.py."""
    o = sc.run(sc.find("coil-fault"), ssp=system_ssp,
               overrides={"Controller.supervisor": 0}, stop_time=2.0)
    assert o.result["Plant.i[4]"][-1] == pytest.approx(0.0, abs=1e-9)
    assert o.metrics["catcher_contacts"]["pass"] is False


@pytest.mark.slow
@pytest.mark.parametrize("name", ["lift", "land"])
def test_landing_and_lifting_scenarios_meet_their_limits(runs, name):
    o = runs(name)
    failed = {k: m for k, m in o.metrics.items() if m["pass"] is False}
    assert not failed


@pytest.mark.slow
@pytest.mark.engines
@pytest.mark.parametrize("name", LIBRARY)
def test_libcosim_runs_every_scenario_like_the_internal_master(native_runs, name):
    # on the native twins, which give the Python FMUs' results bit for bit (above) and
    # run in libcosim 15 times faster; test_cosim runs the Python FMUs in libcosim
    pytest.importorskip("libcosimpy")
    a, b = native_runs(name).result.data, native_runs(name, "libcosim").result.data
    ta = {round(t / 5e-5): k for k, t in enumerate(a["time"])}
    pairs = [(ta[round(t / 5e-5)], k) for k, t in enumerate(b["time"]) if round(t / 5e-5) in ta]
    assert len(pairs) >= len(b) - 1 >= len(a) - 2
    ia, ib = (np.array(x) for x in zip(*pairs, strict=True))
    diff = max(np.abs(a[g][ia] - b[g][ib]).max() for g in GAPS)
    assert diff < 20e-6


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(sc.library()))
def test_the_native_twins_give_every_output_of_the_python_fmus(runs, native_runs, name):
    """The whole library through build/EMSVehicle-native.ssp and build/EMSVehicle.ssp:
    every recorded column identical, bit for bit (the C models make the Python models'
    operations in the same order, see fmi/native/model.h)."""
    a, b = runs(name), native_runs(name)
    assert a.result.complete and b.result.complete
    assert a.result.names == b.result.names and set(EVERY_OUTPUT) <= set(a.result.names)
    assert len(a.result.data) == len(b.result.data) > 1000
    differ = [n for n in a.result.names
              if a.result[n].tobytes() != b.result[n].tobytes()]
    assert not differ, f"{name}: {differ[:5]}"
    assert a.metrics == b.metrics


@pytest.mark.slow
@pytest.mark.engines
@pytest.mark.parametrize("engine", ["libcosim", "ecos"])
@pytest.mark.parametrize("name", ["lift", "coil-fault"])
def test_the_native_system_runs_in_libcosim_and_ecos(native_runs, name, engine):
    pytest.importorskip({"libcosim": "libcosimpy", "ecos": "ecospy"}[engine])
    if engine == "ecos" and sc.find(name).events:
        pytest.skip("ecos refuses events (see test_cosim)")
    a, b = native_runs(name).result.data, native_runs(name, engine).result.data
    ta = {round(t / 5e-5): k for k, t in enumerate(a["time"])}
    pairs = [(ta[round(t / 5e-5)], k) for k, t in enumerate(b["time"]) if round(t / 5e-5) in ta]
    assert len(pairs) >= len(b) - 1 >= len(a) - 2
    ia, ib = (np.array(x) for x in zip(*pairs, strict=True))
    assert max(np.abs(a[g][ia] - b[g][ib]).max() for g in GAPS) < 20e-6


@pytest.mark.slow
@pytest.mark.engines
def test_the_exported_package_runs_in_libcosim_without_this_project(native_runs, native_ssp,
                                                                    tmp_path):
    pytest.importorskip("libcosimpy")
    assert cli.main(["export", "force-step", str(tmp_path), "--ssp", str(native_ssp)]) == 0
    script = tmp_path / "run.py"
    script.write_text(textwrap.dedent(f"""
        import json, sys
        from libcosimpy.CosimExecution import CosimExecution
        from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
        from libcosimpy.CosimManipulator import CosimManipulator
        from libcosimpy.CosimObserver import CosimObserver
        log_output_level(CosimLogLevel.ERROR)
        ex = CosimExecution.from_ssp_file({str(tmp_path / "force-step.ssp")!r},
                                          step_size=50000)
        man = CosimManipulator.create_scenario_manager()
        ex.add_manipulator(man)
        assert ex.load_scenario(man, {str(tmp_path / "force-step.json")!r})
        obs = CosimObserver.create_last_value()
        ex.add_observer(obs)
        plant = [s.index for s in ex.slave_infos() if s.name.decode() == "Plant"][0]
        refs = {{v.name.decode(): v.reference for v in ex.slave_variables(plant)}}
        out = []
        for k in range(60):  # 3 s in steps of 0.05 s
            ex.step(1000)
            out.append([ex.status().current_time / 1e9]
                       + obs.last_real_values(plant, [refs["gap_mean"], refs["F_ext"]]))
        with open(sys.argv[1], "w") as f:
            json.dump(out, f)
    """))
    env = {"PATH": "/usr/bin:/bin"}
    result = tmp_path / "rows.json"
    proc = subprocess.run([sys.executable, "-I", str(script), str(result)], capture_output=True,
                          text=True, env=env, cwd=tmp_path, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    rows = np.array(json.loads(result.read_text()))
    assert "maglev_cosim" not in script.read_text()
    ref = native_runs("force-step").result.data
    idx = {round(t / 5e-5): k for k, t in enumerate(ref["time"])}
    for t, gap, force in rows:
        k = idx[round(t / 5e-5)]
        assert gap == pytest.approx(ref["Plant.gap_mean"][k], abs=20e-6)
        assert force == (490.5 if t > 1.5 + 1e-9 else 0.0)


BAD = [
    ("unknown key", 'stop_time = 2.0\ncolour = "red"\n', "unknown key 'colour'"),
    ("unknown variable", '[[events]]\ntime = 0.5\ntarget = "Plant.mass"\nvalue = 1.0\n',
     "component Plant has no variable 'mass'"),
    ("event after the stop", 'stop_time = 1.0\n[[events]]\ntime = 1.5\ntarget = '
     '"Plant.F_ext"\nvalue = 1.0\n', "at time = 1.5 s is after the stop time 1.0 s"),
    ("event on a connected input", '[[events]]\ntime = 0.5\ntarget = "Plant.v[1]"\n'
     'value = 1.0\n', "Plant.v[1]: a connected input (fed by CurrentLoop.v[1])"),
    ("negative noise", '[[signals]]\ntarget = "Plant.F_ext"\ntype = "noise"\nrms = -1.0\n'
     'bandwidth = 100.0\n', "rms = -1.0 must be >= 0"),
    ("table not monotonic", '[[signals]]\ntarget = "Plant.F_ext"\ntype = "table"\n'
     'times = [0.0, 1.0, 0.5]\nvalues = [0.0, 1.0, 2.0]\n',
     "times[2] = 0.5 s is not after times[1] = 1.0 s"),
    ("unknown metric", '[metrics.x]\nmetric = "wobble"\n', "metrics.x.metric = 'wobble'"),
    ("unknown metric option", '[metrics.x]\nmetric = "gap_min"\nband = 1.0\n',
     "unknown key metrics.x.'band'"),
    ("not a number", 'stop_time = "long"\n', "stop_time = 'long' is not a number"),
    ("not TOML", 'stop_time = = 2\n', "not valid TOML"),
    ("signal on a parameter", '[[signals]]\ntarget = "Plant.M"\ntype = "step"\ntime = 0.1\n'
     'value = 1.0\n', "signal Plant.M: parameters cannot be set"),
    ("fixed parameter event", '[[events]]\ntime = 0.5\ntarget = "Plant.M"\nvalue = 250.0\n',
     "event Plant.M: a fixed parameter cannot change during a run"),
]


@pytest.mark.parametrize("case, text, message", BAD, ids=[b[0] for b in BAD])
def test_a_bad_scenario_file_is_refused_in_one_line(system_ssp, tmp_path, capsys, case, text,
                                                    message):
    path = tmp_path / "bad.toml"
    path.write_text('description = "a bad one"\n' + text)
    rc = cli.main(["run", str(path), "--ssp", str(system_ssp), "--out", str(tmp_path / "o"),
                   "--quiet", "--no-plot"])
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert str(path) in err and message in err, err


def test_a_scenario_file_by_path_with_signals_of_every_kind(system_ssp, tmp_path):
    (tmp_path / "table.csv").write_text("time,value\n0.0,0.0\n0.01,100.0\n0.02,-50.0\n")
    path = tmp_path / "mine.toml"
    path.write_text(textwrap.dedent("""
        description = "every signal kind on the plant's inputs"
        stop_time = 0.03
        [[signals]]
        target = "Plant.F_ext"
        type = "table"
        csv = "table.csv"
        interpolation = "hold"
        [[signals]]
        target = "Plant.T_alpha"
        type = "sine"
        amplitude = 2.0
        frequency = 50.0
        [[signals]]
        target = "Plant.T_beta"
        type = "ramp"
        start = 0.01
        stop = 0.02
        value = 3.0
        [[signals]]
        target = "Plant.rail[1]"
        type = "noise"
        rms = 1e-6
        bandwidth = 200.0
        seed = 4
        [[events]]
        time = 0.015
        target = "Controller.Kp_z"
        value = 3000.0
    """))
    o = sc.run(sc.load(path), ssp=system_ssp)
    d = o.result.data
    t = d["time"]
    assert d["Plant.F_ext"][(t >= 0.01) & (t < 0.02)] == pytest.approx(100.0)
    assert d["Plant.F_ext"][t >= 0.02] == pytest.approx(-50.0)
    k = np.searchsorted(t, 0.005)
    assert d["Plant.T_alpha"][k] == pytest.approx(2.0 * math.sin(2 * math.pi * 50 * t[k]))
    assert d["Plant.T_beta"][np.searchsorted(t, 0.015)] == pytest.approx(1.5)
    assert 0 < np.std(d["Plant.rail[1]"]) < 5e-6
    assert d["Controller.Kp_z"][-1] == 3000.0 and d["Controller.Kp_z"][0] != 3000.0


def test_scenarios_lists_the_library(capsys):
    assert cli.main(["scenarios"]) == 0
    out = capsys.readouterr().out
    for name in LIBRARY:
        assert name in out


def test_a_scenario_that_is_neither_in_the_library_nor_a_file():
    with pytest.raises(UserError, match="neither in the library"):
        sc.find("no-such-scenario")


def test_an_export_is_the_same_bytes_every_time(system_ssp, tmp_path, capsys):
    for d in ("a", "b"):
        assert cli.main(["export", "payload-drop", str(tmp_path / d), "--ssp",
                         str(system_ssp)]) == 0
    for f in ("payload-drop.ssp", "payload-drop.json"):
        assert (tmp_path / "a" / f).read_bytes() == (tmp_path / "b" / f).read_bytes(), f
    import zipfile

    with zipfile.ZipFile(tmp_path / "a" / "payload-drop.ssp") as z:
        infos = z.infolist()
    # not the clock's time, and regular files (what made two exports differ)
    assert {i.date_time for i in infos} == {(1980, 1, 1, 0, 0, 0)}
    assert all(i.external_attr >> 16 in (0o100644, 0o100755) for i in infos)
