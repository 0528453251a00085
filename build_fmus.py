"""Build the three FMUs and pack the SSP.

Writes build/Plant.fmu, build/Controller.fmu, build/CurrentLoop.fmu and
build/EMSVehicle.ssp (ssp/SystemStructure.ssd at the root, the FMUs and the
ssp/resources/*.ssv parameter sets under resources/); and the native twins
build/native/<Block>.fmu (compiled from the C models) packed the same way into
build/EMSVehicle-native.ssp; and compiles the master's stepping loop (cached, see
maglev_cosim/cosim/compiled.py).

  python build_fmus.py                    # build all
  python build_fmus.py --regenerate-ssp   # rewrite ssp/ from the declarations first
  python build_fmus.py --write-references # rewrite fmus/*/<Block>_ref.csv first
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent
sys.path.insert(0, str(ROOT / "src"))  # works from a plain checkout too

from maglev_cosim.cosim import compiled, ssp  # noqa: E402
from maglev_cosim.ems import reference, ssp_writer  # noqa: E402
from maglev_cosim.ems.build import build_all, build_native_all  # noqa: E402
from maglev_cosim.ems.system import SYSTEM_NAME  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=ROOT / "build", help="output folder")
    ap.add_argument("--regenerate-ssp", action="store_true",
                    help="rewrite ssp/ from the interface declarations before packing")
    ap.add_argument("--write-references", action="store_true",
                    help="rewrite fmus/<block>/<Block>_ref.csv from the plain models first")
    args = ap.parse_args(argv)
    if args.write_references:
        for path in reference.write(ROOT / "fmus"):
            print(f"wrote {path}")
    if args.regenerate_ssp:
        for path in ssp_writer.write_sources(ROOT / "ssp"):
            print(f"wrote {path}")
    for path in build_all(ROOT / "fmus", args.out):
        print(f"built {path}")
    archive = ssp_writer.pack(ROOT / "ssp", args.out, args.out / f"{SYSTEM_NAME}.ssp")
    ssp.read(archive)  # the packed system must read back and validate
    print(f"packed {archive}")
    native = args.out / "native"
    for path in build_native_all(native, ROOT / "fmus"):
        print(f"built {path}")
    archive = ssp_writer.pack(ROOT / "ssp", native, args.out / f"{SYSTEM_NAME}-native.ssp")
    ssp.read(archive)
    print(f"packed {archive}")
    why = compiled.available()  # the master's C loop, compiled now rather than at first use
    print("compiled the stepping loop" if why is None else
          f"note: no compiled stepping loop ({why}): the master will run its Python loop")
    return 0


if __name__ == "__main__":
    sys.exit(main())
