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
(or, with --check, missed a limit), 2 the input cannot be used (the message says why),
130 interrupted (Ctrl-C: the rows recorded so far are written, summary.json says
"complete": false).  The last CSV row is always the stop time, also when the run is
not a whole number of output intervals.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import sys
import tempfile
from pathlib import Path

from ..cosim.engines import ENGINES
from ..cosim.master import MODES, RunInterrupted
from ..errors import MaglevError, UserError
from .system import DEFAULT_SSP, MODEL_COPIES, NATIVE_SSP

EXIT_INTERRUPTED = 130  # 128 + SIGINT, as a shell reports it


class _Stopped(Exception):
    """A run that stopped early, its rows written and its one line said: exit `code`."""

    def __init__(self, code: int) -> None:
        super().__init__(code)
        self.code = code


class _Parser(argparse.ArgumentParser):
    """argparse with its errors in one line (the usage is in --help)."""

    def error(self, message: str) -> None:  # noqa: D102 - argparse's
        self.exit(2, f"{self.prog}: {message} (see {self.prog} --help)\n")


def _say(*args: object) -> None:
    """print to stdout; once stdout is a closed pipe (`| head`), the rest goes nowhere
    and the run goes on (its files are still written)."""
    try:
        print(*args, flush=True)
    except BrokenPipeError:
        _stdout_to_devnull()


def _stdout_to_devnull() -> None:
    # the Python documentation's "Note on SIGPIPE": nothing more to flush to the pipe
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):
        pass


def _pairs(items: list[str], what: str, convert: type = float, form: str = "NAME=VALUE") -> dict:
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key or not value:
            raise UserError(f"{what} {item!r}: write {form}")
        try:
            out[key] = convert(value)
        except ValueError:
            raise UserError(f"{what} {item!r}: {value!r} is not a number") from None
    return out


def _finite(values: dict[str, float], what: str) -> dict[str, float]:
    for key, value in values.items():
        if not math.isfinite(value):
            raise UserError(f"{what} {key}={value!r}: not a finite number")
    return values


def _maps(args: argparse.Namespace, replace: dict) -> dict | None:
    """--map for the replaced components (one replacement: it is that one's)."""
    from .swap import parse_map

    given = parse_map(args.map)
    if given is None:
        return None
    if len(replace) != 1:
        raise UserError("--map goes with exactly one --replace COMP=FILE.fmu")
    return {next(iter(replace)): given}


def _progress(t: float, stop: float) -> None:
    try:
        print(f"  t = {t:.3f} / {stop:.3f} s", file=sys.stderr, flush=True)
    except (BrokenPipeError, ValueError):
        pass


def _model_copy_warnings(overrides: dict[str, float]) -> list[str]:
    """A plant fact changed while the block that keeps its own model of it is not."""
    out = []
    for fact, copy in MODEL_COPIES.items():
        if fact in overrides and copy not in overrides:
            out.append(f"note: {fact} = {overrides[fact]!r} changes the plant only; "
                       f"{copy} (the controller's own model of it) stays as it was: "
                       f"--set {copy}=... to change it too")
    return out


def _what_ran(s: dict, steps: dict | None = None) -> list[str]:
    """The settings of a run that differ from the scenario's, for titles and headers."""
    parts = [f"engine {s['engine']}" + (f", mode {s['mode']}" if s.get("mode") else "")]
    if s.get("overrides"):
        parts.append(", ".join(f"{k}={v:g}" if isinstance(v, (int, float)) else f"{k}={v}"
                               for k, v in s["overrides"].items()))
    if steps:
        parts.append("steps " + ", ".join(f"{k}={v:g}" for k, v in steps.items()))
    if s.get("replace"):
        parts.append("replaced " + ", ".join(f"{k}={Path(v).name}"
                                             for k, v in s["replace"].items()))
    return parts


def _title(outcome: object, args: argparse.Namespace) -> str:
    s = outcome.settings
    steps = _pairs(args.step, "--step", form="COMP=SECONDS") if args.step else None
    parts = [outcome.scenario.name] + _what_ran(s, steps)
    end = s.get("time_reached", s["stop_time"]) if not outcome.complete else s["stop_time"]
    parts.append(f"{s.get('start_time', 0.0):g} to {end:g} s"
                 + ("" if outcome.complete else " (stopped early)"))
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


def _write(path: Path, text: str) -> None:
    """A text file written whole or not at all (a temporary file beside it, renamed)."""
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _check_outputs(folder: Path, paths: list[Path]) -> None:
    """Every file a run writes can be written: the folder takes a new file, and each path
    is absent or a regular file (replaced)."""
    try:
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as exc:
        raise UserError(f"--out {folder}: cannot write in it ({exc.strerror})") from None
    for path in paths:
        if path.is_dir():
            raise UserError(f"--out {folder}: {path} is a folder, where the run writes a file; "
                            "remove it or give another --out")
        if path.exists() and not path.is_file():
            raise UserError(f"--out {folder}: {path} exists and is not a regular file; "
                            "remove it or give another --out")


def _outputs(scn: object, args: argparse.Namespace, out: Path) -> list[Path]:
    paths = [out / f"{scn.name}.csv", out / "summary.json"]
    if not args.no_plot:
        paths.append(out / f"{scn.name}.png")
    return paths


def _run_one(scn: object, args: argparse.Namespace, out: Path) -> tuple[int, object]:
    from ..cosim.engines import engine_available
    from ..cosim.master import RunInterrupted, RunStopped
    from . import scenario as sc
    from .lift import lift_metrics

    missing = engine_available(args.engine)
    if missing:
        raise UserError(missing)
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
    overrides.update(_finite(_pairs(args.set, "--set", form="COMP.VAR=VALUE"), "--set"))
    step_sizes = _pairs(args.step, "--step", form="COMP=SECONDS")
    replace = _pairs(args.replace, "--replace", str, form="COMP=FILE")
    for key, value in replace.items():
        if not Path(value).is_file():
            raise UserError(f"--replace {key}={value}: no FMU file {value!r}")
    _check_outputs(out, _outputs(scn, args, out))
    _say(f"{scn.name}: {scn.description}")
    ssp = Path(args.ssp) if args.ssp else None
    asked = {"engine": args.engine, "mode": args.mode if args.engine == "internal" else None,
             "overrides": overrides, "replace": replace}
    _say(f"  system {ssp or scn.system or DEFAULT_SSP}, "
         + "; ".join(_what_ran(asked, step_sizes)))
    for line in _model_copy_warnings({**scn.parameters, **overrides}):
        print(f"  {line}", file=sys.stderr)
    csv_path, summary = out / f"{scn.name}.csv", out / "summary.json"
    try:
        outcome = sc.run(scn, ssp=ssp, engine=args.engine, overrides=overrides,
                         step_sizes=step_sizes, base_step=args.base_step, replace=replace,
                         mode=args.mode, stop_time=args.stop_time,
                         output_interval=args.output_interval,
                         progress=None if args.quiet else _progress, out=out,
                         maps=_maps(args, replace), strict=args.strict)
    except RunStopped as exc:  # the rows so far, and a summary that says so
        o = exc.outcome
        o.result.to_csv(csv_path)
        _write(summary, json.dumps(o.summary(), indent=2, default=float) + "\n")
        n = len(o.result.data)
        rows = (f"{n} row{'s' if n > 1 else ''} to t = {o.result.data['time'][-1]:g} s"
                if n else "no rows")
        print(f"maglev-cosim: {scn.name}: {exc}; wrote {csv_path} ({rows}) and {summary} "
              '("complete": false)', file=sys.stderr, flush=True)
        raise _Stopped(EXIT_INTERRUPTED if isinstance(exc, RunInterrupted) else 1) from None
    result = outcome.result
    result.to_csv(csv_path)
    if args.format == "mat":  # beside the CSV, for MATLAB and Simulink users
        from .swap import write_mat

        mat = write_mat(result.data, out / f"{scn.name}.mat", outcome.units)
        _say(f"wrote {mat}")
    if "Plant.gap[1]" not in result.names:  # not this vehicle: a generic summary
        _say("  final values: " + ", ".join(
            f"{n} = {result.data[n][-1]:.6g}" for n in result.names[1:13])
            + (", ..." if len(result.names) > 13 else ""))
    if not math.isnan(outcome.target) and "Plant.gap[1]" in result.names:
        _say(lift_metrics(result.data, outcome.target).text())
        _say(f"  (final values at t = {result.data['time'][-1]:g} s, the stop time)")
    if outcome.metrics:
        _say("  metrics:")
        _say("\n".join(_metric_lines(outcome.metrics)))
    _say(f"  simulation loop {result.wall_seconds:.2f} s wall for "
         f"{outcome.settings['start_time']:g} to {outcome.settings['stop_time']:g} s; "
         "doStep calls: " + ", ".join(f"{k} {v}" for k, v in result.steps.items()))
    _write(summary, json.dumps(outcome.summary(), indent=2, default=float) + "\n")
    _say(f"wrote {csv_path}")
    _say(f"wrote {summary}")
    if not args.no_plot and "Plant.z" in result.names:
        from .plots import plot_figure6  # (matplotlib: only when plotting)

        png = plot_figure6(result.data, out / f"{scn.name}.png", _title(outcome, args))
        _say(f"wrote {png}")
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


def _folder(out: Path) -> None:
    """--out as a folder that exists: made where it does not."""
    if out.exists() and not out.is_dir():
        raise UserError(f"--out {out}: exists and is not a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"--out {out}: cannot make the folder ({exc.strerror})") from None


def run(args: argparse.Namespace) -> int:
    from . import scenario as sc

    out = Path(args.out)
    if args.all and args.scenario:
        raise UserError("give a scenario or --all, not both")
    if not args.all and not args.scenario:
        if args.ssp:  # any system, as its SSP gives it
            scn = sc.generic(Path(args.ssp), args.record)
            _folder(out)
            code, _ = _run_one(scn, args, out)
            return code
        raise UserError("name a scenario (maglev-cosim scenarios lists them), give --all, or "
                        "give --ssp SYSTEM to run a system as it is")
    _folder(out)
    if args.all:
        scenarios = [sc.find(name) for name in sc.library()]
        _check_outputs(out, [out / "report.md"])
        for scn in scenarios:  # every output path, before the first run
            _folder(out / scn.name)
            _check_outputs(out / scn.name, _outputs(scn, args, out / scn.name))
        rc, outcomes = 0, []
        for scn in scenarios:
            try:
                code, o = _run_one(scn, args, out / scn.name)
            except _Stopped as exc:
                if exc.code == EXIT_INTERRUPTED:
                    _say(f"wrote {_report(outcomes, out)} (the runs before the interruption)")
                    raise
                code, o = exc.code, "stopped early (see its summary.json)"
            except MaglevError as exc:
                print(f"maglev-cosim: {scn.name}: {_message(exc)}", file=sys.stderr)
                code, o = 1, str(exc).replace("|", "/")
            rc = max(rc, code)
            outcomes.append((scn, o))
        _say(f"wrote {_report(outcomes, out)}")
        return rc
    scn = sc.find(args.scenario)
    scn.record += [p for p in args.record if p not in scn.record]
    code, _ = _run_one(scn, args, out)
    return code


def export(args: argparse.Namespace) -> int:
    """A scenario as a package libcosim runs on its own: DIR/NAME.ssp and DIR/NAME.json."""
    from ..cosim.engines import export_package
    from ..cosim.master import Simulation
    from ..cosim.settings import SettingsProblems, split_problems
    from ..errors import CosimError
    from . import scenario as sc

    scn = sc.find(args.scenario)
    dest = Path(args.dir)
    if dest.exists() and not dest.is_dir():
        raise UserError(f"{dest}: exists and is not a folder")
    overrides = {**scn.parameters,
                 **_finite(_pairs(args.set, "--set", form="COMP.VAR=VALUE"), "--set")}
    system = Path(args.ssp) if args.ssp else (scn.system or DEFAULT_SSP)
    if not system.exists():
        raise UserError(f"{system} not found; build it first: python build_fmus.py")
    try:
        sim = Simulation(system, parameters=overrides)
    except CosimError as exc:  # an override or a component that cannot be used
        raise SettingsProblems(split_problems(str(exc))) from None
    for e in scn.events:
        why = sim.check_drive(e.component, e.variable, "event", True)
        if why:
            raise UserError(f"{scn.where()}: {why}")
    if args.host == "omsimulator":
        from . import omsimulator

        ssp_path, notes = omsimulator.export(sim, dest, scn.name, scn.stop_time, overrides,
                                             scn.events, scn.input_signals(sim),
                                             scn.description)
        for note in notes:
            print(f"note: {note}")
        print(f"wrote {ssp_path}")
        print(f"run it in OMSimulator: OMSimulator --stopTime={scn.stop_time:g} "
              f"--resultFile={scn.name}.csv {ssp_path}")
        return 0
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
            except RunInterrupted:
                raise
            except MaglevError as exc:
                print(f"maglev-cosim: {scn.name} ({c}): {_message(exc)}", file=sys.stderr)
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


def _message(exc: BaseException) -> str:
    """An error for the console: one line, or for several problems a first line and one
    indented line each."""
    from ..cosim.settings import split_problems

    problems = getattr(exc, "problems", None) or split_problems(str(exc))
    if len(problems) < 2:
        return str(exc)
    return f"{len(problems)} problems:\n" + "\n".join(f"  {p}" for p in problems)


# options that take a number: a negative one in scientific notation (-1e-5) is read
# as an option by argparse unless written --option=-1e-5
_NUMBER_OPTIONS = ("--stop-time", "--output-interval", "--base-step", "--ts")
_PLAIN_NEGATIVE = re.compile(r"^-\d+$|^-\d*\.\d+$")  # what argparse takes as a value


def _negative_value(argv: list[str]) -> str | None:
    for opt, value in zip(argv, argv[1:], strict=False):
        if opt in _NUMBER_OPTIONS and value.startswith("-") \
                and not _PLAIN_NEGATIVE.match(value):
            try:
                float(value)
            except ValueError:
                continue
            return (f"{opt} {value}: a value starting with '-' is read as an option; write "
                    f"{opt}={value}")
    return None


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    why = _negative_value(argv)
    if why:
        print(f"maglev-cosim: {why}", file=sys.stderr)
        return 2
    ap = _Parser(prog="maglev-cosim", description=__doc__.splitlines()[0],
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
    r.add_argument("--output-interval", type=float, default=None,
                   help="seconds (a whole number of base steps; the stop time is always "
                        "recorded too)")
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
    e.add_argument("--for", dest="host", choices=("libcosim", "omsimulator"),
                   default="libcosim", help="the host the package is for (omsimulator: "
                   "its own master annotation, no component annotations; no events)")
    c = sub.add_parser("compare", help="the scenario library with each controller structure")
    c.add_argument("--controller", nargs="+", default=["paper", "2dof"],
                   help="structures to compare (paper, 2dof)")
    c.add_argument("--scenarios", default=None, help="comma-separated names (default: all)")
    c.add_argument("--ssp", default=None, help=f"system (default {DEFAULT_SSP})")
    c.add_argument("--out", default="compare", help="output folder")
    c.add_argument("--stop-time", type=float, default=None, help="seconds")
    r.add_argument("--record", action="append", default=[], metavar="PATTERN",
                   help="more columns ('Plant.gap[*]'; '*' matches anything)")
    r.add_argument("--format", choices=("csv", "mat"), default="csv",
                   help="mat: also a MAT file (scipy.io) with the names and units")
    r.add_argument("--map", nargs="+", default=[], metavar="auto|FILE|NAME=FMUNAME",
                   help="names of the --replace FMU: auto, a mapping file, or pairs")
    r.add_argument("--strict", action="store_true",
                   help="bindings a replacement lacks and ports it has not are errors")
    from . import swap, sweep

    swap.add_parsers(sub)
    sweep.add_parser(sub)
    d = sub.add_parser("design", help="gains and exact sampled-data margins of the loops")
    d.add_argument("--out", default="design", help="output folder")
    d.add_argument("--set", action="append", default=[], metavar="Plant.VAR=VALUE",
                   help="a vehicle or current-loop parameter (Plant.M, CurrentLoop.Kp, ...)")
    d.add_argument("--ts", type=float, default=None, help="controller sample period [s]")
    for p in sub.choices.values():  # every command that runs a system
        if any("--ssp" in a.option_strings for a in p._actions):
            p.add_argument("--native", action="store_true",
                           help=f"the native twins: --ssp {NATIVE_SSP} (see README)")
    try:
        args = ap.parse_args(argv)
    except SystemExit as exc:  # --help, or a usage error (said in one line)
        return exc.code if isinstance(exc.code, int) else 2
    if getattr(args, "native", False):
        if args.ssp is not None:
            print(f"maglev-cosim: --native and --ssp {args.ssp}: give one of them (--native "
                  f"is --ssp {NATIVE_SSP})", file=sys.stderr)
            return 2
        if not NATIVE_SSP.is_file():
            print(f"maglev-cosim: --native: {NATIVE_SSP} not found (python build_fmus.py "
                  "builds it; the native twins need gcc)", file=sys.stderr)
            return 2
        args.ssp = str(NATIVE_SSP)
    try:
        if getattr(args, "func", None) is not None:  # check, swap, plot, sweep
            return args.func(args)
        if args.command == "design":
            return design(args)
        if args.command == "compare":
            return compare(args)
        if args.command == "scenarios":
            return list_scenarios(args)
        if args.command == "export":
            return export(args)
        return run(args)
    except _Stopped as exc:  # its line is said
        return exc.code
    except RunInterrupted as exc:
        print(f"maglev-cosim: {exc}", file=sys.stderr)
        return EXIT_INTERRUPTED
    except UserError as exc:
        print(f"maglev-cosim: {_message(exc)}", file=sys.stderr)
        return 2
    except MaglevError as exc:
        print(f"maglev-cosim: {_message(exc)}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("maglev-cosim: interrupted by the user", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:  # stdout closed early (`| head`): nothing more to say
        _stdout_to_devnull()
        return 141  # 128 + SIGPIPE, as a shell reports it
    except MemoryError:
        print("maglev-cosim: out of memory: record less often (a longer --output-interval), "
              "fewer variables or a shorter run", file=sys.stderr)
        return 1
    except OSError as exc:  # a file that cannot be read or written
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"maglev-cosim: {where}{exc.strerror or exc}", file=sys.stderr)
        return 1
    except Exception as exc:  # noqa: BLE001 - a bug: one line, not a traceback
        if os.environ.get("MAGLEV_COSIM_TRACEBACK"):
            raise
        print(f"maglev-cosim: internal error: {type(exc).__name__}: {exc} (please report "
              "it with the command line; MAGLEV_COSIM_TRACEBACK=1 shows where)", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
