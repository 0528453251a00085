"""Deterministic zip archives (standard library only): the same files give the same bytes.

Entries are sorted, dated 1980-01-01, marked as Unix regular files (0644, or 0755 for
shared libraries), and compressed the same way, so an FMU or an SSP built twice from
the same sources is the same file.
"""

from __future__ import annotations

import zipfile
from collections.abc import Iterable
from pathlib import Path

_EPOCH = (1980, 1, 1, 0, 0, 0)


def write_zip(path: Path, entries: Iterable[tuple[str, bytes]]) -> Path:
    """Write `entries` (archive name, content) to `path`."""
    items = sorted(entries, key=lambda e: e[0])
    names = [n for n, _ in items]
    if len(set(names)) != len(names):
        raise ValueError(f"{path}: duplicate archive entries")
    with zipfile.ZipFile(path, "w") as z:
        for name, data in items:
            info = zipfile.ZipInfo(name, date_time=_EPOCH)
            info.create_system = 3  # Unix: the mode bits below are meaningful
            mode = 0o755 if name.endswith((".so", ".dylib", ".dll")) else 0o644
            info.external_attr = (0o100000 | mode) << 16
            info.compress_type = zipfile.ZIP_DEFLATED
            z.writestr(info, data, compresslevel=9)
    return path


def folder_entries(folder: Path) -> list[tuple[str, bytes]]:
    """Every file under `folder` as (relative name, content)."""
    return [(f.relative_to(folder).as_posix(), f.read_bytes())
            for f in sorted(Path(folder).rglob("*")) if f.is_file()]
