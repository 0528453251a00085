"""SI base-unit exponents of every unit the blocks declare (standard library only).

Used for the FMUs' UnitDefinitions and the SSP's Units, so a tool can check that
connected variables have the same dimension.
"""

from __future__ import annotations

BASE = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")

# unit name -> exponents of BASE
UNITS: dict[str, dict[str, int]] = {
    "1": {},
    "kg": {"kg": 1},
    "m": {"m": 1},
    "m2": {"m": 2},
    "s": {"s": 1},
    "A": {"A": 1},
    "rad": {"rad": 1},
    "m/s2": {"m": 1, "s": -2},
    "rad/s": {"rad": 1, "s": -1},
    "kg.m2": {"kg": 1, "m": 2},
    "N": {"kg": 1, "m": 1, "s": -2},
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "V": {"kg": 1, "m": 2, "s": -3, "A": -1},
    "Ohm": {"kg": 1, "m": 2, "s": -3, "A": -2},
    "V/A": {"kg": 1, "m": 2, "s": -3, "A": -2},
    "H": {"kg": 1, "m": 2, "s": -2, "A": -2},
    "T": {"kg": 1, "s": -2, "A": -1},
    "A/m": {"A": 1, "m": -1},
    "A/(m.s)": {"A": 1, "m": -1, "s": -1},
    "A.s/m": {"A": 1, "s": 1, "m": -1},
    "A/rad": {"A": 1, "rad": -1},
    "A/(rad.s)": {"A": 1, "rad": -1, "s": -1},
    "A.s/rad": {"A": 1, "s": 1, "rad": -1},
    "m/s": {"m": 1, "s": -1},
    "N.m2/A2": {"kg": 1, "m": 3, "s": -2, "A": -2},
}


def base_units(unit: str) -> dict[str, int]:
    try:
        return UNITS[unit]
    except KeyError:
        raise KeyError(f"unit {unit!r} is not in maglev_cosim.units.UNITS") from None
