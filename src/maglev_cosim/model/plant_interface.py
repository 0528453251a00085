"""The Plant's variables (standard library only; bundled into the Plant FMU)."""

from __future__ import annotations

from dataclasses import replace

from . import params
from .declaration import INPUT, OUTPUT, PARAMETER, BlockInterface, Variable, vector
from .declaration import param as _param

_P = params.VEHICLE
# at initialization the body rests on the stops, which the rail moves: every output
# may follow every rail input then
_RAILS = tuple(f"rail[{n}]" for n in range(1, 5))

PLANT = BlockInterface(
    name="Plant",
    description="EMS vehicle: rigid body in heave/roll/pitch, four U-magnets with coils, "
                "landing skids and catcher",
    default_step=params.PLANT_STEP,
    variables=tuple(
        [
            _param("M", "kg", "Total levitated mass", start=_P["M"], min=0.0,
                   min_exclusive=True),
            _param("g", "m/s2", "Gravitational acceleration", start=_P["g"], min=0.0),
            _param("J_alpha", "kg.m2", "Roll inertia about the x axis through the centre",
                   start=_P["J_alpha"], min=0.0, min_exclusive=True),
            _param("J_beta", "kg.m2", "Pitch inertia about the y axis through the centre",
                   start=_P["J_beta"], min=0.0, min_exclusive=True),
            _param("a", "m", "Magnet distance from the centre along x", start=_P["a"],
                   min=0.0, min_exclusive=True),
            _param("b", "m", "Magnet distance from the centre along y", start=_P["b"],
                   min=0.0, min_exclusive=True),
            _param("N", "1", "Turns per magnet", start=_P["N"], min=0.0, min_exclusive=True),
            _param("A", "m2", "Pole face area per magnet", start=_P["A"], min=0.0,
                   min_exclusive=True),
            _param("R", "Ohm", "Coil resistance", start=_P["R"], min=0.0, min_exclusive=True),
            _param("L_leak", "H", "Leakage inductance per coil (makes no force; what is "
                   "left of the inductance when the iron saturates)",
                   start=_P["L_leak"], min=0.0, min_exclusive=True),
            _param("gap_land", "m", "Gap when resting on the landing skids",
                   start=_P["gap_land"], min=0.0, min_exclusive=True),
            _param("gap_min", "m", "Gap at the catcher (must be below gap_land)",
                   start=_P["gap_min"], min=0.0, min_exclusive=True),
            _param("x_cg", "m", "Centre of gravity offset along x", start=0.0),
            _param("y_cg", "m", "Centre of gravity offset along y", start=0.0),
        ]
        + vector("dx", PARAMETER, "fixed", "m", "Placement error of magnet {n} along x")
        + vector("dy", PARAMETER, "fixed", "m", "Placement error of magnet {n} along y")
        + vector("dk", PARAMETER, "fixed", "1",
                 "Relative force-constant error of magnet {n} (k_n = k (1 + dk[{n}]))",
                 min=-1.0, min_exclusive=True)
        + [
            _param("z0", "m", "Initial centre gap (default: resting on the skids)",
                   start=_P["gap_land"], min=0.0, min_exclusive=True),
            _param("alpha0", "rad", "Initial roll angle", start=0.0),
            _param("beta0", "rad", "Initial pitch angle", start=0.0),
            _param("h_max", "s", "Largest internal integration step (RK4)",
                   start=params.PLANT_H_MAX, min=0.0, min_exclusive=True, max=1e-3),
            _param("B_sat", "T", "Saturation flux density of the magnet iron: above it the gap "
                   "flux no longer grows with the current", start=params.B_SAT, min=0.0,
                   min_exclusive=True),
            _param("R_open", "Ohm", "Resistance of the driver's protection circuit through "
                   "which an opened coil's current decays", start=params.R_OPEN, min=0.0,
                   min_exclusive=True, max=1e4),
            _param("gap_sensor_noise", "m", "Rms noise of the gap sensors (0: none)",
                   start=0.0, min=0.0),
            _param("gap_sensor_T", "s", "Time constant of the gap sensors' first-order lag "
                   "(0: none)", start=0.0, min=0.0),
            _param("i_sensor_noise", "A", "Rms noise of the current sensors (0: none)",
                   start=0.0, min=0.0),
            _param("i_sensor_T", "s", "Time constant of the current sensors' first-order lag "
                   "(0: none)", start=0.0, min=0.0),
            _param("sensor_Ts", "s", "Sample period of the sensors when they have noise or a "
                   "lag (an ideal sensor reads the true value at every instant)",
                   start=params.PLANT_STEP, min=1e-7, max=1e-2),
            _param("sensor_seed", "", "Seed of the sensor noise (the same seed, the same "
                   "noise, also after a reset)", start=0, type="Integer", min=0,
                   max=2**31 - 1),
        ]
        + vector("v", INPUT, "continuous", "V", "Voltage applied to coil {n}")
        + [
            Variable("F_ext", INPUT, "continuous", "N",
                     "External vertical force on the centre, positive downward (opens gaps)"),
            Variable("T_alpha", INPUT, "continuous", "N.m", "External roll torque about x"),
            Variable("T_beta", INPUT, "continuous", "N.m", "External pitch torque about y"),
        ]
        + vector("rail", INPUT, "continuous", "m",
                 "Track irregularity at magnet {n}, added to its gap (the skids and the "
                 "catcher belong to the track: they act on the gap including it)")
        + [
            Variable("m_load", INPUT, "continuous", "kg",
                     "Mass of a point payload on the carrier (0: none)", min=0.0),
            Variable("x_load", INPUT, "continuous", "m", "Position of the payload along x"),
            Variable("y_load", INPUT, "continuous", "m", "Position of the payload along y"),
        ]
        + vector("coil_fault", INPUT, "discrete", "",
                 "Fault of coil {n}: 0 healthy, 1 open circuit (its current decays through "
                 "R_open and it makes no force)", type="Integer", min=0, max=1)
        + vector("gap", OUTPUT, "continuous", "m", "True air gap at magnet {n}",
                 depends=("rail[{n}]",), depends_kind=("constant",))
        + vector("i", OUTPUT, "continuous", "A", "Current in coil {n}", depends=("rail[{n}]",))
        + [
            Variable("z", OUTPUT, "continuous", "m", "Air gap at the vehicle centre"),
            Variable("alpha", OUTPUT, "continuous", "rad", "Roll angle about x"),
            Variable("beta", OUTPUT, "continuous", "rad", "Pitch angle about y"),
        ]
        + vector("F", OUTPUT, "continuous", "N", "Attractive force of magnet {n}",
                 depends=("rail[{n}]",))
        + vector("gap_meas", OUTPUT, "continuous", "m",
                 "Air gap at magnet {n} as its sensor reads it (noise, lag)",
                 depends=("rail[{n}]",))
        + vector("i_meas", OUTPUT, "continuous", "A",
                 "Current of coil {n} as its sensor reads it (noise, lag)",
                 depends=("rail[{n}]",))
        + [
            Variable("gap_mean", OUTPUT, "continuous", "m", "Mean of the four true air gaps",
                     depends=tuple(f"rail[{n}]" for n in range(1, 5)),
                     depends_kind=("constant",) * 4),
        ]
        + vector("contact", OUTPUT, "discrete", "",
                 "Stop contact at magnet {n}: 1 on the skid, -1 on the catcher, 0 free",
                 type="Integer")
        + [
            Variable("steps", OUTPUT, "discrete", "", "Number of doStep calls so far",
                     type="Integer"),
        ]
    ),
)

PLANT = BlockInterface(
    PLANT.name, PLANT.description,
    tuple(replace(v, initial_depends=_RAILS) if v.causality == OUTPUT and v.name != "steps"
          else v for v in PLANT.variables),
    PLANT.default_step)
