"""Swapping a block for another tool's FMU: the interface report (`check`), the mapped
system written as a standard SSP (`swap`), results in MAT files and plots of any
recorded variable (`plot`).

  maglev-cosim check X.fmu --as Controller [--map auto]
  maglev-cosim swap Controller=X.fmu --map auto --write new.ssp
  maglev-cosim plot out/lift.csv 'Plant.gap[*]' 'Plant.i[*]'
"""

from __future__ import annotations

import argparse
import csv
import re
import shutil
import tempfile
from pathlib import Path

import numpy as np

from ..archive import folder_entries, write_zip
from ..cosim import mapping
from ..cosim.fmu import Fmu
from ..cosim.master import Simulation
from ..cosim.ssp import read
from ..cosim.transforms import variable_unit
from ..errors import FmuError, MaglevError, UserError
from .system import DEFAULT_SSP, OPTIONAL_INPUTS


def parse_map(items: list[str]) -> dict[str, str] | str | None:
    """--map: 'auto', a TOML file, or NAME=FMUNAME pairs."""
    if not items:
        return None
    if items == ["auto"]:
        return "auto"
    if len(items) == 1 and "=" not in items[0]:
        return mapping.read_file(items[0])
    return mapping.parse_pairs(items)


def check_report(fmu_path: Path, component: str, ssp: Path,
                 map_arg: dict[str, str] | str | None) -> tuple[list[str], bool]:
    """The interface report of an FMU for a component: lines, and whether it can run."""
    from fmpy.validation import validate_fmu

    system = read(ssp)
    if component not in system.components:
        raise UserError(f"--as {component}: no component {component!r} in {ssp} (components: "
                        f"{', '.join(system.components)})")
    comp = system.components[component]
    try:
        fmu = Fmu(fmu_path)
    except FmuError as exc:
        raise UserError(str(exc)) from None
    lines = [f"{fmu_path.name} as {component} of {system.name} ({ssp})"]
    connected = {c.end_connector for c in system.connections if c.end_element == component}
    connected |= {c.start_connector for c in system.connections if c.start_element == component}
    names = None
    if map_arg is not None:
        fmu_names = [v.name for v in fmu.md.modelVariables if v.causality != "independent"]
        if map_arg == "auto":
            names = mapping.propose(list(comp.connectors), list(comp.parameters), fmu_names)
        else:
            mapping.check(map_arg, fmu_names, f"map {component}")
            names = {k: (v, "given") for k, v in map_arg.items()}
    ok = True
    lines.append("")
    lines.append(f"{'system name':22s}{'FMU variable':24s}{'causality':11s}{'variability':13s}"
                 f"{'type':9s}{'unit':8s}{'start':>12s}  result")
    rows = [(c.name, c.kind, c.type, c.unit, c.name in connected)
            for c in comp.connectors.values()]
    rows += [(p, "parameter", comp.parameter_types.get(p, "Real"), None, False)
             for p in comp.parameters]
    for name, kind, typ, unit, conn in rows:
        fmu_name, why = (names or {}).get(name, (name, "same name"))
        v = {x.name: x for x in fmu.md.modelVariables}.get(fmu_name)
        if v is None:
            optional = name in OPTIONAL_INPUTS.get(component, ())
            needed = conn and not optional
            verdict = "MISSING (connected: required)" if needed else (
                "absent (optional input): its connection is dropped" if optional else
                "absent: binding dropped" if kind == "parameter" else "absent: not recorded")
            ok = ok and not needed
            lines.append(f"{name:22s}{'-':24s}{'':11s}{'':13s}{'':9s}{'':8s}{'':>12s}  {verdict}")
            continue
        problems = []
        want = {"calculatedParameter": "parameter"}.get(kind, kind)
        if v.causality != want and not (want == "parameter" and v.causality == "input"):
            problems.append(f"causality {v.causality}, needs {want}")
        if v.type != typ:
            problems.append(f"type {v.type}, needs {typ}")
        vu = variable_unit(v)
        conversion = ""
        if unit and vu and unit != vu:
            conversion = f"converted {unit} -> {vu}"
        if problems:
            ok = ok and not conn and kind != "parameter"
        verdict = "; ".join(problems) or ("ok" + (f", {conversion}" if conversion else ""))
        if fmu_name != name:
            verdict += f" (mapped: {why})"
        start = "" if v.start is None else str(v.start)
        lines.append(f"{name:22s}{fmu_name:24s}{v.causality:11s}{v.variability:13s}"
                     f"{v.type:9s}{vu or '':8s}{start[:12]:>12s}  {verdict}")
    cs, de = fmu.md.coSimulation, fmu.md.defaultExperiment
    lines.append("")
    step = (f"takes only steps of {de.stepSize} s" if not cs.canHandleVariableCommunicationStepSize
            and de is not None and de.stepSize else "variable communication steps")
    sys_step = comp.step_size
    lines.append(f"step size: {step}; the system asks {sys_step!r} s")
    if not cs.canHandleVariableCommunicationStepSize and de is not None and de.stepSize \
            and sys_step and abs(float(de.stepSize) - sys_step) > 1e-12 * sys_step:
        lines.append(f"  -> run it with --step {component}={float(de.stepSize)!r}")
    single = cs.canBeInstantiatedOnlyOncePerProcess
    lines.append("instances: " + ("one per process (canBeInstantiatedOnlyOncePerProcess): "
                                  "run it in its own process" if single
                                  else "several per process"))
    lines.append(f"FMU state: {'get/set' if cs.canGetAndSetFMUstate else 'none'}"
                 f"{', serialisation' if cs.canSerializeFMUstate else ''} (the master needs none)")
    findings = validate_fmu(str(fmu_path))
    lines.append(f"validate_fmu: {len(findings)} finding(s)")
    lines += [f"  {f}" for f in findings]
    lines.append("")
    lines.append("result: it can run in the system" if ok else
                 "result: it cannot run in the system (see MISSING and the problems above)")
    return lines, ok


def write_swapped(ssp: Path, component: str, fmu_path: Path,
                  map_arg: dict[str, str] | str | None, out: Path, strict: bool) -> list[str]:
    """The system with `fmu_path` in `component`'s place as a standard SSP: connectors
    renamed to the FMU's names, unit conversions as LinearTransformation, the FMU inside."""
    from ..cosim.engines import renames
    from ..cosim.materialize import materialize

    sim = Simulation(ssp, replace={component: fmu_path},
                     maps={component: map_arg} if map_arg is not None else None,
                     strict=strict, optional_inputs=OPTIONAL_INPUTS)
    with tempfile.TemporaryDirectory(prefix="swap_") as tmp:
        folder = materialize(sim.system, Path(tmp) / "system", replace={component: fmu_path},
                             step_sizes=sim.step_sizes, base_step=sim.base_step,
                             rename=renames(sim))
        if out.suffix == ".ssp":
            write_zip(out, folder_entries(folder))
        else:
            if out.exists():
                shutil.rmtree(out)
            shutil.copytree(folder, out)
    lines = [f"wrote {out}"]
    for sys_name, (fmu_name, why) in sim.mappings.get(component, {}).items():
        if sys_name != fmu_name:
            lines.append(f"  {component}.{sys_name} -> {fmu_name} ({why})")
    lines += [f"  note: {n}" for n in sim.notes]
    return lines


def write_mat(data: np.ndarray, path: Path, units: dict[str, str] | None = None) -> Path:
    """A MAT file (MATLAB 5) for MATLAB and Simulink users: one vector per column under a
    MATLAB-safe name, and `names`, `matnames` and `units` tables that give each column's
    own name ("Plant.gap[1]") and unit."""
    from scipy.io import savemat

    units = units or {}
    out, names, matnames, unit_list = {}, [], [], []
    for name in data.dtype.names:
        safe = re.sub(r"\W", "_", name)
        if safe[0].isdigit():
            safe = "v_" + safe
        while safe in out:
            safe += "_"
        out[safe] = np.asarray(data[name])
        names.append(name)
        matnames.append(safe)
        unit_list.append(units.get(name, "s" if name == "time" else ""))
    out["names"] = np.array(names, dtype=object)
    out["matnames"] = np.array(matnames, dtype=object)
    out["units"] = np.array(unit_list, dtype=object)
    savemat(str(path), out, do_compression=True)
    return path


def read_result(path: Path) -> np.ndarray:
    """A result written by `run` (CSV or MAT) as a structured array."""
    if path.suffix == ".mat":
        from scipy.io import loadmat

        m = loadmat(str(path))
        names = [str(x).strip() for x in np.ravel(m["names"])]
        names = [n[0] if isinstance(n, np.ndarray) else n for n in names]
        safe = [str(x[0]) if isinstance(x, np.ndarray) else str(x)
                for x in np.ravel(m["matnames"])]
        cols = [np.ravel(m[s]) for s in safe]
    else:
        with path.open(newline="") as f:
            rows = list(csv.reader(f))
        names = rows[0]
        cols = [np.array([float(r[k]) for r in rows[1:]]) for k in range(len(names))]
    data = np.empty(len(cols[0]), dtype=[(n, "f8") for n in names])
    for n, c in zip(names, cols, strict=True):
        data[n] = c
    return data


def plot(args: argparse.Namespace) -> int:
    from .plots import plot_columns
    from .scenario import matches

    path = Path(args.result)
    if not path.is_file():
        raise UserError(f"{path}: no such result file (a .csv or .mat that run wrote)")
    try:
        data = read_result(path)
    except (OSError, ValueError, KeyError, IndexError) as exc:
        raise UserError(f"{path}: not a result of run ({exc})") from None
    names = [n for n in data.dtype.names if n != "time"]
    chosen = [n for n in names if any(matches(p, n) for p in args.patterns)]
    if not chosen:
        raise UserError(f"{path}: no column matches {' '.join(args.patterns)} (columns: "
                        f"{', '.join(names[:12])}{', ...' if len(names) > 12 else ''})")
    out = Path(args.out) if args.out else path.with_suffix(".plot.png")
    plot_columns(data, chosen, out, f"{path.name}: {', '.join(args.patterns)}")
    print(f"wrote {out}")
    return 0


def check(args: argparse.Namespace) -> int:
    lines, ok = check_report(Path(args.fmu), args.as_, Path(args.ssp or DEFAULT_SSP),
                             parse_map(args.map))
    print("\n".join(lines))
    return 0 if ok else 1


def swap(args: argparse.Namespace) -> int:
    comp, sep, fmu = args.replacement.partition("=")
    if not sep or not comp or not fmu:
        raise UserError(f"{args.replacement!r}: write COMPONENT=FILE.fmu")
    if not Path(fmu).is_file():
        raise UserError(f"{args.replacement}: no FMU file {fmu!r}")
    try:
        lines = write_swapped(Path(args.ssp or DEFAULT_SSP), comp, Path(fmu),
                              parse_map(args.map), Path(args.write), args.strict)
    except MaglevError:
        raise
    print("\n".join(lines))
    return 0


def add_parsers(sub: argparse._SubParsersAction) -> None:
    c = sub.add_parser("check", help="the interface report of an FMU before a swap")
    c.add_argument("fmu")
    c.add_argument("--as", dest="as_", required=True, metavar="COMPONENT")
    c.add_argument("--ssp", default=None, help=f"system (default {DEFAULT_SSP})")
    c.add_argument("--map", nargs="+", default=[], metavar="auto|FILE|NAME=FMUNAME")
    c.set_defaults(func=check)
    s = sub.add_parser("swap", help="write the system with another FMU in a component")
    s.add_argument("replacement", metavar="COMPONENT=FILE.fmu")
    s.add_argument("--ssp", default=None, help=f"system (default {DEFAULT_SSP})")
    s.add_argument("--map", nargs="+", default=[], metavar="auto|FILE|NAME=FMUNAME")
    s.add_argument("--write", required=True, help="the new .ssp (or folder)")
    s.add_argument("--strict", action="store_true",
                   help="missing bindings and unconnected ports are errors, not notes")
    s.set_defaults(func=swap)
    p = sub.add_parser("plot", help="plot recorded variables of a result file")
    p.add_argument("result", help="a .csv or .mat that run wrote")
    p.add_argument("patterns", nargs="+", help="column patterns, '*' matches anything")
    p.add_argument("--out", default=None, help="the PNG (default beside the result)")
    p.set_defaults(func=plot)
