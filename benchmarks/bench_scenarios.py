"""What a scenario's events and signals cost: the same run with and without them.

Runs the lift for --stop seconds on the internal master, interleaved, --repeat times:
(a) as it is, (b) with a busy scenario on top: a noise signal on F_ext, a sine on
T_alpha and a table on T_beta (set at every plant step, 20 kHz), sines on the
controller's roll and pitch commands (5 kHz), and 50 events on a tunable controller
gain.  The inputs are tiny, so the physics is the same run; the difference is the
scenario machinery.  (Rail signals are left out on purpose: a moving rail under a
vehicle resting on its skids makes the plant re-solve its contacts every step, which
is physics, not scenario overhead.)  Prints the
medians of the loop time per simulated second and their ratio (target: under 5 %).

  python benchmarks/bench_scenarios.py [--repeat 5] [--stop 1.5]
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from maglev_cosim.cosim.master import Simulation  # noqa: E402
from maglev_cosim.cosim.signals import Event, InputSignal, Noise, Sine, Table  # noqa: E402
from maglev_cosim.ems.lift import LIFT_RECORD  # noqa: E402


def busy(stop: float) -> tuple[list, list]:
    signals = [InputSignal("Plant", "F_ext", Noise(1e-6, 200.0, 5e-5, seed=1)),
               InputSignal("Plant", "T_alpha", Sine(1e-6, 3.0)),
               InputSignal("Plant", "T_beta", Table([0.0, stop / 2, stop], [0.0, 1e-6, 0.0])),
               InputSignal("Controller", "alpha_cmd", Sine(1e-12, 2.0)),
               InputSignal("Controller", "beta_cmd", Sine(1e-12, 5.0))]
    kp = 0.0  # filled in by the caller from the SSP's value
    events = [Event(stop * k / 50, "Controller", "Kp_z", kp) for k in range(50)]
    return events, signals


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--stop", type=float, default=1.5)
    ap.add_argument("--ssp", type=Path, default=ROOT / "build" / "EMSVehicle.ssp")
    args = ap.parse_args()
    if not args.ssp.exists():
        subprocess.run([sys.executable, str(ROOT / "build_fmus.py")], check=True)
    sim = Simulation(args.ssp)
    kp = float(sim.start_value("Controller.Kp_z"))
    events, signals = busy(args.stop)
    events = [Event(e.time, e.component, e.variable, kp) for e in events]
    plain, driven = [], []
    for k in range(args.repeat):  # interleaved: machine load drifts hit both alike
        r = sim.run(args.stop, record=LIFT_RECORD, output_interval=2e-4)
        plain.append(r.wall_seconds / args.stop)
        r = sim.run(args.stop, record=LIFT_RECORD, output_interval=2e-4, events=events,
                    signals=signals)
        driven.append(r.wall_seconds / args.stop)
        print(f"run {k + 1}/{args.repeat} done", file=sys.stderr, flush=True)
    a, b = statistics.median(plain), statistics.median(driven)
    print(f"\nlift, {args.stop} s simulated, {args.repeat} interleaved runs each, medians")
    print(f"  without events and signals   {a:.3f} s per simulated s")
    print(f"  5 signals, 50 events          {b:.3f} s per simulated s")
    print(f"  overhead                      {100 * (b / a - 1):+.1f} %  (target < 5 %)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
