"""The three FMUs of the EMS vehicle from their entry modules in ``fmus/<block>/``."""

from __future__ import annotations

from pathlib import Path

from ..fmi.build import FmuSpec, build_fmu
from .system import BLOCKS


def specs(fmus_root: Path) -> list[FmuSpec]:
    """Each block's FMU: its entry module and its documentation (readme, reference)."""
    out = []
    for block in BLOCKS.values():
        folder = fmus_root / block.folder
        docs = tuple(p for p in (folder / "readme.md", block.reference_csv(fmus_root))
                     if p.exists())
        out.append(FmuSpec(block.name, block.entry(fmus_root), docs))
    return out


def build_all(fmus_root: Path, out_dir: Path) -> list[Path]:
    return [build_fmu(spec, out_dir) for spec in specs(fmus_root)]
