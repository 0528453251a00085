"""Build build/Plant.fmu, build/Controller.fmu and build/CurrentLoop.fmu.

Usage: python build_fmus.py [--out build]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent
sys.path.insert(0, str(ROOT / "src"))  # works from a plain checkout too

from maglev_cosim.build import build_all  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=ROOT / "build", help="output folder")
    args = ap.parse_args(argv)
    for path in build_all(ROOT / "fmus", args.out):
        print(f"built {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
