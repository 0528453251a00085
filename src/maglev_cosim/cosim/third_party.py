"""Run an SSP folder in libcosim (libcosimpy) or ecos (ecospy), in a process of its own.

Each engine loads its own copies of the FMUs' libraries and frees them its own way, so
it runs in a child process (``python -m maglev_cosim.third_party``) that writes the
recorded values to a .npy file; the parent never mixes two engines' FMU libraries.

Recording: after initialization and then after every `every`-th base step, the listed
variables ("Component.variable") are read through the engine's own getters.

Generic: imports nothing of any model; of this package only the libcosim scenario
loader (standard library).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np


def run_ecos(folder: str, base: float, n_ticks: int, every: int, record: list[str],
             types: list[str], components: list[str], parameter_set: str) -> dict:
    # ecos always steps components in parallel (TBB); the FMUs here share one Python
    # interpreter lock, so one CPU is faster and the results are the same
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    from ecospy import EcosLib, EcosSimulation, SimulationListener

    EcosLib.set_log_level("warn")
    ids = [n.replace(".", "::", 1) for n in record]
    rows: list[list[float]] = []

    with EcosSimulation(ssp_path=folder, step_size=base) as sim:
        getters = [sim.get_integer if t in ("Integer", "Enumeration") else sim.get_real
                   for t in types]

        class Recorder(SimulationListener):
            def post(self, info) -> None:  # noqa: ANN001 - ecospy's type
                if info.iterations % every == 0:
                    rows.append([info.time] + [g(n) for g, n in zip(getters, ids, strict=True)])

        sim.add_listener("maglev-cosim", Recorder())
        if not sim.init(start_time=0.0, parameter_set=parameter_set):
            raise RuntimeError(f"ecos: init failed: {EcosLib.get_last_error()}")
        rows.append([sim.get_time()] + [g(n) for g, n in zip(getters, ids, strict=True)])
        start = time.perf_counter()
        sim.step(n_ticks)
        wall = time.perf_counter() - start
        steps = {}
        for comp in components:
            try:
                steps[comp] = int(sim.get_integer(f"{comp}::steps"))
            except Exception:  # noqa: BLE001 - an FMU without a step counter
                pass
        sim.terminate()
    return {"rows": rows, "wall": wall, "steps": steps}


def run_libcosim(folder: str, base: float, n_ticks: int, every: int, record: list[str],
                 types: list[str], components: list[str], parameter_set: str,
                 scenario: str | None = None) -> dict:
    from libcosimpy import _internal
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.WARNING)
    ns = round(base * 1e9)
    if abs(ns - base * 1e9) > 1e-6 * base * 1e9:
        raise RuntimeError(f"libcosim: base step {base!r} s is not a whole number of ns")
    try:
        ex = CosimExecution.from_ssp_file(folder, step_size=ns)
    except AssertionError:
        raise RuntimeError(f"libcosim: {_internal.get_last_error_message()}") from None
    index = {s.name.decode(): s.index for s in ex.slave_infos()}
    refs = {n: {v.name.decode(): v.reference for v in ex.slave_variables(i)}
            for n, i in index.items()}
    last = CosimObserver.create_last_value()
    ex.add_observer(last)
    if scenario:
        from .libcosim_scenario import load_into

        load_into(ex, scenario)
    # one getter per recorded variable, grouped by slave and type for few calls
    groups: dict[tuple[int, bool], list[tuple[int, int]]] = {}
    for col, (name, typ) in enumerate(zip(record, types, strict=True)):
        comp, _, var = name.partition(".")
        key = (index[comp], typ in ("Integer", "Enumeration"))
        groups.setdefault(key, []).append((col, refs[comp][var]))

    def sample() -> list[float]:
        row = [0.0] * len(record)
        for (slave, is_int), cols in groups.items():
            vrs = [vr for _, vr in cols]
            vals = (last.last_integer_values(slave, vrs) if is_int
                    else last.last_real_values(slave, vrs))
            for (col, _), v in zip(cols, vals, strict=True):
                row[col] = v
        return row

    rows: list[list[float]] = []
    start = time.perf_counter()
    done = 0
    while done < n_ticks:
        k = min(every, n_ticks - done)
        if not ex.step(k):
            raise RuntimeError(f"libcosim: step failed at tick {done}: "
                               f"{_internal.get_last_error_message()}")
        done += k
        rows.append([ex.status().current_time / 1e9] + sample())
    wall = time.perf_counter() - start
    steps = {}
    for comp, i in index.items():
        if "steps" in refs[comp]:
            steps[comp] = int(last.last_integer_values(i, [refs[comp]["steps"]])[0])
    return {"rows": rows, "wall": wall, "steps": steps}


ENGINES = {"ecos": run_ecos, "libcosim": run_libcosim}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("engine", choices=sorted(ENGINES))
    ap.add_argument("folder")
    ap.add_argument("--base-step", type=float, required=True)
    ap.add_argument("--ticks", type=int, required=True)
    ap.add_argument("--every", type=int, default=1)
    ap.add_argument("--record", required=True,
                    help="JSON list of [Component.variable, FMI type]")
    ap.add_argument("--components", required=True, help="JSON list of component names")
    ap.add_argument("--parameter-set", required=True, help="name of the parameter sets")
    ap.add_argument("--scenario", default=None, help="libcosim scenario file (libcosim only)")
    ap.add_argument("--out", required=True, help=".npy for the rows; .json beside it")
    a = ap.parse_args(argv)
    pairs = json.loads(a.record)
    args = (a.folder, a.base_step, a.ticks, a.every, [p[0] for p in pairs],
            [p[1] for p in pairs], json.loads(a.components), a.parameter_set)
    if a.scenario:
        if a.engine != "libcosim":
            raise SystemExit("--scenario is for libcosim")
        res = run_libcosim(*args, scenario=a.scenario)
    else:
        res = ENGINES[a.engine](*args)
    np.save(a.out, np.asarray(res["rows"], dtype=float))
    Path(a.out).with_suffix(".json").write_text(json.dumps(
        {"wall": res["wall"], "steps": res["steps"]}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
