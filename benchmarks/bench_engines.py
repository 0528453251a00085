"""Wall time of the lift in the three engines on the same .ssp, side by side.

Prints, as medians over --repeat runs (these machines are noisy: read the ratios):

* the simulation loop's wall seconds per simulated second, for the internal
  orchestrator, libcosim and ecos, all recording the same variables every 2e-4 s;
* whole-process seconds of `maglev-cosim run lift --engine E --no-plot`;
* the three plain modules in a closed loop without FMI;
* the FMI calls per simulated second the internal orchestrator makes, their measured
  cost per call, and the floor they set (the time spent inside them), against which
  the orchestrator's own overhead is the rest of its loop time.

  python benchmarks/bench_engines.py [--repeat 5] [--ssp build/EMSVehicle.ssp]
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from maglev_cosim.cosim.engines import ENGINES, run_engine  # noqa: E402
from maglev_cosim.cosim.master import Simulation  # noqa: E402
from maglev_cosim.ems import lift as scenarios  # noqa: E402
from maglev_cosim.ems.closed_loop import simulate  # noqa: E402

STOP = 1.5


def median(xs: list[float]) -> float:
    return statistics.median(xs)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--ssp", type=Path, default=ROOT / "build" / "EMSVehicle.ssp")
    args = ap.parse_args()
    if not args.ssp.exists():
        subprocess.run([sys.executable, str(ROOT / "build_fmus.py")], check=True)
    rec = scenarios.LIFT_RECORD

    loop = {e: [] for e in ENGINES}
    proc = {e: [] for e in ENGINES}
    plain = []
    for k in range(args.repeat):  # interleaved, so drifts in machine load hit all alike
        for e in ENGINES:
            r = run_engine(e, args.ssp, stop_time=STOP, record=rec, output_interval=2e-4)
            loop[e].append(r.wall_seconds / STOP)
        for e in ENGINES:
            with tempfile.TemporaryDirectory() as out:
                t = time.perf_counter()
                subprocess.run([sys.executable, "-m", "maglev_cosim.ems.cli", "run", "lift",
                                "--ssp", str(args.ssp), "--engine", e, "--no-plot", "--quiet",
                                "--out", out], check=True, capture_output=True)
                proc[e].append(time.perf_counter() - t)
        t = time.perf_counter()
        simulate(STOP, record_every=4)
        plain.append((time.perf_counter() - t) / STOP)
        print(f"run {k + 1}/{args.repeat} done", file=sys.stderr, flush=True)

    print(f"\nlift, {STOP} s simulated, {args.repeat} runs each, medians\n")
    print(f"{'':28s}{'internal':>10s}{'libcosim':>10s}{'ecos':>10s}")
    print(f"{'loop s per simulated s':28s}" + "".join(f"{median(loop[e]):10.3f}" for e in ENGINES))
    print(f"{'whole process s':28s}" + "".join(f"{median(proc[e]):10.3f}" for e in ENGINES))
    li, pi = median(loop["internal"]), median(proc["internal"])
    print(f"{'loop ratio to internal':28s}" + "".join(f"{median(loop[e]) / li:10.2f}"
                                                     for e in ENGINES))
    print(f"{'process ratio to internal':28s}" + "".join(f"{median(proc[e]) / pi:10.2f}"
                                                        for e in ENGINES))
    print(f"\nplain modules, no FMI: {median(plain):.3f} s per simulated s "
          f"(internal orchestrator / plain = {li / median(plain):.2f})")

    timed = Simulation(args.ssp).run(STOP, record=rec, output_interval=2e-4, time_calls=True)
    print("\nFMI calls of the internal orchestrator (instrumented run):")
    print(f"  {'component':12s}{'function':16s}{'calls/sim s':>12s}{'us/call':>10s}")
    floor = 0.0
    for (comp, fn), (n, sec) in sorted(timed.call_times.items()):
        if n:
            floor += sec
            print(f"  {comp:12s}{fn:16s}{n / STOP:12.0f}{sec / n * 1e6:10.2f}")
    floor /= STOP
    print(f"  floor (time inside FMI calls): {floor:.3f} s per simulated s; "
          f"uninstrumented loop / floor = {li / floor:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
