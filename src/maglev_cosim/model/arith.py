"""Arithmetic whose rounding must not depend on the Python version (standard library
only; bundled).

From Python 3.12 on, ``sum()`` of floats is compensated (Neumaier): more accurate, but
no longer the plain left-to-right additions that Python 3.11 made and that the native
twins (the C models beside these modules) make.  The models add with `add` instead,
so that the Python and C blocks agree bit for bit on every Python.
"""

from __future__ import annotations

from collections.abc import Iterable


def add(terms: Iterable[float]) -> float:
    """The terms added left to right from 0 (what ``sum`` did before Python 3.12)."""
    total = 0.0
    for x in terms:
        total += x
    return total
