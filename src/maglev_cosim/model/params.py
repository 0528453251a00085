"""Parameter set and sample rates of the reference (ems-vehicle.md).

Standard library only (bundled).  The blocks' declarations take their start values
from here, and the system's step sizes are the blocks' natural steps below.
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

# The plant exchanges voltages and currents with the current loop at its rate.
PLANT_STEP = CURRENT_LOOP["Ts"]

# Largest internal RK4 step of the plant [s]; the bound is argued in plant.py.
PLANT_H_MAX = 1e-4

# Saturation flux density of electrical steel [T] (the paper's lift stays near 0.6 T).
B_SAT = 1.5
# The driver's protection resistance an opened coil's current decays through [Ohm]:
# L / R_open is 0.9 ms at 11 mm, 1.8 ms at 5 mm.
R_OPEN = 100.0

# The paper's test: the lift runs this long [s].
LIFT_STOP_TIME = 1.5
