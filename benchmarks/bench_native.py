"""The native twins and the compiled loop, side by side with libcosim and ecos.

Prints, as medians over --repeat interleaved runs of the 1.5 s lift (these machines are
noisy: read the ratios):

* loop wall seconds per simulated second and the real-time factor, on the native
  `.ssp`: the internal master's compiled loop, its Python loop, libcosim and ecos, all
  recording the same variables every 2e-4 s; and the ratios of libcosim and ecos to
  the compiled loop;
* whole-process seconds of `maglev-cosim run lift --native --engine E --no-plot`;
* on the Python FMUs: the compiled loop against the FMI-call floor (the time spent
  inside the FMUs' functions, which every engine pays);
* the physical limit: the three C models in a closed loop with no FMI
  (benchmarks/plain_loop.c), and whether it ends where the FMUs do, bit for bit.

  python benchmarks/bench_native.py [--repeat 3]
"""

from __future__ import annotations

import argparse
import ctypes
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from maglev_cosim.cosim import ssp  # noqa: E402
from maglev_cosim.cosim.engines import ENGINES, run_engine  # noqa: E402
from maglev_cosim.cosim.master import Simulation  # noqa: E402
from maglev_cosim.ems import lift  # noqa: E402
from maglev_cosim.ems.build import NATIVE_SOURCES  # noqa: E402
from maglev_cosim.ems.system import CONNECTIONS, INTERFACES, ticks  # noqa: E402
from maglev_cosim.fmi import native_build  # noqa: E402

STOP = 1.5
PYTHON_SSP = ROOT / "build" / "EMSVehicle.ssp"
NATIVE_SSP = ROOT / "build" / "EMSVehicle-native.ssp"


def median(xs: list[float]) -> float:
    return statistics.median(xs)


class _Block(ctypes.Structure):
    _fields_ = [("model", ctypes.c_void_p), ("init", ctypes.c_void_p),
                ("restart", ctypes.c_void_p), ("outputs", ctypes.c_void_p),
                ("step", ctypes.c_void_p), ("p", ctypes.c_void_p), ("u", ctypes.c_void_p),
                ("y", ctypes.c_void_p), ("ticks", ctypes.c_int64)]


class _Wire(ctypes.Structure):
    _fields_ = [("dst", ctypes.c_int32), ("k", ctypes.c_int32), ("src", ctypes.c_int32),
                ("j", ctypes.c_int32)]


class PlainLoop:
    """The three C models wired as the system, with the SSP's parameters."""

    def __init__(self, work: Path) -> None:
        system = ssp.read(NATIVE_SSP)
        names = list(INTERFACES)
        tk = ticks()
        self.keep: list[object] = []
        self.blocks = (_Block * len(names))()
        self.outputs: dict[str, object] = {}
        for i, name in enumerate(names):
            itf = INTERFACES[name]
            lib = ctypes.CDLL(str(native_build.model_library(itf, NATIVE_SOURCES[name], work)))
            size = ctypes.c_size_t.in_dll(lib, "MODEL_SIZE").value
            values = {**itf.default_parameters(), **system.components[name].parameters}
            p = (ctypes.c_double * len(itf.parameters))(
                *[float(values[v.name]) for v in itf.parameters])
            u = (ctypes.c_double * len(itf.inputs))(*[v.start for v in itf.inputs])
            y = (ctypes.c_double * len(itf.outputs))()
            model = ctypes.create_string_buffer(size)
            self.keep += [lib, p, u, y, model]
            self.outputs[name] = y
            fn = {n: ctypes.cast(getattr(lib, f"model_{n}"), ctypes.c_void_p).value
                  for n in ("init", "restart", "outputs", "step")}
            self.blocks[i] = _Block(ctypes.addressof(model), fn["init"], fn["restart"],
                                    fn["outputs"], fn["step"], ctypes.addressof(p),
                                    ctypes.addressof(u), ctypes.addressof(y), tk[name])
        wires = [(names.index(d), INTERFACES[d].slot("input", di), names.index(s),
                  INTERFACES[s].slot("output", so)) for s, so, d, di in CONNECTIONS]
        self.wires = (_Wire * len(wires))(*[_Wire(*w) for w in wires])
        src = work / "plain_loop.so"
        subprocess.run(["gcc", "-O2", "-ffp-contract=off", "-std=c11", "-fPIC", "-shared",
                        str(Path(__file__).with_name("plain_loop.c")), "-o", str(src)],
                       check=True)
        self.lib = ctypes.CDLL(str(src))
        self.lib.plain_run.restype = ctypes.c_int
        self.base = min(INTERFACES[n].default_step for n in names)

    def run(self, stop: float) -> float:
        why = ctypes.create_string_buffer(4096)
        n_ticks = round(stop / self.base)
        t = time.perf_counter()
        st = self.lib.plain_run(self.blocks, ctypes.c_int64(len(self.blocks)), self.wires,
                                ctypes.c_int64(len(self.wires)), ctypes.c_double(0.0),
                                ctypes.c_double(self.base), ctypes.c_int64(n_ticks), why,
                                ctypes.c_size_t(4096))
        took = time.perf_counter() - t
        if st:
            raise RuntimeError(f"plain loop: block {st - 1}: {why.value.decode()}")
        return took

    def output(self, block: str, name: str) -> float:
        return self.outputs[block][INTERFACES[block].slot("output", name)]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    if not NATIVE_SSP.exists() or not PYTHON_SSP.exists():
        subprocess.run([sys.executable, str(ROOT / "build_fmus.py")], check=True)
    rec = lift.LIFT_RECORD
    kinds = ["compiled", "python loop", *[e for e in ENGINES if e != "internal"]]
    loop: dict[str, list[float]] = {k: [] for k in kinds}
    proc: dict[str, list[float]] = {e: [] for e in ENGINES}
    py_loop, py_floor, plain = [], [], []
    with tempfile.TemporaryDirectory() as work:
        plain_loop = PlainLoop(Path(work))
        for k in range(args.repeat):  # interleaved, so drifts in load hit all alike
            r = Simulation(NATIVE_SSP).run(STOP, record=rec, output_interval=2e-4,
                                           loop="compiled")
            loop["compiled"].append(r.wall_seconds / STOP)
            end = r
            r = Simulation(NATIVE_SSP).run(STOP, record=rec, output_interval=2e-4,
                                           loop="python")
            loop["python loop"].append(r.wall_seconds / STOP)
            for e in ENGINES:
                if e != "internal":
                    r = run_engine(e, NATIVE_SSP, stop_time=STOP, record=rec,
                                   output_interval=2e-4)
                    loop[e].append(r.wall_seconds / STOP)
            for e in ENGINES:
                with tempfile.TemporaryDirectory() as out:
                    t = time.perf_counter()
                    subprocess.run([sys.executable, "-m", "maglev_cosim.ems.cli", "run",
                                    "lift", "--native", "--engine", e, "--no-plot",
                                    "--quiet", "--out", out], check=True, capture_output=True,
                                   cwd=ROOT)
                    proc[e].append(time.perf_counter() - t)
            r = Simulation(PYTHON_SSP).run(STOP, record=rec, output_interval=2e-4,
                                           loop="compiled")
            py_loop.append(r.wall_seconds / STOP)
            r = Simulation(PYTHON_SSP).run(STOP, record=rec, output_interval=2e-4,
                                           loop="compiled", time_calls=True)
            py_floor.append(sum(sec for _, sec in r.call_times.values()) / STOP)
            plain.append(plain_loop.run(STOP) / STOP)
            print(f"run {k + 1}/{args.repeat} done", file=sys.stderr, flush=True)
        same = all(plain_loop.output("Plant", f"gap[{n}]") == end[f"Plant.gap[{n}]"][-1]
                   for n in range(1, 5))

    c = median(loop["compiled"])
    print(f"\nlift, {STOP} s simulated, {args.repeat} interleaved runs each, medians\n")
    print("native FMUs (build/EMSVehicle-native.ssp):")
    print(f"  {'':26s}{'s per sim s':>12s}{'x real time':>12s}{'/ compiled':>12s}")
    for kind in kinds:
        m = median(loop[kind])
        print(f"  {kind + ' loop' if kind in ENGINES else kind:26s}{m:12.4f}{1 / m:12.1f}"
              f"{m / c:12.2f}")
    p0 = median(proc["internal"])
    print("\n  whole process (maglev-cosim run lift --native --no-plot), s:")
    for e in ENGINES:
        print(f"  {e:26s}{median(proc[e]):12.3f}{'':12s}{median(proc[e]) / p0:12.2f}")
    pl, fl = median(py_loop), median(py_floor)
    print("\nPython FMUs (build/EMSVehicle.ssp), compiled loop:")
    print(f"  loop {pl:.3f} s per sim s; floor (inside the FMUs' functions) {fl:.3f}; "
          f"loop / floor = {pl / fl:.3f}")
    m = median(plain)
    print("\nphysical limit: the three C models, no FMI (benchmarks/plain_loop.c):")
    print(f"  {m:.4f} s per sim s = {1 / m:.0f}x real time; compiled native loop / plain = "
          f"{c / m:.2f}; final gaps equal to the FMU run's bit for bit: {same}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
