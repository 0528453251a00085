"""Check FMI hosts built outside this project against its FMUs and SSP; print a table.

The hosts come from their own repositories and are built elsewhere: this script builds
nothing and downloads nothing.  Give each host's path by option or environment
variable; a host not given is skipped (SKIP rows).

  --fmucheck PATH      FMUCHECK      the FMI Compliance Checker (fmuCheck.linux64)
  --fmusim PATH        FMUSIM        the Reference-FMUs' fmusim
  --pyfmi-python PATH  PYFMI_PYTHON  a Python that imports pyfmi and numpy
  --omsimulator PATH   OMSIMULATOR   the OMSimulator program

What each must show, on the FMUs and the system `python build_fmus.py` wrote (--fmus,
default build/), and with --native also on their native twins (native/ and
EMSVehicle-native.ssp in the same folder; their rows say "native"):

- fmuCheck: 0 warnings and 0 errors on each FMU (co-simulation, its own run).
- fmusim: each FMU driven from a CSV input file gives FMPy's results to 1e-9.
- PyFMI: each FMU loads with no warning (FMI Library's log at warning level, Python
  warnings); `pyfmi.Master` runs the lift for --stop-time (0.3 s) and matches this
  project's master to 1e-9, multi-rate (PyFMI's step_size_downsampling_factor: every
  FMU steps at the base step, a component with a longer step exchanges its values at
  its own step only) and single-rate at the base step against the master at the base
  step.
- OMSimulator: the package `maglev-cosim export lift DIR --for omsimulator` writes
  runs with no warning and its gaps and heave stay within 20 um of the master's (its
  master steps every FMU at the base step).

Every comparison uses every output of the three FMUs at every base step.  Prints one
row per check; exit status 0 when every check that ran passed.

  .venv/bin/python scripts/check_hosts.py --fmucheck ~/hosts/fmuCheck.linux64 ...
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import io
import json
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
BLOCKS = ("Plant", "Controller", "CurrentLoop")
TOL = 1e-9  # absolute, and relative to values above 1 in size
OMS_TOL = 20e-6  # metres, on the gaps and the heave
SCENARIO = "lift"


def close(a: object, b: object, tol: float = TOL) -> tuple[bool, float]:
    """Whether two arrays agree to `tol` (absolute, or relative where |b| > 1), and
    the largest absolute difference."""
    import numpy as np

    a, b = np.asarray(a, float), np.asarray(b, float)
    if a.shape != b.shape:
        return False, float("inf")
    d = np.abs(a - b)
    worst = float(d.max()) if d.size else 0.0
    return bool(np.all(d <= tol * np.maximum(1.0, np.abs(b)))), worst


class Table:
    def __init__(self) -> None:
        self.rows: list[tuple[str, str, str, str, str]] = []
        self.prefix = ""  # put before every check's name (the FMUs checked)

    def add(self, host: str, version: str, check: str, ok: bool | None, detail: str) -> None:
        result = "SKIP" if ok is None else ("PASS" if ok else "FAIL")
        check = self.prefix + check
        self.rows.append((host, version, check, result, detail))
        print(f"  {result:4}  {host}: {check}: {detail}", file=sys.stderr, flush=True)

    def show(self) -> None:
        head = ("host", "version", "check", "result", "detail")
        widths = [max(len(r[i]) for r in [head, *self.rows]) for i in range(4)]
        for r in [head, tuple("-" * w for w in widths) + ("-" * 6,), *self.rows]:
            print("  ".join(c.ljust(w) for c, w in zip(r[:4], widths, strict=True))
                  + "  " + r[4])

    def failed(self) -> bool:
        return any(r[3] == "FAIL" for r in self.rows)


def run(cmd: list[str], **kw: object) -> subprocess.CompletedProcess:
    return subprocess.run(cmd, capture_output=True, text=True, **kw)


# ------------------------------------------------------------- the project's side
def fmu_step(fmu: Path) -> float:
    from maglev_cosim.cosim.fmu import Fmu

    exp = Fmu(fmu).md.defaultExperiment  # the block's natural step
    return float(exp.stepSize)


def stimulus(block: str, stop: float) -> dict[str, tuple[float, float]]:
    """Inputs that move each block (a linear ramp from the first value to the second)."""
    if block == "Plant":
        return {**{f"v[{k}]": (40.0, 90.0 + 10 * k) for k in range(1, 5)},
                "F_ext": (0.0, 200.0), "T_alpha": (0.0, 5.0)}
    if block == "Controller":
        return {**{f"gap[{k}]": (0.011, 0.006 + 0.0005 * k) for k in range(1, 5)},
                **{f"i[{k}]": (0.0, 6.0) for k in range(1, 5)}}
    return {**{f"i_ref[{k}]": (2.0, 8.0 + k) for k in range(1, 5)},
            **{f"i[{k}]": (0.0, 5.0) for k in range(1, 5)}}


def fmpy_run(fmu: Path, block: str, stop: float, step: float) -> object:
    import fmpy
    import numpy as np

    sig = stimulus(block, stop)
    dtype = [("time", float)] + [(n, float) for n in sig]
    inp = np.array([(0.0, *(v[0] for v in sig.values())),
                    (stop, *(v[1] for v in sig.values()))], dtype=dtype)
    with contextlib.redirect_stdout(io.StringIO()):  # its notes on the inputs left alone
        return fmpy.simulate_fmu(str(fmu), fmi_type="CoSimulation", stop_time=stop,
                                 output_interval=step, step_size=step, input=inp)


def master_run(ssp: Path, stop: float, step_sizes: dict | None = None) -> object:
    from maglev_cosim.cosim.master import Simulation

    sim = Simulation(ssp, step_sizes=step_sizes)
    return sim, sim.run(stop_time=stop, record=sim.outputs())


def compared(sim: object) -> list[str]:
    """The outputs compared: all but each FMU's `steps`, its count of doStep calls (a
    host that steps a component more often counts more)."""
    return [k for k in sim.outputs() if not k.endswith(".steps")]


# ---------------------------------------------------------------------- the hosts
def check_fmucheck(exe: str, fmus: Path, t: Table) -> None:
    for block in BLOCKS:
        fmu = fmus / f"{block}.fmu"
        with tempfile.TemporaryDirectory(prefix="fmuchk_") as tmp:
            p = run([exe, "-k", "cs", "-s", "0.05", "-h", repr(fmu_step(fmu)),
                     "-t", tmp, "-o", str(Path(tmp) / "out.csv"), str(fmu)])
        text = p.stdout + p.stderr
        m = re.search(r"FMI compliance checker (\S+) \[FMILibrary: ([^\]]+)\]", text)
        version = f"{m.group(1)} (FMIL {m.group(2)})" if m else "?"
        w = re.search(r"(\d+) Warning\(s\)", text)
        e = re.search(r"(\d+) Error\(s\)", text)
        ok = p.returncode == 0 and bool(w and e) and w.group(1) == "0" and e.group(1) == "0"
        detail = (f"{w.group(1)} warnings, {e.group(1)} errors" if w and e
                  else f"no summary (exit {p.returncode})")
        t.add("fmuCheck", version, f"{block}.fmu", ok, detail)


def check_fmusim(exe: str, fmus: Path, t: Table, stop: float = 0.05) -> None:
    import numpy as np

    version = run([exe, "--version"]).stdout.strip().replace("fmusim ", "")
    for block in BLOCKS:
        fmu = fmus / f"{block}.fmu"
        step = fmu_step(fmu)
        sig = stimulus(block, stop)
        with tempfile.TemporaryDirectory(prefix="fmusim_") as tmp:
            inp, out = Path(tmp) / "in.csv", Path(tmp) / "out.csv"
            with inp.open("w", newline="") as f:
                w = csv.writer(f)
                w.writerow(["time", *sig])
                w.writerow([0.0, *(v[0] for v in sig.values())])
                w.writerow([stop, *(v[1] for v in sig.values())])
            p = run([exe, "--interface-type", "cs", "--stop-time", repr(stop),
                     "--output-interval", repr(step), "--input-file", str(inp),
                     "--log-level", "warning", "--output-file", str(out), str(fmu)])
            if p.returncode != 0 or not out.exists():
                t.add("fmusim", version, f"{block}.fmu", False,
                      f"exit {p.returncode}: {(p.stderr or p.stdout).strip()[-200:]}")
                continue
            with out.open() as f:
                rows = list(csv.reader(f))
        head = [h.strip('"') for h in rows[0]]
        data = np.array([[float(x) for x in r] for r in rows[1:]])
        ref = fmpy_run(fmu, block, stop, step)
        worst, ok, n = 0.0, len(data) == len(ref), 0
        for name in ref.dtype.names:
            if name not in head:
                continue
            good, d = close(data[:, head.index(name)], ref[name])
            ok, worst, n = ok and good, max(worst, d), n + 1
        ok = ok and n == len(ref.dtype.names)
        logged = [x for x in (p.stdout + p.stderr).splitlines() if x.strip()]
        ok = ok and not logged
        t.add("fmusim", version, f"{block}.fmu vs FMPy", ok,
              f"{n} columns x {len(data)} rows, max |diff| {worst:.3g}"
              + (f"; printed: {logged[0][:120]}" if logged else ""))


def pyfmi_child(spec_file: str) -> int:
    """Runs in the PyFMI Python (pyfmi and numpy only): loads, wires and runs the FMUs
    as the spec says; writes the columns and what was logged."""
    import logging
    import warnings

    import numpy as np
    import pyfmi

    spec = json.loads(Path(spec_file).read_text())
    out: dict = {"version": pyfmi.__version__, "load_log": {}, "warnings": [], "runs": {},
                 "dependencies": {}}

    class Keep(logging.Handler):  # PyFMI says some warnings through `logging`
        def emit(self, record: logging.LogRecord) -> None:
            out["warnings"].append(f"logging {record.levelname}: {record.getMessage()}")

    logging.getLogger().addHandler(Keep(logging.WARNING))
    warnings.simplefilter("always")
    with warnings.catch_warnings(record=True) as caught:
        for block, path in spec["fmus"].items():  # loading alone: a log at warning level
            m = pyfmi.load_fmu(path, log_level=3)
            _, inputs = m.get_output_dependencies()  # as FMI Library reads them
            out["dependencies"][block] = {k: sorted(v) for k, v in inputs.items()}
            out["load_log"][block] = [str(x) for x in m.get_log()]
            del m
        for run_name, factors in spec["runs"].items():
            models = {b: pyfmi.load_fmu(p, log_level=3) for b, p in spec["fmus"].items()}
            for b, params in spec["parameters"].items():
                for var, value in params.items():
                    models[b].set(var, value)
            cons = [(models[a], av, models[b], bv) for a, av, b, bv in spec["connections"]]
            master = pyfmi.Master(list(models.values()), cons)
            opts = master.simulate_options()
            opts["step_size"] = spec["step"]
            opts["result_handling"] = "memory"
            opts["step_size_downsampling_factor"] = {models[b]: k for b, k in factors.items()}
            res = master.simulate(0.0, spec["stop"], options=opts)
            cols = {"time": np.asarray(res[models["Plant"]]["time"]).tolist()}
            for key in spec["record"]:
                b, _, var = key.partition(".")
                cols[key] = np.asarray(res[models[b]][var], float).tolist()
            out["runs"][run_name] = {"cols": cols, "log": {
                b: [str(x) for x in m.get_log()] for b, m in models.items()}}
    out["warnings"] += [f"{w.category.__name__}: {w.message}" for w in caught]
    Path(spec["out"]).write_text(json.dumps(out))
    return 0


def check_pyfmi(python: str, fmus: Path, ssp: Path, stop: float, t: Table) -> None:
    import numpy as np

    sim, multi = master_run(ssp, stop)
    base = sim.base_step
    _, single = master_run(ssp, stop, {n: base for n in sim.comps})
    factors = {n: c.ticks for n, c in sim.comps.items() if c.ticks != 1}
    with tempfile.TemporaryDirectory(prefix="pyfmi_") as tmp:
        spec = {"fmus": {b: str(fmus / f"{b}.fmu") for b in BLOCKS},
                "parameters": {n: dict(c.parameters) for n, c in sim.comps.items()},
                "connections": [[c.start_element, c.start_connector, c.end_element,
                                 c.end_connector] for c in sim.connections],
                "step": base, "stop": stop, "record": sim.outputs(),
                "runs": {"multi-rate": factors, "single-rate": {}},
                "out": str(Path(tmp) / "out.json")}
        (Path(tmp) / "spec.json").write_text(json.dumps(spec))
        p = run([python, str(Path(__file__).resolve()), "--pyfmi-child",
                 str(Path(tmp) / "spec.json")], cwd=tmp)  # PyFMI writes NAME_log.txt here
        if p.returncode != 0:
            t.add("PyFMI", "?", "run", False, (p.stderr or p.stdout).strip()[-300:])
            return
        got = json.loads((Path(tmp) / "out.json").read_text())
    version = got["version"]
    for block in BLOCKS:
        log = got["load_log"][block]
        t.add("PyFMI", version, f"load {block}.fmu", not log,
              "no warning" if not log else f"logged: {log[0][:150]}")
    from maglev_cosim.ems.system import INTERFACES

    for block in BLOCKS:  # FMI Library's reading of the outputs' direct dependencies
        declared = {v.name: sorted(v.depends) for v in INTERFACES[block].outputs}
        read = got["dependencies"][block]
        wrong = sorted(k for k in declared if read.get(k) != declared[k])
        if not wrong:
            detail = (f"{len(declared)} outputs as declared "
                      f"({sum(1 for k in declared if declared[k])} with direct feedthrough)")
        elif not any(declared.values()) and all(read.get(k) for k in declared):
            # fmi2_xml_get_dependencies returns no list when the lists are all empty
            detail = ("every output read as depending on the inputs: FMI Library gives "
                      "no dependency list when no output has any, and PyFMI then assumes "
                      "full feedthrough")
        else:
            detail = (f"differ: {wrong[0]}: read {read.get(wrong[0])}, "
                      f"declared {declared[wrong[0]]}")
        t.add("PyFMI", version, f"{block} output dependencies as FMIL reads them", not wrong,
              detail)
    said = list(dict.fromkeys(got["warnings"]))  # each distinct one once
    t.add("PyFMI", version, "Python warnings (warnings, logging)", not said,
          "none" if not said else f"{len(got['warnings'])} ({len(said)} distinct): "
          + " | ".join(said)[:240])
    for run_name, ref, what in (("multi-rate", multi, "project master, SSP steps"),
                                ("single-rate", single, f"project master, all at {base:g} s")):
        r = got["runs"][run_name]
        time = np.asarray(r["cols"]["time"])
        # PyFMI stores after every exchange; one row per communication point
        worst, ok, where = 0.0, len(time) == len(ref.data), ""
        ok = ok and bool(np.all(np.abs(time - ref["time"]) < 1e-12)) if ok else False
        for key in compared(sim):
            good, d = close(r["cols"][key], ref[key])
            ok = ok and good
            if d > worst:
                worst, where = d, f" ({key})"
        logs = [x for xs in r["log"].values() for x in xs]
        rate = (", downsampling " + ", ".join(f"{b} x{k}" for b, k in factors.items())
                if run_name == "multi-rate" else "")
        said = f"; logged: {logs[0][:120]}" if logs else ""
        t.add("PyFMI", version, f"Master {stop:g} s {SCENARIO}, {run_name} vs {what}",
              ok and not logs, f"{len(compared(sim))} outputs x {len(time)} rows, "
              f"max |diff| {worst:.3g}{where}{rate}{said}")


def check_omsimulator(exe: str, ssp: Path, stop: float, t: Table) -> None:
    import numpy as np

    from maglev_cosim.cosim.master import Simulation
    from maglev_cosim.ems import omsimulator
    from maglev_cosim.ems import scenario as sc

    version = run([exe, "--version"]).stdout.strip().replace("OMSimulator ", "")
    scn = sc.find(SCENARIO)
    sim = Simulation(ssp, parameters=scn.parameters)
    with tempfile.TemporaryDirectory(prefix="oms_") as tmp:
        package, _ = omsimulator.export(sim, Path(tmp), scn.name, scn.stop_time,
                                        scn.parameters, scn.events,
                                        scn.input_signals(sim), scn.description)
        p = run([exe, f"--stopTime={stop!r}", "--resultFile=result.csv",
                 f"--tempDir={tmp}", str(package)], cwd=tmp)
        result = Path(tmp) / "result.csv"
        said = [x for x in (p.stdout + p.stderr).splitlines()
                if x.startswith(("warning:", "error:"))]
        if p.returncode != 0 or not result.exists():
            t.add("OMSimulator", version, "import and run", False,
                  f"exit {p.returncode}: {said[0] if said else p.stderr.strip()[-200:]}")
            return
        t.add("OMSimulator", version, f"import {package.name} (--for omsimulator) and run",
              not said, "no warning, no error" if not said else said[0][:160])
        with result.open() as f:
            rows = list(csv.reader(f))
    head = [h.strip().strip('"') for h in rows[0]]
    data = np.array([[float(x) for x in r] for r in rows[1:]])
    keep = np.r_[data[1:, 0] != data[:-1, 0], True]  # each instant is written twice
    data = data[keep]
    _, ref = master_run(ssp, stop)

    def col(key: str) -> object:
        name = next(h for h in head if h.endswith("." + key))
        return data[:, head.index(name)]

    ok = len(data) == len(ref.data) and bool(np.all(np.abs(data[:, 0] - ref["time"]) < 1e-9))
    gaps = [f"Plant.gap[{k}]" for k in range(1, 5)] + ["Plant.z"]
    worst_gap = max(float(np.abs(col(k) - ref[k]).max()) for k in gaps) if ok else float("inf")
    t.add("OMSimulator", version, f"{stop:g} s {SCENARIO} vs project master (SSP steps)",
          ok and worst_gap <= OMS_TOL, f"{len(data)} rows, gaps and z max |diff| "
          f"{worst_gap:.3g} m (limit {OMS_TOL:g} m)")
    worst, n, where = 0.0, 0, ""  # every output, which OMSimulator prints to 12 digits
    for key in compared(sim) if ok else []:
        d = float(np.max(np.abs(col(key) - ref[key]) / np.maximum(1.0, np.abs(ref[key]))))
        n += 1
        if d > worst:
            worst, where = d, f" ({key})"
    t.add("OMSimulator", version, "every output vs project master", ok and worst < 1e-9,
          f"{n} outputs, max |diff| (relative above 1) {worst:.3g}{where}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--fmus", default=str(ROOT / "build"),
                    help="folder with Plant.fmu, Controller.fmu, CurrentLoop.fmu and "
                    "EMSVehicle.ssp (default build/)")
    ap.add_argument("--fmucheck", default=os.environ.get("FMUCHECK"))
    ap.add_argument("--fmusim", default=os.environ.get("FMUSIM"))
    ap.add_argument("--pyfmi-python", default=os.environ.get("PYFMI_PYTHON"))
    ap.add_argument("--omsimulator", default=os.environ.get("OMSIMULATOR"))
    ap.add_argument("--native", action="store_true",
                    help="also check the native twins (FMUS/native/*.fmu, "
                    "FMUS/EMSVehicle-native.ssp)")
    ap.add_argument("--stop-time", type=float, default=0.3, help="of the system runs")
    ap.add_argument("--pyfmi-child", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.pyfmi_child:
        return pyfmi_child(args.pyfmi_child)
    top = Path(args.fmus).resolve()  # the hosts run in temporary folders
    builds = [("", top, top / "EMSVehicle.ssp")]
    if args.native:
        builds.append(("native ", top / "native", top / "EMSVehicle-native.ssp"))
    missing = [p for _, fmus, ssp in builds
               for p in [*(fmus / f"{b}.fmu" for b in BLOCKS), ssp] if not p.exists()]
    if missing:
        print(f"check_hosts: {missing[0]} not found (python build_fmus.py)", file=sys.stderr)
        return 2
    t = Table()
    for prefix, fmus, ssp in builds:
        t.prefix = prefix
        hosts = (("fmuCheck", args.fmucheck, check_fmucheck, (fmus, t)),
                 ("fmusim", args.fmusim, check_fmusim, (fmus, t)),
                 ("PyFMI", args.pyfmi_python, check_pyfmi, (fmus, ssp, args.stop_time, t)),
                 ("OMSimulator", args.omsimulator, check_omsimulator,
                  (ssp, args.stop_time, t)))
        for name, path, check, rest in hosts:
            if not path:
                t.add(name, "-", "all", None, "not given")
                continue
            if os.sep in path:
                path = os.path.abspath(path)  # not resolved: a venv Python is a symlink
            try:
                check(path, *rest)
            except Exception as exc:  # one host's failure does not stop the others
                t.add(name, "?", "all", False, f"{type(exc).__name__}: {exc}"[:300])
    t.show()
    return 1 if t.failed() else 0


if __name__ == "__main__":
    sys.exit(main())
