"""Recorded results of a run: a numpy structured array with `time` first, and its CSV."""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np


@dataclass
class Result:
    """Recorded variables: `data` is a numpy structured array, `time` first."""

    data: np.ndarray
    steps: dict[str, int]  # doStep calls made per component
    wall_seconds: float  # of the stepping loop only
    fmi_calls: int = 0
    # with run(time_calls=True): {(component, FMI function): [calls, seconds inside]}
    call_times: dict[tuple[str, str], list] | None = None

    def __getitem__(self, name: str) -> np.ndarray:
        return self.data[name]

    @property
    def names(self) -> tuple[str, ...]:
        return self.data.dtype.names

    def to_csv(self, path: str | Path) -> Path:
        """Every value exactly (shortest round-trip text), one row per output instant."""
        path = Path(path)
        with path.open("w", newline="") as f:
            w = csv.writer(f)
            w.writerow(self.names)
            cols = [self.data[n].tolist() for n in self.names]  # Python ints and floats
            for row in zip(*cols, strict=True):
                w.writerow([repr(x) for x in row])
        return path


def structured(names: list[str], int_names: set[str], rows: np.ndarray) -> np.ndarray:
    """A structured array from rows of floats: `time`, then `names` (Integer columns
    as int64)."""
    dtype = [("time", "f8")] + [(k, "i8" if k in int_names else "f8") for k in names]
    data = np.empty(len(rows), dtype=dtype)
    data["time"] = rows[:, 0]
    for c, key in enumerate(names):
        data[key] = rows[:, c + 1]
    return data
