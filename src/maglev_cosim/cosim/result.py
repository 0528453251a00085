"""Recorded results of a run: a numpy structured array with `time` first, and its CSV.

While a run goes, its rows are kept in chunks of about a megabyte (`Recorder`),
allocated as they fill: a long run holds only what it has recorded, and a run that
stops early (interrupted, an FMU failing) keeps every row it recorded.  The CSV is
written to a temporary file beside its destination, then renamed over it, so a
file of that name is either the previous one or complete.
"""

from __future__ import annotations

import csv
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

_CHUNK_BYTES = 1 << 20  # one chunk of the recorder
_CSV_ROWS = 4096  # rows converted to text at a time


@dataclass
class Result:
    """Recorded variables: `data` is a numpy structured array, `time` first.  A run
    that stopped before its stop time has `complete` False and `time_reached` the
    time it got to."""

    data: np.ndarray
    steps: dict[str, int]  # doStep calls made per component
    wall_seconds: float  # of the stepping loop only
    fmi_calls: int = 0
    # with run(time_calls=True): {(component, FMI function): [calls, seconds inside]}
    call_times: dict[tuple[str, str], list] | None = None
    complete: bool = True
    time_reached: float | None = None

    def __getitem__(self, name: str) -> np.ndarray:
        return self.data[name]

    @property
    def names(self) -> tuple[str, ...]:
        return self.data.dtype.names

    def to_csv(self, path: str | Path) -> Path:
        """Every value exactly (shortest round-trip text), one row per output instant.
        Written atomically: a temporary file in the same folder, renamed at the end."""
        path = Path(path)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        try:
            with os.fdopen(fd, "w", newline="") as f:
                w = csv.writer(f)
                w.writerow(self.names)
                for i in range(0, len(self.data), _CSV_ROWS):
                    block = self.data[i:i + _CSV_ROWS]
                    cols = [block[n].tolist() for n in self.names]  # Python ints, floats
                    w.writerows([repr(x) for x in row] for row in zip(*cols, strict=True))
            os.chmod(tmp, 0o666 & ~_umask())
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        return path


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


class Recorder:
    """Rows of `columns` floats, in chunks allocated as they fill."""

    def __init__(self, columns: int, chunk_rows: int | None = None) -> None:
        self.columns = columns
        self.chunk_rows = chunk_rows or max(16, _CHUNK_BYTES // (8 * max(1, columns)))
        self.chunks: list[np.ndarray] = []
        self._free = 0  # rows left in the last chunk
        self.n = 0

    def row(self) -> np.ndarray:
        """The next row, to fill."""
        if not self._free:
            self.chunks.append(np.empty((self.chunk_rows, self.columns)))
            self._free = self.chunk_rows
        r = self.chunks[-1][self.chunk_rows - self._free]
        self._free -= 1
        self.n += 1
        return r

    def free_rows(self) -> tuple[np.ndarray, int]:
        """The free rows of the last chunk (a new chunk when it is full), to fill in
        place and then `advance` over."""
        if not self._free:
            self.chunks.append(np.empty((self.chunk_rows, self.columns)))
            self._free = self.chunk_rows
        return self.chunks[-1][self.chunk_rows - self._free:], self._free

    def advance(self, k: int) -> None:
        """Count `k` rows of `free_rows` as filled."""
        if not 0 <= k <= self._free:
            raise ValueError(f"advance({k}) with {self._free} rows free")
        self._free -= k
        self.n += k

    def __len__(self) -> int:
        return self.n

    def last_time(self) -> float | None:
        """The first column of the last row."""
        if not self.n:
            return None
        return float(self.chunks[-1][self.chunk_rows - self._free - 1][0])

    def structured(self, names: list[str], int_names: set[str]) -> np.ndarray:
        """The rows as a structured array (see `structured`); the chunks are released
        as they are copied."""
        data = np.empty(self.n, dtype=_dtype(names, int_names))
        at = 0
        while self.chunks:
            chunk = self.chunks.pop(0)
            k = min(self.chunk_rows, self.n - at)
            _fill(data[at:at + k], names, chunk[:k])
            at += k
        self._free = 0
        return data


def _dtype(names: list[str], int_names: set[str]) -> list[tuple[str, str]]:
    return [("time", "f8")] + [(k, "i8" if k in int_names else "f8") for k in names]


def _fill(data: np.ndarray, names: list[str], rows: np.ndarray) -> None:
    data["time"] = rows[:, 0]
    for c, key in enumerate(names):
        data[key] = rows[:, c + 1]


def structured(names: list[str], int_names: set[str], rows: np.ndarray) -> np.ndarray:
    """A structured array from rows of floats: `time`, then `names` (Integer columns
    as int64)."""
    data = np.empty(len(rows), dtype=_dtype(names, int_names))
    if len(rows):
        _fill(data, names, rows)
    return data
