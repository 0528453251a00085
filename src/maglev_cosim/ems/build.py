"""The three FMUs of the EMS vehicle from their entry modules in ``fmus/<block>/``, and
their native twins from the C models beside the Python ones."""

from __future__ import annotations

from pathlib import Path

from ..fmi.build import FmuSpec, build_fmu
from ..fmi.native_build import build_native_fmu
from .system import BLOCKS, PROJECT

# Each native twin's C model: its sources in src/maglev_cosim/model/ (the headers they
# include are found from them; the FMI layer is the same for all)
NATIVE_SOURCES: dict[str, tuple[str, ...]] = {
    "Plant": ("plant.c", "contact.c", "sensors.c"),
    "Controller": ("controller.c",),
    "CurrentLoop": ("current_loop.c",),
}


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


def build_native_all(out_dir: Path, fmus_root: Path | None = None) -> list[Path]:
    """<out_dir>/<Block>.fmu, the native twin of each block, with the Python FMU's
    documentation."""
    fmus_root = PROJECT / "fmus" if fmus_root is None else Path(fmus_root)
    docs = {s.name: s.documentation for s in specs(fmus_root)}
    return [build_native_fmu(block.interface, NATIVE_SOURCES[name], out_dir, docs[name])
            for name, block in BLOCKS.items()]
