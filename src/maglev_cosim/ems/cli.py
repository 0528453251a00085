"""maglev-cosim: run co-simulation scenarios of the EMS vehicle.

  maglev-cosim run lift                       # the paper's lift on build/EMSVehicle.ssp
  maglev-cosim run lift --set Plant.M=220 --step Controller=4e-4
  maglev-cosim run lift --replace Controller=MyController.fmu
  maglev-cosim run lift --engine libcosim     # the same .ssp through libcosim
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..cosim.engines import ENGINES
from ..cosim.master import MODES
from . import scenarios
from .system import MODEL_COPIES, SYSTEM_NAME


def _pairs(items: list[str], what: str, convert: type = float) -> dict:
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise SystemExit(f"maglev-cosim: {what} {item!r}: write NAME=VALUE")
        try:
            out[key] = convert(value)
        except ValueError:
            raise SystemExit(f"maglev-cosim: {what} {item!r}: {value!r} is not a number") \
                from None
    return out


def _progress(t: float, stop: float) -> None:
    print(f"  t = {t:.3f} / {stop:.3f} s", file=sys.stderr, flush=True)


def _model_copy_warnings(overrides: dict[str, float]) -> list[str]:
    """A plant fact changed while the block that keeps its own model of it is not."""
    out = []
    for fact, copy in MODEL_COPIES.items():
        if fact in overrides and copy not in overrides:
            out.append(f"note: {fact} = {overrides[fact]!r} changes the plant only; "
                       f"{copy} (the controller's own model of it) stays as it was: "
                       f"--set {copy}=... to change it too")
    return out


def run(args: argparse.Namespace) -> int:
    from ..cosim.engines import run_engine
    from ..cosim.master import Simulation
    from ..errors import MaglevError, UserError

    scen = scenarios.SCENARIOS[args.scenario]
    overrides = {**scen.overrides, **_pairs(args.set, "--set")}
    step_sizes = _pairs(args.step, "--step")
    replace = _pairs(args.replace, "--replace", str)
    stop = args.stop_time if args.stop_time is not None else scen.stop_time
    ssp_path = Path(args.ssp)
    if not ssp_path.exists():
        print(f"maglev-cosim: {ssp_path} not found; build it first: python build_fmus.py",
              file=sys.stderr)
        return 2
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    print(f"{scen.name}: {scen.description}")
    print(f"  system {ssp_path}, engine {args.engine}"
          + (f", transfer mode {args.mode}" if args.engine == "internal" else ""))
    for line in _model_copy_warnings(overrides):
        print(f"  {line}", file=sys.stderr)
    try:
        sim = Simulation(ssp_path, parameters=overrides, step_sizes=step_sizes,
                         base_step=args.base_step, replace=replace,
                         mode=args.mode if args.engine == "internal" else "default")
        result = run_engine(args.engine, sim.system, stop_time=stop,
                            record=scenarios.LIFT_RECORD, output_interval=args.output_interval,
                            parameters=overrides, replace=replace, mode=args.mode,
                            progress=None if args.quiet else _progress, sim=sim)
    except UserError as exc:
        print(f"maglev-cosim: {exc}", file=sys.stderr)
        return 2
    except MaglevError as exc:
        print(f"maglev-cosim: {exc}", file=sys.stderr)
        return 1
    csv_path = result.to_csv(out / f"{scen.name}.csv")
    target = float(sim.start_value("Controller.z_cmd"))
    metrics = scenarios.lift_metrics(result.data, target)
    print(metrics.text())
    print(f"  simulation loop {result.wall_seconds:.2f} s wall for {stop:g} s; "
          f"doStep calls: " + ", ".join(f"{k} {v}" for k, v in result.steps.items()))
    print(f"wrote {csv_path}")
    if not args.no_plot:
        png = scenarios.plot_figure6(result.data, out / f"{scen.name}.png",
                                     f"{scen.description.split(':')[0]} ({args.engine})")
        print(f"wrote {png}")
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="maglev-cosim", description=__doc__.splitlines()[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter,
                                 epilog="\n".join(__doc__.splitlines()[1:]))
    sub = ap.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run", help="run a scenario")
    r.add_argument("scenario", choices=sorted(scenarios.SCENARIOS))
    r.add_argument("--ssp", default=str(Path("build") / f"{SYSTEM_NAME}.ssp"),
                   help="system (.ssp or folder)")
    r.add_argument("--out", default="out", help="output folder for the CSV and PNG")
    r.add_argument("--stop-time", type=float, default=None, help="seconds")
    r.add_argument("--output-interval", type=float, default=2e-4, help="seconds")
    r.add_argument("--set", action="append", default=[], metavar="COMP.VAR=VALUE",
                   help="override a parameter or an unconnected input's start value")
    r.add_argument("--step", action="append", default=[], metavar="COMP=SECONDS",
                   help="a component's step size")
    r.add_argument("--base-step", type=float, default=None, help="seconds")
    r.add_argument("--replace", action="append", default=[], metavar="COMP=FMU",
                   help="run another FMU in a component's place")
    r.add_argument("--engine", choices=ENGINES, default="internal")
    r.add_argument("--mode", choices=MODES, default="default",
                   help="transfer mode of the internal orchestrator")
    r.add_argument("--no-plot", action="store_true")
    r.add_argument("--quiet", action="store_true", help="no progress lines")
    args = ap.parse_args(argv)
    return run(args)


if __name__ == "__main__":
    sys.exit(main())
