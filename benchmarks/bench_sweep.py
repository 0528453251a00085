"""Sweep throughput on Dask with 1 and 2 workers side by side, and the per-run overhead.

Runs the lift for --stop seconds at --runs values of Plant.M (the Python FMU set,
internal master) through `maglev_cosim.ems.sweep.execute` on a LocalCluster of one
single-threaded worker process, then of two, and prints for each:

* throughput: runs per hour over the dispatch (cluster already up; it includes each
  worker's one build of its system, the task traffic and the table writes);
* the per-run overhead, as a share of a run's whole cost: inside the worker
  (`wall_s - sim_s`: setting the parameters, instantiating and freeing the FMUs (the
  reset), the metrics, the first build) and around it (scheduling and transfer: the
  gaps between the runs of the worker that finished last, per run);
* apart from it, the share of worker time left idle at the end (a worker done while
  another still runs its last runs: it shrinks as the sweep grows);
* the ratio of the two throughputs (target >= 1.7 on 2 cores), and the overhead
  (target < 5 % of a run's wall time).

This machine is shared: the CPU time other processes took during each measurement is
printed beside it (as cores busy), since it comes straight off the speed-up.

  python benchmarks/bench_sweep.py [--runs 16] [--stop 0.5] [--workers 1 2]
"""

from __future__ import annotations

import argparse
import logging
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from maglev_cosim.ems import sweep  # noqa: E402


def busy_seconds() -> float:
    import psutil

    t = psutil.cpu_times()
    return t.user + t.nice + t.system + getattr(t, "irq", 0.0) + getattr(t, "softirq", 0.0)


def tree_seconds(procs: list) -> float:
    total = 0.0
    for p in procs:
        try:
            c = p.cpu_times()
            total += c.user + c.system
        except Exception:  # gone
            pass
    return total


def measure(plan: sweep.SweepPlan, workers: int, batch: int | None) -> dict:
    import psutil
    from distributed import Client, LocalCluster

    t0 = time.perf_counter()
    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                           dashboard_address=None, silence_logs=logging.ERROR)
    client = Client(cluster)
    startup = time.perf_counter() - t0
    me = psutil.Process()
    procs = [me, *me.children(recursive=True)]
    ours0, all0 = tree_seconds(procs), busy_seconds()
    try:
        with tempfile.TemporaryDirectory(prefix="bench_sweep_") as tmp:
            report = sweep.execute(plan, Path(tmp) / "out", client=client, batch=batch,
                                   progress=False, plots=False)
            rows = sweep.read_runs(Path(tmp) / "out" / "runs.csv")
        ours1, all1 = tree_seconds(procs), busy_seconds()
    finally:
        client.close()
        cluster.close()
    assert report.errors == 0 and report.done == len(plan.runs), report
    n = len(rows)
    sim = sum(float(r["sim_s"]) for r in rows)
    wall = sum(float(r["wall_s"]) for r in rows)
    busy: dict[str, list[float]] = {}  # worker -> its runs' wall times
    for r in rows:
        busy.setdefault(r["worker"], []).append(float(r["wall_s"]))
    top = max(busy.values(), key=sum)  # the worker that decided the elapsed time
    sched = (report.elapsed - sum(top)) / len(top)  # its gaps between runs, per run
    reset = (wall - sim) / n
    tail = sum(sum(top) - sum(b) for b in busy.values()) + (workers - len(busy)) * sum(top)
    return {"workers": workers, "runs": n, "startup": startup, "elapsed": report.elapsed,
            "per_hour": 3600.0 * n / report.elapsed, "sim": sim / n, "reset": reset,
            "sched": sched, "overhead": (reset + sched) / (sim / n + reset + sched),
            "tail": tail / (workers * report.elapsed),
            "others": max(0.0, (all1 - all0) - (ours1 - ours0)) / report.elapsed}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=16)
    ap.add_argument("--stop", type=float, default=0.5, help="simulated seconds per run")
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--batch", type=int, default=None, help="runs per task (default auto)")
    ap.add_argument("--ssp", type=Path, default=ROOT / "build" / "EMSVehicle.ssp")
    args = ap.parse_args()
    if not args.ssp.exists():
        subprocess.run([sys.executable, str(ROOT / "build_fmus.py")], check=True)
    plan = sweep.plan_sweep("lift", ssp=args.ssp, vary=[f"Plant.M=190:230:{args.runs}"],
                            stop_time=args.stop)
    # one run in this process first: a run's time with no cluster around it
    alone = sweep.run_one(plan.task, 0, plan.runs[0])  # builds the system
    alone = sweep.run_one(plan.task, 0, plan.runs[0])
    print(f"lift to {args.stop:g} s, {args.runs} runs (Plant.M 190..230 kg), "
          f"{os.cpu_count()} cores; one run alone in this process: {alone['wall_s']:.2f} s "
          f"({alone['sim_s']:.2f} s stepping)", flush=True)
    results = []
    for w in args.workers:
        print(f"  {w} worker(s) ...", file=sys.stderr, flush=True)
        results.append(measure(plan, w, args.batch))
    rows = [("workers", "{workers}"), ("cluster start [s]", "{startup:.1f}"),
            ("sweep elapsed [s]", "{elapsed:.1f}"), ("throughput [runs/h]", "{per_hour:.0f}"),
            ("stepping per run [s]", "{sim:.3f}"),
            ("reset, metrics per run [s]", "{reset:.3f}"),
            ("scheduling, transfer per run [s]", "{sched:.3f}"),
            ("per-run overhead share", "{overhead:.1%}"),
            ("idle at the end (share)", "{tail:.1%}"),
            ("other processes [cores busy]", "{others:.2f}")]
    print()
    for label, fmt in rows:
        print(f"{label:30s}" + "".join(f"{fmt.format(**r):>12s}" for r in results))
    if len(results) >= 2:
        a, b = results[0], results[-1]
        ratio = b["per_hour"] / a["per_hour"]
        print(f"\nthroughput {b['workers']} vs {a['workers']} worker(s): {ratio:.2f}x "
              f"(target >= 1.7x on 2 cores)")
    worst = max(r["overhead"] for r in results)
    print(f"per-run overhead (scheduling, reset, transfer, metrics): at most {worst:.1%} of "
          "a run's wall time (target < 5 %)")
    if any(r["others"] > 0.2 for r in results):
        print("note: other processes kept the cores busy during the measurement (last row); "
              "the speed-up shrinks by what they took")
    return 0


if __name__ == "__main__":
    sys.exit(main())
