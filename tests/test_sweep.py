"""Sweeps and Monte Carlo runs on Dask (maglev_cosim.ems.sweep).

The quick tests check the plan (parsing, names, values, draws, limits) and the table
without a cluster; the slow ones run short sweeps on LocalClusters of two worker
processes: the same metrics as the runs one by one, a worker killed mid-sweep, a sweep
interrupted and resumed, and the same table from one worker as from two.
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from maglev_cosim.ems import scenario as sc
from maglev_cosim.ems import sweep
from maglev_cosim.errors import UserError

SCENARIO = """
description = "a short lift for the sweep tests"
stop_time = 0.2

[metrics.current_peak]
metric = "current_peak"
max = 13.0

[metrics.gap_min]
metric = "gap_min"

[metrics.late_error]
metric = "gap_error_peak"
target = 5e-3
start = 0.15
max = 5e-3
"""
# 3 x 2 x 2 = 12 runs, both controller structures
GRID = ["--vary", "Plant.M=190:230:3", "--vary", "Plant.x_cg=-0.03:0.03:2",
        "--vary", "Controller.structure=0:1:2"]
SAMPLED = ["--sample", "Plant.x_cg=normal(0,0.02)", "--sample", "Plant.M=uniform(190,230)",
           "--samples", "6", "--seed", "7", "--lhs"]
NOT_TIMING = ("wall_s", "sim_s", "worker")


@pytest.fixture()
def scenario_file(tmp_path) -> Path:
    path = tmp_path / "short.toml"
    path.write_text(SCENARIO)
    return path


def command(argv: list[str]) -> int:
    """`maglev-cosim sweep ARGV` through a parser of its own, as cli.main runs it."""
    ap = argparse.ArgumentParser(prog="maglev-cosim")
    sub = ap.add_subparsers(dest="command", required=True)
    sweep.add_parser(sub)
    args = ap.parse_args(["sweep", *argv])
    try:
        return args.func(args)
    except UserError as exc:
        print(f"maglev-cosim: {exc}", file=sys.stderr)
        return 2


def refused(argv: list[str], capsys, *words: str) -> str:
    assert command(argv) == 2
    err = capsys.readouterr().err
    for w in words:
        assert w in err, err
    return err


@contextlib.contextmanager
def local_cluster(n: int):
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                      dashboard_address=None, silence_logs=logging.ERROR) as cluster, \
            Client(cluster) as client:
        yield cluster, client


# ------------------------------------------------------------------ the plan
def test_vary_is_inclusive_and_lists_work():
    a = sweep.parse_vary("Plant.M=180:260:9")
    assert a.values == [180.0 + 10.0 * k for k in range(9)]
    assert sweep.parse_vary("Plant.M=200,210.5").values == [200.0, 210.5]
    assert sweep.parse_vary("Plant.M=200:200:1").values == [200.0]


@pytest.mark.parametrize("item, words", [
    ("Plant.M", "COMPONENT.VARIABLE="),
    ("M=1:2:3", "not COMPONENT.VARIABLE"),
    ("Plant.M=1:2", "START:STOP:COUNT"),
    ("Plant.M=1:2:x", "whole number"),
    ("Plant.M=1:2:0", "between 1"),
    ("Plant.M=1:nan:3", "not finite"),
    ("Plant.M=a:2:3", "not a number"),
    ("Plant.M=1:2:1", "COUNT 1"),
    ("Plant.M=2:2:3", "identical"),
    ("Plant.M=1,1", "twice"),
])
def test_bad_vary_is_refused(item, words):
    with pytest.raises(sweep.SweepError, match=re.escape(words)):
        sweep.parse_vary(item)


@pytest.mark.parametrize("item, words", [
    ("Plant.x_cg=gauss(0,1)", "unknown distribution"),
    ("Plant.x_cg=normal(0)", "two numbers"),
    ("Plant.x_cg=normal(0,-1)", "SIGMA"),
    ("Plant.x_cg=uniform(1,1)", "A < B"),
    ("Plant.x_cg=uniform(0,inf)", "not finite"),
    ("Plant.x_cg=0.1", "normal(MU,SIGMA)"),
    ("Plant.x_cg=table(/no/such.csv)", "cannot read"),
])
def test_bad_sample_is_refused(item, words):
    with pytest.raises(sweep.SweepError, match=re.escape(words)):
        sweep.parse_sample(item)


def test_table_sample_reads_a_column(tmp_path):
    f = tmp_path / "m.csv"
    f.write_text("# masses\nM,other\n200,1\n\n215.5,2\n")
    assert sweep.parse_sample(f"Plant.M=table({f})").args == (200.0, 215.5)
    assert sweep.parse_sample(f"Plant.M=table({f},other)").args == (1.0, 2.0)
    with pytest.raises(sweep.SweepError, match="no column 'nope'"):
        sweep.parse_sample(f"Plant.M=table({f},nope)")
    f.write_text("200\nheavy\n")
    with pytest.raises(sweep.SweepError, match="data row 2"):
        sweep.parse_sample(f"Plant.M=table({f})")


def test_draws_are_the_seeds_and_lhs_stratifies():
    s = [sweep.parse_sample("Plant.M=uniform(0,10)"),
         sweep.parse_sample("Plant.x_cg=normal(0,0.02)")]
    a = sweep.draw(s, 50, seed=3, lhs=False)
    assert a == sweep.draw(s, 50, seed=3, lhs=False)
    assert a != sweep.draw(s, 50, seed=4, lhs=False)
    lhs = sweep.draw(s, 50, seed=3, lhs=True)
    assert lhs == sweep.draw(s, 50, seed=3, lhs=True)
    # one draw in each of the 50 equal strata of the uniform one
    assert sorted(int(x // 0.2) for x in lhs["Plant.M"]) == list(range(50))
    from scipy.stats import norm

    strata = sorted(int(norm.cdf(x / 0.02) * 50) for x in lhs["Plant.x_cg"])
    assert strata == list(range(50))


def test_plan_lists_the_grid_crossed_with_the_draws(system_ssp, scenario_file):
    plan = sweep.plan_sweep(str(scenario_file), ssp=system_ssp,
                            vary=["Controller.structure=0:1:2"],
                            sample=["Plant.x_cg=normal(0,0.02)"], samples=3, seed=1)
    assert len(plan.runs) == 6
    assert [r["Controller.structure"] for r in plan.runs] == [0, 0, 0, 1, 1, 1]
    assert all(isinstance(r["Controller.structure"], int) for r in plan.runs)
    draws = [r["Plant.x_cg"] for r in plan.runs]
    assert draws[:3] == draws[3:]  # the same draws at each grid point
    assert plan.columns == ["run", "Controller.structure", "Plant.x_cg", "current_peak",
                            "current_peak_pass", "gap_min", "late_error", "late_error_pass",
                            "result", "wall_s", "sim_s", "worker", "error"]


@pytest.mark.parametrize("args, words", [
    (["--vary", "Plant.nope=1:2:2"], ["Plant has no variable 'nope'"]),
    (["--vary", "Plant.MM=1:2:2"], ["did you mean Plant.M"]),
    (["--vary", "Nope.M=1:2:2"], ["no component 'Nope'"]),
    (["--vary", "Plant.z=1:2:2"], ["Plant.z is an output"]),
    (["--vary", "Controller.gap[1]=1:2:2"], ["connected input", "Plant.gap_meas[1]"]),
    (["--vary", "Controller.structure=0:1:3"], ["Integer", "0.5"]),
    (["--vary", "Plant.M=-10:200:3"], ["Plant.M", "must be > 0.0"]),
    (["--vary", "Plant.M=1:2:400", "--vary", "Plant.x_cg=0:1:400"],
     ["160000 runs", "more than 100000"]),
    (["--sample", "Controller.structure=uniform(0,1)"], ["Integer", "table()"]),
    (["--vary", "Plant.M=200:210:2", "--set", "Controller.structure=0.5"],
     ["Integer", "whole number"]),
    (["--vary", "Plant.M=200:210:2", "--step", "Nope=1e-4"], ["Nope"]),
    (["--sample", "Plant.M=normal(200,150)", "--samples", "50"], ["draw", "must be > 0.0"]),
    (["--vary", "Plant.M=1:2:2", "--set", "Plant.M=3"], ["already given by --set"]),
    (["--set", "Plant.M=3"], ["nothing to sweep"]),
    (["--vary", "Plant.M=200:210:2", "--samples", "3"], ["no --sample"]),
    (["--vary", "Plant.M=200:210:2", "--lhs"], ["--lhs"]),
    (["--vary", "Plant.M=200:210:2", "--set", "Plant.M_x=1"], ["--set Plant.M_x"]),
    (["--vary", "Plant.M=200:210:2", "--set", "Plant.M=x"], ["not a number"]),
    (["--vary", "Plant.M=200:210:2", "--stop-time", "-1"], ["--stop-time", "positive"]),
    (["--vary", "Plant.M=200:210:2", "--stop-time", "nan"], ["not finite"]),
    (["--vary", "Plant.M=200:210:2", "--workers", "0"], ["--workers", "between 1"]),
    (["--vary", "Plant.M=200:210:2", "--workers", "two"], ["--workers", "whole number"]),
    (["--vary", "Plant.M=200:210:2", "--samples", "1.5"], ["--samples"]),
    (["--vary", "Plant.M=200:210:2", "--seed", "-3"], ["--seed"]),
    (["--vary", "Plant.M=200:210:2", "--scheduler", "localhost"], ["tcp://HOST:PORT"]),
    (["--vary", "Plant.M=200:210:2", "--scheduler", "tcp://127.0.0.1:8786",
      "--workers", "2"], ["--workers and --scheduler"]),
])
def test_bad_input_is_refused_before_any_run(system_ssp, scenario_file, tmp_path, capsys,
                                             args, words):
    out = tmp_path / "out"
    refused([str(scenario_file), "--ssp", str(system_ssp), "--out", str(out), *args],
            capsys, *words)
    assert not out.exists()


def test_a_missing_system_or_scenario_is_refused(scenario_file, tmp_path, capsys):
    refused([str(scenario_file), "--ssp", str(tmp_path / "none.ssp"), "--vary",
             "Plant.M=200:210:2"], capsys, "not found")
    refused(["no-such-scenario", "--vary", "Plant.M=200:210:2"], capsys, "neither")


def test_a_stop_time_before_an_event_is_refused(system_ssp, tmp_path, capsys):
    refused(["payload-drop", "--ssp", str(system_ssp), "--stop-time", "1.0", "--out",
             str(tmp_path / "o"), "--vary", "Plant.M=200:210:2"], capsys,
            "Plant.m_load at 1.5 s is after it")


def test_a_sweep_that_does_not_fit_on_disk_is_refused(system_ssp, scenario_file, tmp_path,
                                                      capsys, monkeypatch):
    from collections import namedtuple

    usage = namedtuple("usage", "total used free")
    monkeypatch.setattr(sweep.shutil, "disk_usage", lambda p: usage(10**6, 10**6, 10**5))
    refused([str(scenario_file), "--ssp", str(system_ssp), "--out", str(tmp_path / "o"),
             "--vary", "Plant.M=200:210:2"], capsys, "needs about", "MB are free")


def test_notes_on_an_event_and_a_model_copy(system_ssp, tmp_path):
    f = tmp_path / "ev.toml"
    f.write_text('stop_time = 0.2\n[[events]]\ntime = 0.1\ntarget = "Plant.m_load"\n'
                 'value = 5.0\n')
    plan = sweep.plan_sweep(str(f), ssp=system_ssp,
                            vary=["Plant.m_load=0:10:2", "Plant.a=0.5,0.55"])
    text = " ".join(plan.notes)
    assert "Plant.m_load = 5.0 at 0.1 s" in text and "Controller.a_model" in text


# ------------------------------------------------------------ runs and table
def test_a_failed_run_is_a_row_and_the_worker_goes_on(system_ssp, scenario_file):
    """gap_min above gap_land passes each range but the FMU refuses it: an error row;
    the cached system then runs the next run exactly as a fresh one."""
    plan = sweep.plan_sweep(str(scenario_file), ssp=system_ssp,
                            vary=["Plant.gap_min=0.02,0.001"], stop_time=0.05)
    rows = sweep.run_batch(plan.task, list(enumerate(plan.runs)))
    assert "gap_min = 0.02 must be below gap_land" in rows[0]["error"]
    assert rows[0]["metrics"] == {} and rows[1]["error"] is None
    cells = sweep.row_cells(plan, rows[0])
    assert cells[plan.columns.index("result")] == "error"
    ref = sc.run(sc.load(scenario_file), ssp=system_ssp, overrides=plan.runs[1],
                 stop_time=0.05)
    assert rows[1]["metrics"] == {k: {"value": m["value"], "pass": m["pass"]}
                                  for k, m in ref.metrics.items()}
    assert sweep.cache_info()["builds"] >= 1


def test_an_existing_table_needs_resume_and_the_same_sweep(system_ssp, scenario_file,
                                                           tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    plan = sweep.plan_sweep(str(scenario_file), ssp=system_ssp, vary=["Plant.M=200:210:2"])
    row = {"run": 1, "params": {"Plant.M": 205.0}, "metrics": {}, "passed": True,
           "error": None, "sim_s": 1.0, "wall_s": 1.0, "worker": "w"}
    (out / "runs.csv").write_text(sweep._csv_line(plan.columns)
                                  + sweep._csv_line(sweep.row_cells(plan, row)))
    base = [str(scenario_file), "--ssp", str(system_ssp), "--out", str(out),
            "--vary", "Plant.M=200:210:2"]
    refused(base, capsys, "exists", "--resume")
    refused([*base, "--resume"], capsys, "run 1 has Plant.M = 205.0", "210.0")
    refused([*base[:-1], "Plant.x_cg=0,1", "--resume"], capsys, "other columns")


def test_summary_names_the_worst_case_and_its_command(system_ssp, scenario_file, tmp_path):
    plan = sweep.plan_sweep(str(scenario_file), ssp=system_ssp,
                            vary=["Plant.M=190:230:3"], sets={"Plant.y_cg": 0.01},
                            stop_time=0.2)
    rows = [{"run": k, "params": p, "values": {"current_peak": 12.0 + k, "gap_min": 0.007,
                                               "late_error": 1e-3},
             "passes": {"current_peak": 12.0 + k <= 13.0, "late_error": True},
             "result": "pass" if k < 2 else "fail", "error": "", "wall_s": 1.0}
            for k, p in enumerate(plan.runs)]
    text = sweep.write_summary(plan, rows, tmp_path, lost=[]).read_text()
    assert "2/3 = 66.7 %" in text
    assert "worst: 14 A (FAIL) in run 2: Plant.M = 230.0" in text
    assert (f"reproduce: maglev-cosim run {scenario_file} --ssp {system_ssp} --set "
            "Plant.y_cg=0.01 --set Plant.M=230.0 --stop-time 0.2") in text
    figs = sweep.write_figures(plan, rows, tmp_path)
    assert [f.name for f in figs] == ["metrics_vs_Plant.M.png"]


# ---------------------------------------------------------------- on Dask
@pytest.mark.slow
def test_a_sweep_on_two_workers_equals_the_runs_one_by_one(system_ssp, scenario_file,
                                                          tmp_path, capsys):
    out = tmp_path / "out"
    with local_cluster(2) as (cluster, client):
        rc = command([str(scenario_file), "--ssp", str(system_ssp), "--out", str(out),
                      *GRID, "--scheduler", cluster.scheduler_address, "--batch", "2"])
        info = client.run(sweep.cache_info)
    assert rc == 0, capsys.readouterr().err
    rows = sweep.read_runs(out / "runs.csv")
    assert [int(r["run"]) for r in rows] == list(range(12))
    # each worker process built its system once and ran its share on it
    assert sorted(i["builds"] for i in info.values()) == [1, 1]
    assert sum(i["runs"] for i in info.values()) == 12
    assert len({r["worker"] for r in rows}) == 2
    scn = sc.load(scenario_file)
    plan = sweep.plan_sweep(str(scenario_file), ssp=system_ssp, vary=GRID[1::2])
    for r, params in zip(rows, plan.runs, strict=True):
        assert r["error"] == ""
        assert {k: float(r[k]) for k in params} == params
        ref = sc.run(scn, ssp=system_ssp, overrides=params)
        for label, m in ref.metrics.items():
            got = r[label]
            assert (None if got == "" else float(got)) == m["value"], (params, label)
            if label in scn.limits:
                assert r[f"{label}_pass"] == {True: "pass", False: "fail", None: ""}[m["pass"]]
        assert r["result"] == ("pass" if ref.passed else "fail")
    assert (out / "pass_map.png").stat().st_size > 10_000
    summary = (out / "summary.txt").read_text()
    assert "12 of 12" in summary and "reproduce: maglev-cosim run" in summary


@pytest.mark.slow
def test_a_killed_worker_loses_and_duplicates_nothing(system_ssp, scenario_file, tmp_path):
    plan = sweep.plan_sweep(str(scenario_file), ssp=system_ssp, vary=GRID[1::2],
                            stop_time=0.1)
    killed = []
    with local_cluster(2) as (_, client):
        pids = client.run(os.getpid)

        def kill_one(row):
            if not killed:  # after its first result, this worker is in its next run
                addr = row["worker"].split()[0]
                os.kill(pids[addr], signal.SIGKILL)
                killed.append(addr)

        report = sweep.execute(plan, tmp_path / "out", client=client, batch=1,
                               progress=False, plots=False, on_row=kill_one)
    assert killed
    lines = (tmp_path / "out" / "runs.csv").read_text().splitlines()[1:]
    ids = [int(line.split(",")[0]) for line in lines]
    assert ids == list(range(12))  # every run exactly once
    rows = sweep.read_runs(tmp_path / "out" / "runs.csv")
    assert all(r["error"] == "" for r in rows)
    assert report.done == 12 and not report.lost and report.errors == 0


@pytest.mark.slow
def test_an_unreachable_scheduler_is_refused(system_ssp, scenario_file, tmp_path, capsys):
    import socket

    with socket.socket() as s:  # a loopback port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    refused([str(scenario_file), "--ssp", str(system_ssp), "--out", str(tmp_path / "o"),
             "--vary", "Plant.M=200:210:2", "--scheduler", f"tcp://127.0.0.1:{port}"],
            capsys, "cannot reach it")
    assert not (tmp_path / "o").exists()


def _rows_now(path: Path) -> int:
    try:
        return max(0, len(path.read_text().splitlines()) - 1)
    except FileNotFoundError:
        return 0


@pytest.mark.slow
def test_resume_after_sigint_completes_without_rerunning(system_ssp, scenario_file,
                                                         tmp_path):
    out = tmp_path / "out"
    argv = [sys.executable, "-m", "maglev_cosim.ems.sweep", str(scenario_file), "--ssp",
            str(system_ssp), "--out", str(out), *GRID, "--stop-time", "0.1",
            "--workers", "2", "--batch", "1", "--no-plot"]
    # in a session of its own, so that SIGINT goes to its process group as Ctrl-C in a
    # terminal does: the sweep and its worker processes
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    deadline = time.monotonic() + 120
    while _rows_now(out / "runs.csv") < 3 and time.monotonic() < deadline \
            and proc.poll() is None:
        time.sleep(0.1)
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "--resume" in err and "Traceback" not in err
    first = {r["run"]: r for r in sweep.read_runs(out / "runs.csv")}
    assert 3 <= len(first) < 12
    again = subprocess.run([*argv, "--resume"], capture_output=True, text=True, timeout=180)
    assert again.returncode == 0, again.stderr
    rows = sweep.read_runs(out / "runs.csv")
    assert [int(r["run"]) for r in rows] == list(range(12))
    for r in rows:
        if r["run"] in first:  # kept as it was, not run again
            assert r == first[r["run"]]
    resumed = [r for r in rows if r["run"] not in first]
    assert len(resumed) == 12 - len(first)


@pytest.mark.slow
def test_the_same_seed_gives_the_same_table_on_one_and_two_workers(system_ssp,
                                                                   scenario_file, tmp_path):
    tables = []
    for n in (1, 2):
        out = tmp_path / f"w{n}"
        assert command([str(scenario_file), "--ssp", str(system_ssp), "--out", str(out),
                        *SAMPLED, "--vary", "Controller.structure=0,1", "--stop-time",
                        "0.1", "--workers", str(n), "--quiet"]) == 0
        rows = sweep.read_runs(out / "runs.csv")
        tables.append([{k: v for k, v in r.items() if k not in NOT_TIMING} for r in rows])
        assert (out / "histograms.png").exists()
        assert len({r["worker"] for r in rows}) == n
    assert len(tables[0]) == 12
    assert tables[0] == tables[1]
