"""maglev-cosim: run co-simulation scenarios of the EMS vehicle.

  maglev-cosim scenarios                      # the scenario library
  maglev-cosim run lift                       # the paper's lift on build/EMSVehicle.ssp
  maglev-cosim run payload-drop --engine libcosim
  maglev-cosim run my_scenario.toml --set Plant.M=220 --step Controller=4e-4
  maglev-cosim run --all --out report/        # the library, with report.md
  maglev-cosim export force-step pkg/         # .ssp + libcosim scenario, standalone
  maglev-cosim compare --controller paper 2dof # the library with both controllers
  maglev-cosim design --out design/           # gains, margins, Bode/Nyquist, gains.ssv
  maglev-cosim run lift --parameters Controller=design/gains.ssv

Exit status: 0 the runs completed (with --check: and met every limit), 1 a run failed
(or, with --check, missed a limit), 2 the input cannot be used (the message says why).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from ..cosim.engines import ENGINES
from ..cosim.master import MODES
from ..errors import MaglevError, UserError
from .system import MODEL_COPIES, SYSTEM_NAME

DEFAULT_SSP = Path("build") / f"{SYSTEM_NAME}.ssp"


def _pairs(items: list[str], what: str, convert: type = float) -> dict:
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key or not value:
            raise UserError(f"{what} {item!r}: write NAME=VALUE")
        try:
            out[key] = convert(value)
        except ValueError:
            raise UserError(f"{what} {item!r}: {value!r} is not a number") from None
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


def _title(outcome: object, args: argparse.Namespace) -> str:
    s = outcome.settings
    parts = [outcome.scenario.name, f"engine {s['engine']}"]
    if s.get("mode") and s["mode"] != "default":
        parts.append(f"mode {s['mode']}")
    if s["overrides"]:
        parts.append(", ".join(f"{k}={v:g}" for k, v in s["overrides"].items()))
    parts.append(f"0 to {s['stop_time']:g} s")
    return " | ".join(parts)


def _metric_lines(metrics: dict[str, dict]) -> list[str]:
    lines = []
    for label, m in metrics.items():
        lim = []
        if m["min"] is not None:
            lim.append(f">= {m['min']:.6g}")
        if m["max"] is not None:
            lim.append(f"<= {m['max']:.6g}")
        verdict = "" if m["pass"] is None else ("  pass" if m["pass"] else "  FAIL")
        value = "n/a" if m["value"] is None else f"{m['value']:.6g} {m['unit']}"
        lines.append(f"  {label:28s} {value}"
                     + (f"  (limit {' and '.join(lim)})" if lim else "") + verdict
                     + (f"  [{m['not_computed']}]" if "not_computed" in m else ""))
    return lines


def _run_one(scn: object, args: argparse.Namespace, out: Path) -> tuple[int, object]:
    from . import scenario as sc
    from .lift import lift_metrics
    from .plots import plot_figure6

    overrides = {}
    for item in args.parameters:
        comp, sep, path = item.partition("=")
        if not sep or not comp or not path:
            raise UserError(f"--parameters {item!r}: write COMPONENT=FILE.ssv")
        from .design_report import read_gains

        try:
            values = read_gains(Path(path))
        except (OSError, ValueError) as exc:
            raise UserError(f"--parameters {item}: cannot read {path}: {exc}") from None
        overrides.update({f"{comp}.{k}": v for k, v in values.items()})
    overrides.update(_pairs(args.set, "--set"))
    step_sizes = _pairs(args.step, "--step")
    replace = _pairs(args.replace, "--replace", str)
    for key, value in replace.items():
        if not Path(value).is_file():
            raise UserError(f"--replace {key}={value}: no FMU file {value!r}")
    print(f"{scn.name}: {scn.description}")
    ssp = Path(args.ssp) if args.ssp else None
    print(f"  system {ssp or scn.system or DEFAULT_SSP}, engine {args.engine}"
          + (f", transfer mode {args.mode}" if args.engine == "internal" else ""))
    for line in _model_copy_warnings({**scn.parameters, **overrides}):
        print(f"  {line}", file=sys.stderr)
    outcome = sc.run(scn, ssp=ssp, engine=args.engine, overrides=overrides,
                     step_sizes=step_sizes, base_step=args.base_step, replace=replace,
                     mode=args.mode, stop_time=args.stop_time,
                     output_interval=args.output_interval,
                     progress=None if args.quiet else _progress)
    result = outcome.result
    csv_path = result.to_csv(out / f"{scn.name}.csv")
    if not math.isnan(outcome.target) and "Plant.gap[1]" in result.names:
        print(lift_metrics(result.data, outcome.target).text())
    if outcome.metrics:
        print("  metrics:")
        print("\n".join(_metric_lines(outcome.metrics)))
    print(f"  simulation loop {result.wall_seconds:.2f} s wall for "
          f"{outcome.settings['stop_time']:g} s; doStep calls: "
          + ", ".join(f"{k} {v}" for k, v in result.steps.items()))
    summary = out / "summary.json"
    summary.write_text(json.dumps(outcome.summary(), indent=2, default=float) + "\n")
    print(f"wrote {csv_path}")
    print(f"wrote {summary}")
    if not args.no_plot and "Plant.z" in result.names:
        png = plot_figure6(result.data, out / f"{scn.name}.png", _title(outcome, args))
        print(f"wrote {png}")
    return (1 if args.check and not outcome.passed else 0), outcome


def _report(outcomes: list[tuple[object, object]], out: Path) -> Path:
    lines = ["# Scenario report", "",
             "| scenario | metric | value | limit | result |", "|---|---|---|---|---|"]
    for scn, o in outcomes:
        if isinstance(o, str):
            lines.append(f"| {scn.name} | (run failed) | {o} | | **FAIL** |")
            continue
        if not o.metrics:
            lines.append(f"| {scn.name} | (no metrics) | | | |")
        for label, m in o.metrics.items():
            lim = " and ".join(x for x in (
                f">= {m['min']:.4g}" if m["min"] is not None else "",
                f"<= {m['max']:.4g}" if m["max"] is not None else "") if x)
            verdict = "" if m["pass"] is None else ("pass" if m["pass"] else "**FAIL**")
            value = "n/a" if m["value"] is None else f"{m['value']:.4g} {m['unit']}"
            lines.append(f"| {scn.name} | {label} | {value} | {lim} | {verdict} |")
    lines.append("")
    for scn, o in outcomes:
        if not isinstance(o, str):
            lines += [f"## {scn.name}", "", scn.description, "",
                      f"![{scn.name}]({scn.name}/{scn.name}.png)", ""]
    path = out / "report.md"
    path.write_text("\n".join(lines))
    return path


def run(args: argparse.Namespace) -> int:
    from . import scenario as sc

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise UserError(f"--out {out}: exists and is not a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"--out {out}: cannot make the folder ({exc.strerror})") from None
    if args.all:
        if args.scenario:
            raise UserError("give a scenario or --all, not both")
        rc, outcomes = 0, []
        for name in sc.library():
            scn = sc.find(name)
            (out / name).mkdir(exist_ok=True)
            try:
                code, o = _run_one(scn, args, out / name)
            except MaglevError as exc:
                print(f"maglev-cosim: {scn.name}: {exc}", file=sys.stderr)
                code, o = 1, str(exc).replace("|", "/")
            rc = max(rc, code)
            outcomes.append((scn, o))
        print(f"wrote {_report(outcomes, out)}")
        return rc
    if not args.scenario:
        raise UserError("name a scenario (maglev-cosim scenarios lists them) or give --all")
    code, _ = _run_one(sc.find(args.scenario), args, out)
    return code


def export(args: argparse.Namespace) -> int:
    """A scenario as a package libcosim runs on its own: DIR/NAME.ssp and DIR/NAME.json."""
    from ..cosim.engines import export_package
    from ..cosim.master import Simulation
    from . import scenario as sc

    scn = sc.find(args.scenario)
    dest = Path(args.dir)
    if dest.exists() and not dest.is_dir():
        raise UserError(f"{dest}: exists and is not a folder")
    overrides = {**scn.parameters, **_pairs(args.set, "--set")}
    system = Path(args.ssp) if args.ssp else (scn.system or DEFAULT_SSP)
    if not system.exists():
        raise UserError(f"{system} not found; build it first: python build_fmus.py")
    sim = Simulation(system, parameters=overrides)
    for e in scn.events:
        why = sim.check_drive(e.component, e.variable, "event", True)
        if why:
            raise UserError(f"{scn.where()}: {why}")
    ssp_path, scenario = export_package(sim, dest, scn.name, scn.stop_time, overrides, {},
                                        scn.events, scn.input_signals(sim), scn.description)
    print(f"wrote {ssp_path}")
    if scenario is not None:
        print(f"wrote {scenario}")
    ns = round(sim.base_step * 1e9)
    print(f"run it in libcosim: CosimExecution.from_ssp_file('{ssp_path}', step_size={ns}), "
          + (f"load {scenario.name} with a scenario manager, " if scenario else "")
          + f"then step to {scn.stop_time:g} s")
    return 0


STRUCTURES = {"paper": 0, "2dof": 1}


def design(args: argparse.Namespace) -> int:
    """The gains of the three loops and their exact sampled-data margins."""
    from ..model import params
    from .design_report import write_report

    vehicle, current_loop = dict(params.VEHICLE), dict(params.CURRENT_LOOP)
    for key, value in _pairs(args.set, "--set").items():
        comp, _, var = key.partition(".")
        target = {"Plant": vehicle, "Vehicle": vehicle, "CurrentLoop": current_loop}.get(comp)
        if target is None or var not in target:
            raise UserError(f"--set {key}: the design takes Plant.<{', '.join(vehicle)}> and "
                            f"CurrentLoop.<{', '.join(current_loop)}>")
        if not math.isfinite(value) or value <= 0:
            raise UserError(f"--set {key}={value!r}: must be a positive number")
        target[var] = value
    if args.ts is not None and not (math.isfinite(args.ts) and args.ts > 0):
        raise UserError(f"--ts {args.ts!r}: must be a positive number of seconds")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise UserError(f"--out {out}: exists and is not a folder")
    out.mkdir(parents=True, exist_ok=True)
    for path in write_report(out, vehicle, current_loop, args.ts):
        print(f"wrote {path}")
    print((out / "design.md").read_text())
    return 0


def compare(args: argparse.Namespace) -> int:
    """The scenario library (or some of it) with each controller structure: one table,
    overlaid figures."""
    from . import scenario as sc
    from .plots import plot_overlay

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    names = args.scenarios.split(",") if args.scenarios else list(sc.library())
    for c in args.controller:
        if c not in STRUCTURES:
            raise UserError(f"--controller {c!r}: one of {', '.join(STRUCTURES)}")
    rows, rc = [], 0
    for name in names:
        scn = sc.find(name)
        runs = {}
        for c in args.controller:
            print(f"{scn.name} with the {c} controller", file=sys.stderr, flush=True)
            try:
                runs[c] = sc.run(scn, ssp=Path(args.ssp) if args.ssp else None,
                                 overrides={"Controller.structure": STRUCTURES[c]},
                                 stop_time=args.stop_time)
            except MaglevError as exc:
                print(f"maglev-cosim: {scn.name} ({c}): {exc}", file=sys.stderr)
                rc = 1
        if not runs:
            continue
        png = plot_overlay({c: o.result.data for c, o in runs.items()},
                           out / f"{scn.name}.png", f"{scn.name}: " + " vs ".join(runs))
        labels = list(next(iter(runs.values())).metrics)
        for label in labels:
            cells = []
            for c in args.controller:
                m = runs[c].metrics.get(label) if c in runs else None
                if m is None or m["value"] is None:
                    cells.append("n/a")
                else:
                    ok = "" if m["pass"] is None else (" ok" if m["pass"] else " FAIL")
                    cells.append(f"{m['value']:.4g} {m['unit']}{ok}")
            rows.append(f"| {scn.name} | {label} | " + " | ".join(cells) + " |")
        rows.append(f"| {scn.name} | figure | ![{scn.name}]({png.name}) |"
                    + " |" * (len(args.controller) - 1))
    head = ["# Controllers compared", "",
            "| scenario | metric | " + " | ".join(args.controller) + " |",
            "|---|---|" + "---|" * len(args.controller)]
    report = out / "compare.md"
    report.write_text("\n".join(head + rows) + "\n")
    print(f"wrote {report}")
    return rc


def list_scenarios(args: argparse.Namespace) -> int:
    from . import scenario as sc

    for name, path in sc.library().items():
        scn = sc.load(path)
        print(f"{name:22s} {scn.stop_time:5g} s  {scn.description}")
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="maglev-cosim", description=__doc__.splitlines()[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter,
                                 epilog="\n".join(__doc__.splitlines()[1:]))
    sub = ap.add_subparsers(dest="command", required=True)
    sub.add_parser("scenarios", help="list the scenario library")
    r = sub.add_parser("run", help="run a scenario (a library name or a .toml file)")
    r.add_argument("scenario", nargs="?", help="library name or path to a .toml file")
    r.add_argument("--all", action="store_true", help="run the whole library, write a report")
    r.add_argument("--check", action="store_true",
                   help="exit with status 1 when a scenario misses one of its limits")
    r.add_argument("--ssp", default=None,
                   help=f"system (.ssp or folder; default the scenario's, else {DEFAULT_SSP})")
    r.add_argument("--out", default="out", help="output folder for CSV, JSON and PNG")
    r.add_argument("--stop-time", type=float, default=None, help="seconds")
    r.add_argument("--output-interval", type=float, default=None, help="seconds")
    r.add_argument("--set", action="append", default=[], metavar="COMP.VAR=VALUE",
                   help="override a parameter or an unconnected input's start value")
    r.add_argument("--parameters", action="append", default=[], metavar="COMP=FILE.ssv",
                   help="a parameter set for a component (e.g. the gains `design` writes)")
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
    e = sub.add_parser("export", help="write a scenario as a standalone libcosim package")
    e.add_argument("scenario", help="library name or path to a .toml file")
    e.add_argument("dir", help="output folder: NAME.ssp and NAME.json")
    e.add_argument("--ssp", default=None, help=f"system (default {DEFAULT_SSP})")
    e.add_argument("--set", action="append", default=[], metavar="COMP.VAR=VALUE")
    c = sub.add_parser("compare", help="the scenario library with each controller structure")
    c.add_argument("--controller", nargs="+", default=["paper", "2dof"],
                   help="structures to compare (paper, 2dof)")
    c.add_argument("--scenarios", default=None, help="comma-separated names (default: all)")
    c.add_argument("--ssp", default=None, help=f"system (default {DEFAULT_SSP})")
    c.add_argument("--out", default="compare", help="output folder")
    c.add_argument("--stop-time", type=float, default=None, help="seconds")
    d = sub.add_parser("design", help="gains and exact sampled-data margins of the loops")
    d.add_argument("--out", default="design", help="output folder")
    d.add_argument("--set", action="append", default=[], metavar="Plant.VAR=VALUE",
                   help="a vehicle or current-loop parameter (Plant.M, CurrentLoop.Kp, ...)")
    d.add_argument("--ts", type=float, default=None, help="controller sample period [s]")
    args = ap.parse_args(argv)
    try:
        if args.command == "design":
            return design(args)
        if args.command == "compare":
            return compare(args)
        if args.command == "scenarios":
            return list_scenarios(args)
        if args.command == "export":
            return export(args)
        return run(args)
    except UserError as exc:
        print(f"maglev-cosim: {exc}", file=sys.stderr)
        return 2
    except MaglevError as exc:
        print(f"maglev-cosim: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
