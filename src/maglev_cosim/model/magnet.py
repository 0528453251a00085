"""One U-magnet: force law, inductance and equilibrium currents (standard library only).

``F = k i^2 / gap^2`` with ``k = mu0 N^2 A / 4`` (paper eq. 1), and the coil's
``L(gap) = L_leak + 2 k / gap`` (ems-vehicle.md).
"""

from __future__ import annotations

import math

from .params import MU0


def force_constant(p: dict[str, float]) -> float:
    """k = mu0 N^2 A / 4 of one U-magnet [N m^2 / A^2] (paper eq. 1)."""
    return MU0 * p["N"] ** 2 * p["A"] / 4.0


def equilibrium_current(p: dict[str, float], gap: float) -> float:
    """Coil current at which four equal magnets carry the weight at `gap` [A]."""
    return gap * math.sqrt(p["M"] * p["g"] / (4.0 * force_constant(p)))


def inductance(p: dict[str, float], gap: float) -> float:
    """L(gap) = L_leak + 2 k / gap [H]."""
    return p["L_leak"] + 2.0 * force_constant(p) / gap
