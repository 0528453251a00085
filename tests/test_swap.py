"""Swapping blocks for FMUs of other tools: functional ports only, name and unit mapping,
Simulink-style conventions, single-instance FMUs, the interface report."""

import numpy as np
import pytest

from maglev_cosim.cosim.fmu import Fmu
from maglev_cosim.cosim.master import Simulation
from maglev_cosim.ems.lift import GAPS, LIFT_RECORD
from maglev_cosim.ems.swap import check_report
from maglev_cosim.ems.system import OPTIONAL_INPUTS
from maglev_cosim.errors import FmuError
from tests.cfmu.build_swap import (
    build_current_loop_ma,
    build_minimal_current_loop,
    build_simulink_controller,
)

STOP = 0.3


@pytest.fixture(scope="module")
def swap_fmus(tmp_path_factory):
    out = tmp_path_factory.mktemp("swap_fmus")
    return {"minimal": build_minimal_current_loop(out), "ma": build_current_loop_ma(out),
            "simulink": build_simulink_controller(out)}


@pytest.fixture(scope="module")
def python_lift(system_ssp):
    return Simulation(system_ssp).run(STOP, record=LIFT_RECORD, output_interval=2e-4)


def test_a_current_loop_with_only_the_functional_ports_runs_bit_identical(
        system_ssp, swap_fmus, python_lift):
    sim = Simulation(system_ssp, replace={"CurrentLoop": swap_fmus["minimal"]})
    dropped = " ".join(n for n in sim.notes if "binding is dropped" in n)
    assert "'Ts'" in dropped and "'I_max'" in dropped
    assert any("'steps'" in n for n in sim.notes)  # recorded only: absent, not an error
    rec = [n for n in LIFT_RECORD if n != "CurrentLoop.steps"]
    r = sim.run(STOP, record=rec, output_interval=2e-4)
    for name in rec:
        assert np.array_equal(r[name], python_lift[name]), name


def test_a_milliampere_current_loop_is_converted_on_the_connections(
        system_ssp, swap_fmus, python_lift):
    sim = Simulation(system_ssp, replace={"CurrentLoop": swap_fmus["ma"]},
                     maps={"CurrentLoop": "auto"})
    mapped = sim.mappings["CurrentLoop"]
    assert mapped["i_ref[1]"][0] == "i_ref_1_" and mapped["v[4]"][0] == "v_4_"
    r = sim.run(STOP, record=LIFT_RECORD[:-4], output_interval=2e-4)
    for g in GAPS:
        assert np.abs(r[g] - python_lift[g]).max() < 1e-9
    lines, ok = check_report(swap_fmus["ma"], "CurrentLoop", system_ssp.parent / system_ssp.name,
                             "auto")
    text = "\n".join(lines)
    assert ok and "converted A -> mA" in text and "_n_ flattening" in text


def test_a_single_instance_fmu_is_never_instantiated_twice_in_one_process(tmp_path,
                                                                          swap_fmus):
    fmu = Fmu(swap_fmus["simulink"])
    assert fmu.single_instance
    inst = fmu.instantiate("first")
    inst.free()
    with pytest.raises(FmuError, match="only once per process"):
        Fmu(swap_fmus["simulink"]).instantiate("second")


def test_the_simulink_style_controller_needs_the_mapping_and_gets_it(system_ssp, swap_fmus):
    plain, ok_plain = check_report(swap_fmus["simulink"], "Controller", system_ssp, None)
    # by its own names magnet 4 is missing (the FMU counts from 0)
    assert not ok_plain and any("MISSING" in line and "gap[4]" in line for line in plain)
    lines, ok = check_report(swap_fmus["simulink"], "Controller", system_ssp, "auto")
    text = "\n".join(lines)
    assert ok, text
    assert "gap[0]" in text and "0-based index" in text and "Parameters.Kp_z" in text
    assert "one per process" in text and "FMU state: none" in text
    assert "absent: not recorded" in text  # z_est, mode, ... are only recorded


@pytest.mark.parametrize("block", ["Plant", "Controller", "CurrentLoop"])
def test_the_project_fmus_fit_their_components(system_ssp, fmu_dir, block):
    lines, ok = check_report(fmu_dir / f"{block}.fmu", block, system_ssp, None)
    assert ok, "\n".join(lines)
    assert "validate_fmu: 0 finding(s)" in lines


def test_the_controllers_optional_inputs_are_the_supervisors_currents():
    assert set(OPTIONAL_INPUTS["Controller"]) == {f"i[{n}]" for n in range(1, 5)}


def test_any_ssp_runs_through_the_cli_with_its_own_stop_time(tmp_path, capsys):
    """The tests' Lag chain: a system that is not this vehicle."""
    from scipy.io import loadmat

    from maglev_cosim.ems import cli
    from tests.test_generic_ssp import COMPONENT, PAR, SSD, SSV, TICKS, H, build_lag_fmu

    folder = tmp_path / "chain"
    build_lag_fmu(folder / "resources")
    comps = "".join(COMPONENT.format(name=n, step=TICKS[n] * H) for n in TICKS)
    (folder / "SystemStructure.ssd").write_text(SSD.format(components=comps))
    for n, (k, t) in PAR.items():
        (folder / "resources" / f"{n}.ssv").write_text(
            SSV.format(K=k, T=t, u=1.0 if n == "Lag1" else 0.0))
    rc = cli.main(["run", "--ssp", str(folder), "--out", str(tmp_path / "o"), "--quiet",
                   "--format", "mat"])
    cap = capsys.readouterr()
    out = cap.out
    assert rc == 0, cap.err
    assert "final values: Lag1.y" in out and "settling time" not in out
    csv_rows = (tmp_path / "o" / "chain.csv").read_text().splitlines()
    header = csv_rows[0].split(",")
    assert header[0] == "time" and "Lag3.y" in header
    assert float(csv_rows[-1].split(",")[0]) == pytest.approx(0.6)  # the SSP's stop time
    m = loadmat(str(tmp_path / "o" / "chain.mat"))
    names = [str(np.ravel(x)[0]) for x in np.ravel(m["names"])]
    k = names.index("Lag3.y")
    safe = str(np.ravel(np.ravel(m["matnames"])[k])[0])
    last = [float(v) for v in csv_rows[-1].split(",")]
    assert np.ravel(m[safe])[-1] == last[header.index("Lag3.y")]
    assert len(np.ravel(m[safe])) == len(csv_rows) - 1


def _run_cli(args, cwd):
    import subprocess
    import sys

    return subprocess.run([sys.executable, "-m", "maglev_cosim.ems.cli", *args],
                          capture_output=True, text=True, cwd=cwd, timeout=600)


def _gaps(path):
    import csv

    rows = list(csv.reader(open(path)))
    h = rows[0]
    d = np.array([[float(x) for x in r] for r in rows[1:]])
    return {round(t / 5e-5): [d[k, h.index(g)] for g in GAPS] for k, t in enumerate(d[:, 0])}


@pytest.mark.slow
def test_the_simulink_style_controller_runs_the_lift_like_the_python_one(
        system_ssp, swap_fmus, tmp_path):
    """In its own process (one instance per process), mapped automatically; the swapped
    system written as an SSP runs in libcosim and ecos too."""
    common = ["--ssp", str(system_ssp), "--quiet", "--no-plot"]
    py = _run_cli(["run", "lift", *common, "--out", "py"], tmp_path)
    sw = _run_cli(["run", "lift", *common, "--out", "sw", "--replace",
                   f"Controller={swap_fmus['simulink']}", "--map", "auto",
                   "--set", "Controller.z_cmd=0.005"], tmp_path)
    assert py.returncode == 0 and sw.returncode == 0, sw.stderr
    a, b = _gaps(tmp_path / "py" / "lift.csv"), _gaps(tmp_path / "sw" / "lift.csv")
    assert max(abs(x - y) for k in a for x, y in zip(a[k], b[k], strict=True)) <= 1e-9
    new = tmp_path / "swapped.ssp"
    w = _run_cli(["swap", f"Controller={swap_fmus['simulink']}", "--ssp", str(system_ssp),
                  "--map", "auto", "--write", str(new)], tmp_path)
    assert w.returncode == 0, w.stderr
    assert "Controller.gap[1] -> gap[0] (0-based index)" in w.stdout
    for engine in ("libcosim", "ecos"):
        e = _run_cli(["run", "lift", "--ssp", str(new), "--engine", engine, "--quiet",
                      "--no-plot", "--out", engine, "--set", "Controller.z_cmd=0.005"], tmp_path)
        assert e.returncode == 0, e.stderr
        c = _gaps(tmp_path / engine / "lift.csv")
        assert max(abs(x - y) for k in c if k in a for x, y in zip(a[k], c[k], strict=True)) \
            < 20e-6


def test_plot_draws_any_recorded_variable_and_record_adds_columns(system_ssp, tmp_path,
                                                                  capsys):
    from maglev_cosim.ems import cli

    rc = cli.main(["run", "lift", "--ssp", str(system_ssp), "--out", str(tmp_path), "--quiet",
                   "--no-plot", "--stop-time", "0.01", "--record", "Plant.F[*]"])
    assert rc == 0, capsys.readouterr().err
    header = (tmp_path / "lift.csv").read_text().splitlines()[0].split(",")
    assert {f"Plant.F[{n}]" for n in range(1, 5)} <= set(header)
    rc = cli.main(["plot", str(tmp_path / "lift.csv"), "Plant.F[*]", "Plant.gap[1]",
                   "--out", str(tmp_path / "f.png")])
    assert rc == 0 and (tmp_path / "f.png").stat().st_size > 10_000
    rc = cli.main(["plot", str(tmp_path / "lift.csv"), "Nothing.*"])
    assert rc == 2 and "no column matches" in capsys.readouterr().err
