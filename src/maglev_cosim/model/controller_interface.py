"""The Controller's variables; its default gains come from the design rule (standard
library only; bundled into the Controller FMU)."""

from __future__ import annotations

from . import design, magnet, params
from .declaration import INPUT, OUTPUT, BlockInterface, Variable, vector
from .declaration import param as _param

_P = params.VEHICLE
_C = params.CONTROLLER
# the default gains, by the design rule for the reference vehicle and current loop
_G = design.gains_to_parameters(design.design_controller(_P, params.CURRENT_LOOP))
_K = magnet.force_constant(_P)
_GAPS = tuple(f"gap[{n}]" for n in range(1, 5))


def _loop_params(mode: str, unit_err: str, what: str) -> list[Variable]:
    return [
        _param(f"Kp_{mode}", f"A/{unit_err}", f"Proportional gain of the {what} loop",
               "tunable", start=_G[f"Kp_{mode}"], min=0.0),
        _param(f"Ki_{mode}", f"A/({unit_err}.s)", f"Integral gain of the {what} loop",
               "tunable", start=_G[f"Ki_{mode}"], min=0.0),
        _param(f"Kd_{mode}", f"A.s/{unit_err}", f"Derivative gain of the {what} loop "
               "(on the measurement)", "tunable", start=_G[f"Kd_{mode}"], min=0.0),
        _param(f"Tf_{mode}", "s", f"Derivative filter time constant of the {what} loop",
               "tunable", start=_G[f"Tf_{mode}"], min=0.0, min_exclusive=True),
        _param(f"i_{mode}_max", "A", f"Output limit |i_{mode}| of the {what} loop",
               "tunable", start=_G[f"i_{mode}_max"], min=0.0),
    ]


CONTROLLER = BlockInterface(
    name="Controller",
    description="Decoupled PID position controller (paper eqs. 10 and 11), sampled",
    default_step=_C["Ts"],
    variables=tuple(
        [
            _param("Ts", "s", "Sample period; outputs appear one period after their sample",
                   start=_C["Ts"], min=0.0, min_exclusive=True),
            # the controller's own model of the sensor geometry (the nominal design
            # values), not the plant's: a real controller does not know the true a, b
            _param("a_model", "m", "The controller's model of the magnet distance from the "
                   "centre along x (eqs. 10, 11; nominal Plant.a)",
                   start=_P["a"], min=0.0, min_exclusive=True),
            _param("b_model", "m", "The controller's model of the magnet distance from the "
                   "centre along y (eqs. 10, 11; nominal Plant.b)",
                   start=_P["b"], min=0.0, min_exclusive=True),
            _param("I_bias", "A", "Bias current added to every coil reference", "tunable",
                   start=_G["I_bias"], min=0.0),
            _param("i_ref_max", "A", "Largest coil current reference the controller issues "
                   "(references are in [0, i_ref_max]; its model of CurrentLoop.I_max)",
                   "tunable", start=_P["I_max"], min=0.0, min_exclusive=True),
            _param("w_ref", "rad/s", "Bandwidth of the critically damped reference prefilter",
                   start=_C["w_ref"], min=0.0, min_exclusive=True),
            _param("structure", "", "Control structure: 0 the paper's PID (bias current, D on "
                   "the measurement), 1 two-degree-of-freedom (feedforward of the current the "
                   "prefiltered reference needs, D on the error)", start=0, type="Integer",
                   min=0, max=1),
            _param("supervisor", "", "1: the supervisor lands on request and handles an open "
                   "coil; 0: the control law alone", start=1, type="Integer", min=0, max=1),
            # the controller's model of the plant, for the feedforward and the supervisor:
            # design values, which a real controller has instead of the true ones
            _param("M_model", "kg", "The controller's model of the levitated mass",
                   "tunable", start=_P["M"], min=0.0, min_exclusive=True),
            _param("g_model", "m/s2", "The controller's model of gravity", start=_P["g"],
                   min=0.0, min_exclusive=True),
            _param("k_model", "N.m2/A2", "The controller's model of the magnets' force "
                   "constant k = mu0 N^2 A / 4", "tunable", start=_K, min=0.0,
                   min_exclusive=True),
            _param("Kc_model", "V/A", "The controller's model of the current loop gain "
                   "(CurrentLoop.Kp), for its static droop", start=params.CURRENT_LOOP["Kp"],
                   min=0.0, min_exclusive=True),
            _param("R_model", "Ohm", "The controller's model of the coil resistance",
                   start=_P["R"], min=0.0),
            _param("gap_land_model", "m", "The controller's model of the skid height",
                   start=_P["gap_land"], min=0.0, min_exclusive=True),
            _param("liftoff_margin", "1", "Two-degree-of-freedom: on the skids the "
                   "feedforward asks at least this much more than the holding current",
                   "tunable", start=0.03, min=0.0, max=1.0),
            _param("v_land", "m/s", "Speed of the landing reference", "tunable",
                   start=0.01, min=0.0, min_exclusive=True, max=0.5),
            _param("land_margin", "m", "How far beyond the skids the landing reference goes",
                   "tunable", start=0.5e-3, min=0.0),
            _param("fault_ratio", "1", "A coil counts as open while its measured current is "
                   "below this fraction of its reference ...", "tunable", start=0.3,
                   min=0.0, max=1.0),
            _param("fault_min_ref", "A", "... the reference is above this ...", "tunable",
                   start=2.0, min=0.0),
            _param("fault_time", "s", "... for this long (the detection time)", "tunable",
                   start=0.005, min=0.0, min_exclusive=True),
            _param("fault_ramp", "s", "Fault landing: the currents ramp to zero in this time",
                   "tunable", start=0.05, min=0.0, min_exclusive=True),
            _param("hold_margin", "1", "With one coil open, levitate on three magnets when "
                   "each of their static forces is above this fraction of the weight, else "
                   "land", "tunable", start=0.02, min=0.0, max=1.0),
        ]
        + _loop_params("z", "m", "heave")
        + _loop_params("alpha", "rad", "roll")
        + _loop_params("beta", "rad", "pitch")
        + vector("gap", INPUT, "continuous", "m", "Measured air gap at magnet {n}",
                 start=_P["gap_land"])
        + [
            Variable("z_cmd", INPUT, "continuous", "m", "Commanded centre gap",
                     start=_P["gap_nom"], min=0.0),
            Variable("alpha_cmd", INPUT, "continuous", "rad", "Commanded roll angle"),
            Variable("beta_cmd", INPUT, "continuous", "rad", "Commanded pitch angle"),
        ]
        + vector("i", INPUT, "continuous", "A", "Measured current of coil {n} (for the "
                 "supervisor's fault detection)")
        + [
            Variable("land", INPUT, "discrete", "", "1 requests landing on the skids (and "
                     "keeps the vehicle parked); 0 lets it levitate at z_cmd",
                     type="Integer", min=0, max=1),
        ]
        + vector("i_ref", OUTPUT, "discrete", "A", "Current reference of coil {n}")
        + [
            # before the first sample these show the measured modes: at initialization
            # they follow the gap inputs
            Variable("z_ref", OUTPUT, "discrete", "m", "Gap reference after the prefilter",
                     initial_depends=_GAPS),
            Variable("z_est", OUTPUT, "discrete", "m", "Centre gap from the four gaps (eq. 10a)",
                     initial_depends=_GAPS),
            Variable("alpha_est", OUTPUT, "discrete", "rad", "Roll from the four gaps (eq. 10b)",
                     initial_depends=_GAPS),
            Variable("beta_est", OUTPUT, "discrete", "rad", "Pitch from the four gaps (eq. 10c)",
                     initial_depends=_GAPS),
            Variable("i_z", OUTPUT, "discrete", "A", "Heave control current (mode coordinates)"),
            Variable("i_alpha", OUTPUT, "discrete", "A", "Roll control current"),
            Variable("i_beta", OUTPUT, "discrete", "A", "Pitch control current"),
            Variable("mode", OUTPUT, "discrete", "", "Supervisor state: 0 parked, 1 lifting, "
                     "2 levitating, 3 landing, 4 fault landing, 5 levitating on three magnets",
                     type="Integer"),
        ]
        + vector("fault", OUTPUT, "discrete", "", "1 once coil {n} is detected open",
                 type="Integer")
        + [
            Variable("steps", OUTPUT, "discrete", "", "Number of doStep calls so far",
                     type="Integer"),
        ]
    ),
)
