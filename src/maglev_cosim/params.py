"""Parameter set of the reference (ems-vehicle.md) and the quantities derived from it.

Standard library only: bundled into every FMU.
"""

from __future__ import annotations

import math

MU0 = 4.0e-7 * math.pi  # H/m

VEHICLE: dict[str, float] = {
    "M": 200.0,  # kg
    "g": 9.81,  # m/s^2
    "J_alpha": 12.0,  # kg m^2
    "J_beta": 25.0,  # kg m^2
    "a": 0.50,  # m
    "b": 0.35,  # m
    "N": 800.0,
    "A": 2.0e-3,  # m^2
    "R": 2.0,  # Ohm
    "L_leak": 0.02,  # H
    "gap_land": 11e-3,  # m
    "gap_min": 1e-3,  # m
    "gap_nom": 5e-3,  # m
    "V_max": 150.0,  # V
    "I_max": 20.0,  # A
}

CONTROLLER: dict[str, float] = {
    "Ts": 2e-4,  # s, dSPACE position loop at 5 kHz
    "w_ref": 10.0,  # rad/s, prefilter
}

CURRENT_LOOP: dict[str, float] = {
    "Ts": 5e-5,  # s, DSP current loop at 20 kHz
    "Kp": 168.0,  # V/A
}

# Largest internal RK4 step of the plant [s]; the bound is argued in plant.py.
PLANT_H_MAX = 1e-4


class ParameterError(ValueError):
    """A value that a block cannot take: names the block, the variable and the value."""

    def __init__(self, block: str, name: str, value: object, why: str) -> None:
        self.block, self.name, self.value = block, name, value
        super().__init__(f"{block}: {name} {why}" if why.startswith("=")
                         else f"{block}: {name} = {value!r} {why}")


def force_constant(p: dict[str, float]) -> float:
    """k = mu0 N^2 A / 4 of one U-magnet [N m^2 / A^2] (paper eq. 1)."""
    return MU0 * p["N"] ** 2 * p["A"] / 4.0


def equilibrium_current(p: dict[str, float], gap: float) -> float:
    """Coil current at which four equal magnets carry the weight at `gap` [A]."""
    return gap * math.sqrt(p["M"] * p["g"] / (4.0 * force_constant(p)))


def inductance(p: dict[str, float], gap: float) -> float:
    """L(gap) = L_leak + 2 k / gap [H]."""
    return p["L_leak"] + 2.0 * force_constant(p) / gap


class ModelError(RuntimeError):
    """A run-time failure of a block: names the block, the variable and the value."""
