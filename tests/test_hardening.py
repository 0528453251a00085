"""Hardening of the command line and the master: no user error ends in a traceback, no
setting exhausts the machine, no result is lost (interrupted or failed runs keep their
rows), and every engine keeps the same contract."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import textwrap
import time
import tracemalloc
import zipfile
from pathlib import Path

import numpy as np
import pytest

from maglev_cosim.cosim import engines, ports, settings
from maglev_cosim.cosim.master import RunFailed, RunInterrupted, Simulation
from maglev_cosim.cosim.result import Recorder, Result, structured
from maglev_cosim.ems import cli
from maglev_cosim.ems import scenario as sc


def cli_run(capsys, system_ssp, out, *args: str) -> tuple[int, str, str]:
    """`maglev-cosim run lift ...` in this process: (status, stdout, stderr)."""
    argv = ["run", "lift", "--ssp", str(system_ssp), "--out", str(out), "--quiet",
            "--no-plot", *args]
    rc = cli.main(argv)
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def one_line(err: str) -> str:
    """The single stderr line of a refusal (and no traceback)."""
    assert "Traceback" not in err, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("maglev-cosim"), err
    return lines[0]


def subprocess_cli(args: list[str], cwd: Path, timeout: float = 120,
                   **kwargs: object) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "maglev_cosim.ems.cli", *args], cwd=cwd,
                          capture_output=True, text=True, timeout=timeout, **kwargs)


def read_csv(path: Path) -> tuple[list[str], list[list[float]]]:
    with path.open(newline="") as f:
        rows = list(csv.reader(f))
    return rows[0], [[float(x) for x in r] for r in rows[1:]]


# ------------------------------------------------------------ settings that exhaust
def test_a_step_longer_than_the_run_is_refused_at_once(system_ssp, tmp_path, capsys):
    cli_run(capsys, system_ssp, tmp_path, "--stop-time", "0.01")  # imports, FMU caches
    start = time.perf_counter()
    rc, _, err = cli_run(capsys, system_ssp, tmp_path, "--step", "Controller=1e300",
                         "--stop-time", "0.01")
    assert time.perf_counter() - start < 1.0
    assert rc == 2
    line = one_line(err)
    assert "longer than the run (0.01 s): Controller (1e+300 s)" in line


@pytest.mark.slow
def test_a_step_longer_than_the_run_stays_small(system_ssp, tmp_path):
    code = textwrap.dedent(f"""
        import sys, time
        from maglev_cosim.ems import cli
        t = time.perf_counter()
        rc = cli.main(["run", "lift", "--quiet", "--no-plot", "--step", "Controller=1e300",
                       "--stop-time", "0.01", "--ssp", {str(system_ssp)!r}, "--out", "o"])
        # VmHWM: this process's own peak (ru_maxrss keeps the forking parent's across exec)
        peak = next(int(line.split()[1]) for line in open("/proc/self/status")
                    if line.startswith("VmHWM"))
        print(rc, time.perf_counter() - t, peak * 1024)
    """)
    proc = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True,
                          text=True, timeout=60)
    rc, seconds, peak = proc.stdout.split()[-3:]
    assert int(rc) == 2 and float(seconds) < 1.0
    assert int(peak) < 200e6, f"peak RSS {int(peak) / 1e6:.0f} MB"
    one_line(proc.stderr)


def test_a_record_larger_than_the_memory_is_refused_with_the_estimate(system_ssp, tmp_path,
                                                                      capsys):
    start = time.perf_counter()
    rc, _, err = cli_run(capsys, system_ssp, tmp_path, "--stop-time", "1e6")
    assert time.perf_counter() - start < 2.0
    assert rc == 2
    line = one_line(err)
    assert "5000000001 rows x" in line and "of memory" in line and "TB" in line
    assert "more than this machine's" in line


def test_a_record_larger_than_the_disk_is_refused_before_the_run(system_ssp, tmp_path, capsys,
                                                                 monkeypatch):
    import shutil

    monkeypatch.setattr(shutil, "disk_usage", lambda p: shutil._ntuple_diskusage(1, 1, 1000))
    monkeypatch.setattr(Simulation, "run", lambda *a, **k: pytest.fail("it ran"))
    rc, _, err = cli_run(capsys, system_ssp, tmp_path, "--stop-time", "0.01")
    assert rc == 2
    line = one_line(err)
    assert "the CSV would need about" in line and "free in" in line and "51 rows" in line


def test_the_memory_estimate_is_against_the_physical_memory(monkeypatch):
    monkeypatch.setattr(settings, "memory_size", lambda: 10_000)
    with pytest.raises(settings.SettingsError, match=r"would need 16 kB of memory \(100 rows "
                       r"x 20 columns x 8 bytes\), more than this machine's 10 kB"):
        settings.check_record(100, 20)
    settings.check_record(10, 20)  # 1.6 kB fits
    pages = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    monkeypatch.undo()
    assert settings.memory_size() == pages


@pytest.mark.slow
def test_a_long_run_grows_its_record_as_it_goes(system_ssp, monkeypatch, python_loop):
    """A run of 2e8 record rows (4.8 GB if allocated up front) holds only what it recorded:
    interrupted after 2000 steps, it has used a few megabytes."""
    real, calls = ports.Port.step, [0]

    def step(self, t, dt):
        calls[0] += 1
        if calls[0] > 2000:
            raise KeyboardInterrupt
        real(self, t, dt)

    monkeypatch.setattr(ports.Port, "step", step)
    sim = Simulation(system_ssp)
    tracemalloc.start()
    try:
        with pytest.raises(RunInterrupted) as info:
            sim.run(stop_time=1e4, output_interval=5e-5, record=["Plant.z", "Plant.i[1]"])
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 30e6, f"{peak / 1e6:.0f} MB traced"
    res = info.value.result
    assert not res.complete and 500 < len(res.data) < 2000
    assert np.allclose(np.diff(res["time"]), 5e-5)


def test_the_recorder_keeps_every_row_across_chunks():
    rec = Recorder(3, chunk_rows=4)
    for k in range(10):
        rec.row()[:] = (k, 2 * k, 3 * k)
    assert len(rec) == 10 and rec.last_time() == 9.0 and len(rec.chunks) == 3
    data = rec.structured(["a", "b"], {"b"})
    assert data["time"].tolist() == list(map(float, range(10)))
    assert data["b"].dtype == np.int64 and data["b"].tolist() == [3 * k for k in range(10)]
    assert rec.chunks == []  # released as copied


def test_too_many_base_steps_are_refused(system_ssp, tmp_path, capsys):
    rc, _, err = cli_run(capsys, system_ssp, tmp_path, "--base-step", "1e-300",
                         "--stop-time", "0.01")
    assert rc == 2
    assert "more than the 2**53 a run can count exactly" in one_line(err)
    rc, _, err = cli_run(capsys, system_ssp, tmp_path, "--step", "Controller=1e308",
                         "--stop-time", "0.01")
    assert rc == 2 and "longer than any run can be" in one_line(err)


# ------------------------------------------------------------------- bad numbers
BAD_NUMBERS = [
    (["--step", "Controller=0"], "step size = 0.0 s must be positive", None),
    (["--step", "Controller=nan"], "step size = nan s is not finite", None),
    (["--step", "Controller=inf"], "step size = inf s is not finite", None),
    (["--step=Controller=-1e-5"], "step size = -1e-05 s must be positive",
     "not a whole multiple"),
    (["--base-step=-1e-5"], "base step = -1e-05 s must be positive", "not a whole multiple"),
    (["--base-step", "-1e-5"], "write --base-step=-1e-5", "expected one argument"),
    (["--base-step", "nan"], "base step = nan s is not finite", "none in the SSP"),
    (["--stop-time", "inf"], "stop time = inf s is not a finite number", None),
    (["--stop-time", "nan"], "stop time = nan s is not a finite number", None),
    (["--output-interval", "nan"], "output interval = nan s is not finite", None),
    (["--output-interval", "1.2e-4"], "output interval = 0.00012 s is not a whole multiple "
     "of the base step 5e-05 s (the nearest are 0.0001 s or 0.00015 s)", None),
    (["--stop-time", "0.01002"], "= 0.01002 s is not a whole multiple of the base step 5e-05 "
     "s (the nearest are 0.01 s or 0.01005 s)", None),
    (["--stop-time", "abc"], "invalid float value: 'abc'", "usage:"),
]


@pytest.mark.parametrize("args, message, not_said", BAD_NUMBERS,
                         ids=[" ".join(b[0]) for b in BAD_NUMBERS])
def test_a_bad_number_is_refused_in_one_line(system_ssp, tmp_path, capsys, args, message,
                                             not_said):
    if "--stop-time" not in " ".join(args):
        args = [*args, "--stop-time", "0.01"]
    rc, _, err = cli_run(capsys, system_ssp, tmp_path, *args)
    assert rc == 2
    line = one_line(err)
    assert message in line
    if not_said:
        assert not_said not in line
    assert not (tmp_path / "lift.csv").exists()


@pytest.mark.parametrize("engine", ["internal", pytest.param("libcosim", marks=pytest.mark.engines),
                                    pytest.param("ecos", marks=pytest.mark.engines)])
@pytest.mark.parametrize("args, message", [
    (["--output-interval", "1.2e-4", "--stop-time", "0.01"], "output interval = 0.00012 s "
     "is not a whole multiple"),
    (["--stop-time", "0.01002"], "0.01002 s is not a whole multiple"),
])
def test_every_engine_refuses_what_is_off_the_grid(system_ssp, tmp_path, capsys, engine, args,
                                                   message):
    rc, _, err = cli_run(capsys, system_ssp, tmp_path, "--engine", engine, *args)
    assert rc == 2 and message in one_line(err)
    assert not (tmp_path / "summary.json").exists()  # no summary of a run that did not run


def test_a_value_starting_with_a_minus_is_explained():
    assert cli._negative_value(["run", "lift", "--stop-time", "-1e-5"]) == (
        "--stop-time -1e-5: a value starting with '-' is read as an option; write "
        "--stop-time=-1e-5")
    assert cli._negative_value(["run", "lift", "--stop-time", "-1"]) is None  # argparse's
    assert cli._negative_value(["run", "lift", "--stop-time=-1e-5"]) is None


# ----------------------------------------------------------- the final instant
@pytest.mark.parametrize("engine, mode", [
    ("internal", "default"), ("internal", "libcosim"), ("internal", "ecos"),
    pytest.param("libcosim", "default", marks=pytest.mark.engines),
    pytest.param("ecos", "default", marks=pytest.mark.engines)])
def test_the_stop_time_is_always_recorded(system_ssp, tmp_path, capsys, engine, mode):
    rc, out, _ = cli_run(capsys, system_ssp, tmp_path, "--stop-time", "0.01",
                         "--output-interval", "0.003", "--engine", engine, "--mode", mode)
    assert rc == 0
    _, rows = read_csv(tmp_path / "lift.csv")
    times = [r[0] for r in rows]
    expect = [0.0, 0.003, 0.006, 0.009, 0.01]
    if engine == "libcosim":  # libcosim records from its first output instant
        expect = expect[1:]
    assert times == pytest.approx(expect, abs=1e-12)
    assert "final values at t = 0.01 s, the stop time" in out
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["complete"] is True and summary["settings"]["stop_time"] == 0.01


@pytest.mark.slow
def test_final_values_are_those_at_the_stop_time(system_ssp, tmp_path, capsys):
    rc, out, _ = cli_run(capsys, system_ssp, tmp_path, "--output-interval", "1")
    assert rc == 0
    header, rows = read_csv(tmp_path / "lift.csv")
    assert [r[0] for r in rows] == pytest.approx([0.0, 1.0, 1.5])
    gaps = [header.index(f"Plant.gap[{n}]") for n in range(1, 5)]
    final = sum(rows[-1][g] for g in gaps) / 4
    assert f"final gap      {final * 1e3:.5f} mm" in out
    assert "final values at t = 1.5 s" in out


# ------------------------------------------------------------- overrides, swaps
def test_a_connected_input_is_refused_naming_the_connection(system_ssp, tmp_path, capsys):
    rc, _, err = cli_run(capsys, system_ssp, tmp_path, "--set", "Plant.v[1]=10",
                         "--stop-time", "0.01")
    assert rc == 2
    assert "Plant.v[1] is a connected input (fed by CurrentLoop.v[1])" in one_line(err)


@pytest.mark.parametrize("arg, message", [
    ("Controller=", "--replace 'Controller=': write COMP=FILE"),
    ("Controller=missing.fmu", "--replace Controller=missing.fmu: no FMU file 'missing.fmu'"),
])
def test_a_bad_replacement_is_refused(system_ssp, tmp_path, capsys, arg, message):
    rc, _, err = cli_run(capsys, system_ssp, tmp_path, "--replace", arg, "--stop-time", "0.01")
    assert rc == 2 and message in one_line(err)


def test_a_value_the_fmu_refuses_is_a_user_error(system_ssp, tmp_path, capsys):
    rc, _, err = cli_run(capsys, system_ssp, tmp_path, "--set", "Plant.M=-1",
                         "--stop-time", "0.01")
    assert rc == 2 and "override Plant.M = -1.0 refused" in one_line(err)
    rc, _, err = cli_run(capsys, system_ssp, tmp_path, "--set", "Plant.M=nan",
                         "--stop-time", "0.01")
    assert rc == 2 and "--set Plant.M=nan: not a finite number" in one_line(err)


def test_a_port_mismatch_is_one_line_per_problem(system_ssp, fmu_dir, tmp_path, capsys):
    rc, _, err = cli_run(capsys, system_ssp, tmp_path, "--replace",
                         f"Controller={fmu_dir / 'Plant.fmu'}", "--stop-time", "0.01")
    assert rc == 2 and "Traceback" not in err
    first, *rest = err.strip().splitlines()
    n = int(first.split()[1])
    assert first == f"maglev-cosim: {n} problems:" and n == len(rest) > 5
    for line in rest:
        assert line.startswith("  component Controller (Plant.fmu): ")
        assert line.count("component Controller") == 1


# --------------------------------------------------------------------- bad SSPs
def test_a_truncated_ssd_is_refused(ssp_folder, tmp_path, capsys):
    ssd = ssp_folder / "SystemStructure.ssd"
    ssd.write_bytes(ssd.read_bytes()[:700])
    rc, _, err = cli_run(capsys, ssp_folder, tmp_path / "o", "--stop-time", "0.01")
    assert rc == 2 and "SystemStructure.ssd: not well-formed XML" in one_line(err)


def test_an_ssp_that_is_not_a_zip_is_said_so(tmp_path, capsys):
    bad = tmp_path / "broken.ssp"
    bad.write_text("not a zip")
    rc, _, err = cli_run(capsys, bad, tmp_path / "o", "--stop-time", "0.01")
    assert rc == 2
    line = one_line(err)
    assert "broken.ssp: not an SSP archive" in line and "not found" not in line


def test_a_truncated_ssd_inside_an_ssp_is_refused(system_ssp, tmp_path, capsys):
    bad = tmp_path / "cut.ssp"
    with zipfile.ZipFile(system_ssp) as src, zipfile.ZipFile(bad, "w") as dst:
        for item in src.infolist():
            data = src.read(item)
            dst.writestr(item, data[:500] if item.filename.endswith(".ssd") else data)
    rc, _, err = cli_run(capsys, bad, tmp_path / "o", "--stop-time", "0.01")
    assert rc == 2 and "not well-formed XML" in one_line(err)


# ------------------------------------------------------------------ output paths
@pytest.mark.parametrize("where, message", [
    ("file", "exists and is not a folder"),
    ("file/sub", "cannot make the folder"),
    ("/proc/x", "cannot make the folder"),
])
def test_an_unusable_out_is_refused_before_the_run(system_ssp, tmp_path, capsys, monkeypatch,
                                                   where, message):
    (tmp_path / "file").write_text("x")
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sc, "run", lambda *a, **k: pytest.fail("it ran"))
    rc, out, err = cli_run(capsys, system_ssp, where, "--stop-time", "0.01")
    assert rc == 2 and message in one_line(err) and out == ""


@pytest.mark.parametrize("taken", ["lift.csv", "summary.json", "lift.png"])
def test_every_output_path_is_checked_before_the_run(system_ssp, tmp_path, capsys, monkeypatch,
                                                     taken):
    (tmp_path / "D" / taken).mkdir(parents=True)
    monkeypatch.setattr(sc, "run", lambda *a, **k: pytest.fail("it ran"))
    rc = cli.main(["run", "lift", "--ssp", str(system_ssp), "--out", str(tmp_path / "D"),
                   "--quiet", "--stop-time", "0.01"])
    err = capsys.readouterr().err
    assert rc == 2 and f"{tmp_path / 'D' / taken} is a folder" in one_line(err)


def test_the_csv_is_replaced_atomically(tmp_path, monkeypatch):
    from maglev_cosim.cosim import result as result_module

    rows = np.array([[0.0, 1.0], [0.1, 2.0], [0.2, 3.0]])
    res = Result(structured(["x"], set(), rows), {}, 0.0)
    path = tmp_path / "r.csv"
    path.write_text("the previous one\n")
    monkeypatch.setattr(result_module, "_CSV_ROWS", 1)
    monkeypatch.setattr(os, "replace", lambda *a: (_ for _ in ()).throw(OSError(28, "full")))
    with pytest.raises(OSError):
        res.to_csv(path)
    assert path.read_text() == "the previous one\n"
    assert list(tmp_path.iterdir()) == [path]  # no temporary file left
    monkeypatch.undo()
    res.to_csv(path)
    assert path.read_text().splitlines() == ["time,x", "0.0,1.0", "0.1,2.0", "0.2,3.0"]
    assert list(tmp_path.iterdir()) == [path]


# ------------------------------------------------------------------- broken pipe
@pytest.mark.slow
def test_piping_into_head_ends_quietly_and_loses_nothing(system_ssp, tmp_path):
    proc = subprocess.Popen([sys.executable, "-m", "maglev_cosim.ems.cli", "run", "lift",
                             "--no-plot", "--quiet", "--stop-time", "0.05", "--ssp",
                             str(system_ssp), "--out", "o"], cwd=tmp_path,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    first = proc.stdout.readline()
    proc.stdout.close()  # like `head -1`
    err = proc.stderr.read().decode()
    rc = proc.wait(timeout=60)
    assert first.startswith(b"lift: ")
    assert rc in (0, 141) and "Traceback" not in err and "BrokenPipe" not in err, err
    _, rows = read_csv(tmp_path / "o" / "lift.csv")
    assert rows[-1][0] == pytest.approx(0.05)
    assert json.loads((tmp_path / "o" / "summary.json").read_text())["complete"] is True


def test_a_closed_stdout_in_another_command_exits_quietly(monkeypatch, capsys):
    def broken(*a, **k):
        raise BrokenPipeError

    monkeypatch.setattr(cli, "list_scenarios", broken)
    monkeypatch.setattr(cli, "_stdout_to_devnull", lambda: None)
    assert cli.main(["scenarios"]) == 141
    assert capsys.readouterr().err == ""


# ------------------------------------------------------------------------ Ctrl-C
@pytest.mark.slow
def test_ctrl_c_writes_the_rows_so_far(system_ssp, tmp_path):
    out = tmp_path / "D"
    proc = subprocess.Popen([sys.executable, "-m", "maglev_cosim.ems.cli", "run", "lift",
                             "--stop-time", "3", "--out", str(out), "--no-plot", "--ssp",
                             str(system_ssp)], cwd=tmp_path, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stderr.readline()
        assert line.startswith("  t = "), line  # a progress line: it is running
        proc.send_signal(signal.SIGINT)
        stdout, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "fmi2DoStep" not in err
    said = [x for x in err.splitlines() if x.startswith("maglev-cosim")]
    assert len(said) == 1 and "interrupted by the user" in said[0], err
    header, rows = read_csv(out / "lift.csv")
    assert header[:2] == ["time", "Plant.z"] and all(len(r) == len(header) for r in rows)
    assert 0 < rows[-1][0] < 3.0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] is False and summary["passed"] is False
    assert summary["stopped"]["reason"] == "interrupted by the user"
    assert 0 < summary["stopped"]["time_reached"] < 3.0
    assert summary["settings"]["stop_time"] == summary["stopped"]["time_reached"]
    assert summary["settings"]["stop_time_requested"] == pytest.approx(3.0)


def test_sigint_stops_the_run_at_the_next_base_step(system_ssp, monkeypatch, python_loop):
    """In process: the master's handler turns SIGINT into a stop, frees the FMUs and keeps
    the rows; the previous handler is back afterwards."""
    real, calls = ports.Port.step, [0]

    def step(self, t, dt):
        calls[0] += 1
        if calls[0] == 300:
            os.kill(os.getpid(), signal.SIGINT)
        real(self, t, dt)

    monkeypatch.setattr(ports.Port, "step", step)
    before = signal.getsignal(signal.SIGINT)
    sim = Simulation(system_ssp)
    with pytest.raises(RunInterrupted) as info:
        sim.run(stop_time=0.1, record=["Plant.z"], output_interval=1e-4)
    exc = info.value
    assert signal.getsignal(signal.SIGINT) is before
    assert exc.reason == "interrupted by the user" and 0 < exc.time_reached < 0.01
    assert exc.result["time"][-1] <= exc.time_reached and not exc.result.complete
    assert all(c.inst is None for c in sim.comps.values())  # freed
    monkeypatch.undo()
    assert sim.run(stop_time=0.002, record=["Plant.z"])["time"][-1] == pytest.approx(0.002)


def test_ctrl_c_in_process_exits_130_with_the_rows(system_ssp, tmp_path, capsys, monkeypatch,
                                                   python_loop):
    real, calls = ports.Port.step, [0]

    def step(self, t, dt):
        calls[0] += 1
        if calls[0] > 500:
            raise KeyboardInterrupt
        real(self, t, dt)

    monkeypatch.setattr(ports.Port, "step", step)
    rc, _, err = cli_run(capsys, system_ssp, tmp_path, "--stop-time", "1")
    assert rc == 130
    assert "interrupted by the user" in one_line(err)
    _, rows = read_csv(tmp_path / "lift.csv")
    assert rows and rows[-1][0] < 1.0
    assert json.loads((tmp_path / "summary.json").read_text())["complete"] is False


# ------------------------------------------------------------------ an FMU failing
def test_an_fmu_failing_mid_run_keeps_the_rows_and_names_it(system_ssp, tmp_path, capsys):
    path = tmp_path / "bad.toml"
    path.write_text(textwrap.dedent("""
        description = "an event the plant refuses mid-run"
        stop_time = 0.02
        [[events]]
        time = 0.005
        target = "Plant.m_load"
        value = -1e6
    """))
    rc = cli.main(["run", str(path), "--ssp", str(system_ssp), "--out", str(tmp_path / "o"),
                   "--quiet", "--no-plot"])
    err = capsys.readouterr().err
    assert rc == 1
    line = one_line(err)
    assert "component Plant" in line and "m_load = -1000000.0 kg must be >= 0" in line
    _, rows = read_csv(tmp_path / "o" / "bad.csv")
    assert rows[-1][0] == pytest.approx(0.005) and len(rows) == 26
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert summary["complete"] is False
    assert summary["stopped"]["component"] == "Plant"
    assert "the FMU said" in summary["stopped"]["message"]
    assert summary["stopped"]["time_reached"] == pytest.approx(0.005)


def test_run_failed_carries_the_result(system_ssp):
    sim = Simulation(system_ssp)
    from maglev_cosim.cosim.signals import Event

    with pytest.raises(RunFailed) as info:
        sim.run(stop_time=0.01, record=["Plant.z"],
                events=[Event(0.002, "Plant", "m_load", -5.0)])
    assert info.value.component == "Plant" and len(info.value.result.data) > 1


# ------------------------------------------------------------- missing engines
@pytest.mark.parametrize("engine, module, how", [
    ("libcosim", "libcosimpy", 'pip install -e ".[engines]"'),
    ("ecos", "ecospy", "libtbb12"),
])
def test_a_missing_engine_says_how_to_install_it_before_the_run(system_ssp, tmp_path, capsys,
                                                                monkeypatch, engine, module,
                                                                how):
    monkeypatch.setitem(sys.modules, module, None)  # its import fails
    monkeypatch.setattr(sc, "run", lambda *a, **k: pytest.fail("it ran"))
    rc, out, err = cli_run(capsys, system_ssp, tmp_path, "--engine", engine)
    assert rc == 2
    line = one_line(err)
    assert f"{engine} needs the package {module}" in line and how in line
    assert out == ""
    assert engines.engine_available(engine) == line.removeprefix("maglev-cosim: ")


# ---------------------------------------------------------- external engines
@pytest.mark.engines
@pytest.mark.parametrize("engine", ["libcosim", "ecos"])
def test_external_engines_keep_the_contract(system_ssp, tmp_path, capsys, engine):
    rc = cli.main(["run", "lift", "--ssp", str(system_ssp), "--out", str(tmp_path),
                   "--no-plot", "--stop-time", "0.0102", "--output-interval", "0.001",
                   "--engine", engine])
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    progress = [x for x in cap.err.splitlines() if x.startswith("  t = ")]
    assert progress[0] == "  t = 0.000 / 0.010 s" and progress[-1] == "  t = 0.010 / 0.010 s"
    _, rows = read_csv(tmp_path / "lift.csv")
    assert rows[-1][0] == pytest.approx(0.0102)
    assert rows[-2][0] == pytest.approx(0.010)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["settings"]["engine"] == engine and summary["settings"]["mode"] is None
    assert summary["settings"]["stop_time"] == pytest.approx(0.0102)
    assert f"engine {engine}" in cap.out and "mode" not in cap.out.splitlines()[1]


# ------------------------------------------------------------ titles, summaries
def test_titles_and_headers_say_what_ran(system_ssp, tmp_path, capsys):
    rc, out, _ = cli_run(capsys, system_ssp, tmp_path, "--stop-time", "0.01", "--set",
                         "Plant.M=210", "--step", "Controller=4e-4", "--mode", "ecos")
    assert rc == 0
    header = out.splitlines()[1]
    assert "engine internal, mode ecos" in header and "Plant.M=210" in header
    assert "steps Controller=0.0004" in header
    assert "for 0 to 0.01 s" in out
    outcome = sc.run(sc.find("lift"), ssp=system_ssp, overrides={"Plant.M": 210.0},
                     stop_time=0.01, mode="ecos")
    args = cli._Parser().parse_known_args([])[0]
    args.step = []
    title = cli._title(outcome, args)
    assert title == "lift | engine internal, mode ecos | Plant.M=210 | 0 to 0.01 s"
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["settings"]["overrides"] == {"Plant.M": 210.0}
    assert summary["settings"]["mode"] == "ecos" and summary["settings"]["stop_time"] == 0.01


@pytest.mark.engines
def test_ctrl_c_during_an_external_engine_is_an_interruption(system_ssp, tmp_path, capsys,
                                                             monkeypatch):
    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(engines.subprocess, "run", interrupted)
    rc, _, err = cli_run(capsys, system_ssp, tmp_path, "--engine", "libcosim",
                         "--stop-time", "0.01")
    assert rc == 130 and "interrupted by the user" in one_line(err)
    header, rows = read_csv(tmp_path / "lift.csv")
    assert header[0] == "time" and rows == []
    assert json.loads((tmp_path / "summary.json").read_text())["complete"] is False


@pytest.mark.engines
def test_an_external_engine_failing_is_said_in_one_line(system_ssp, tmp_path, capsys,
                                                        monkeypatch):
    def failing(cmd, **k):
        return subprocess.CompletedProcess(cmd, 1, "", "Traceback (most recent call last):\n"
                                           '  File "x", line 1\nRuntimeError: ecos: boom\n')

    monkeypatch.setattr(engines.subprocess, "run", failing)
    rc, _, err = cli_run(capsys, system_ssp, tmp_path, "--engine", "ecos", "--stop-time", "0.01")
    assert rc == 1
    assert "ecos failed (exit 1): RuntimeError: ecos: boom" in one_line(err)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["complete"] is False and summary["stopped"]["reason"] == "ecos failed"


# ---------------------------------------------------------- found by the hardening
@pytest.mark.slow
def test_one_sensor_bank_with_a_lag_does_not_hang(system_ssp, tmp_path):
    try:
        proc = subprocess_cli(["run", "lift", "--ssp", str(system_ssp), "--out", "o",
                               "--quiet", "--no-plot", "--stop-time", "0.002", "--set",
                               "Plant.gap_sensor_T=1e-4"], tmp_path, timeout=15)
    except subprocess.TimeoutExpired:
        pytest.fail("no answer within 15 s")
    assert proc.returncode == 0, proc.stderr


def test_a_step_hint_too_long_for_the_base_step_is_an_ssp_error(ssp_folder):
    from maglev_cosim.cosim import ssp
    from maglev_cosim.errors import SspError

    ssd = ssp_folder / "SystemStructure.ssd"
    ssd.write_text(ssd.read_text().replace('StepSizeHint value="5e-05"',
                                           'StepSizeHint value="1e308"', 1))
    with pytest.raises(SspError):
        ssp.read(ssp_folder)


def test_an_unexpected_error_is_still_one_line(ssp_folder, tmp_path, capsys):
    ssd = ssp_folder / "SystemStructure.ssd"
    ssd.write_text(ssd.read_text().replace('StepSizeHint value="5e-05"',
                                           'StepSizeHint value="1e308"', 1))
    rc, _, err = cli_run(capsys, ssp_folder, tmp_path / "o", "--stop-time", "0.01")
    assert rc in (1, 2)
    one_line(err)
