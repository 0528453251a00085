"""The CurrentLoop's variables (standard library only; bundled into its FMU)."""

from __future__ import annotations

from . import params
from .declaration import INPUT, OUTPUT, BlockInterface, Variable, vector
from .declaration import param as _param

_I = params.CURRENT_LOOP
_P = params.VEHICLE

CURRENT_LOOP = BlockInterface(
    name="CurrentLoop",
    description="Proportional coil current controller of the DSP, sampled, with a "
                "two-quadrant chopper voltage limit",
    default_step=_I["Ts"],
    variables=tuple(
        [
            _param("Ts", "s", "Sample period; outputs appear one period after their sample",
                   start=_I["Ts"], min=0.0, min_exclusive=True),
            _param("Kp", "V/A", "Proportional current gain", "tunable", start=_I["Kp"],
                   min=0.0, min_exclusive=True),
            _param("V_max", "V", "Chopper voltage limit (output in [-V_max, V_max])",
                   "tunable", start=_P["V_max"], min=0.0, min_exclusive=True),
            _param("I_max", "A", "Current reference limit (references are clipped to "
                   "[0, I_max])", "tunable", start=_P["I_max"], min=0.0, min_exclusive=True),
        ]
        + vector("i_ref", INPUT, "continuous", "A", "Current reference of coil {n}")
        + vector("i", INPUT, "continuous", "A", "Measured current of coil {n}")
        + vector("v", OUTPUT, "discrete", "V", "Voltage command to coil {n}")
        + [
            Variable("steps", OUTPUT, "discrete", "", "Number of doStep calls so far",
                     type="Integer"),
        ]
    ),
)
