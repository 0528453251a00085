"""The one declaration of every block's variables.

Names, units, causality, variability, start values, ranges, descriptions and
direct dependencies of the three blocks are declared here once.  The plain
models, the FMU wrappers, the model descriptions, the SSP connectors, the
orchestrator and the tests all read them from here.

Standard library only: this module is bundled into every FMU.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from . import design, params

PARAMETER = "parameter"
INPUT = "input"
OUTPUT = "output"

N_MAGNETS = 4


@dataclass(frozen=True)
class Variable:
    """One scalar FMI variable of a block."""

    name: str
    causality: str  # parameter | input | output
    variability: str  # fixed | tunable | continuous | discrete
    unit: str
    description: str
    start: float = 0.0
    type: str = "Real"  # Real | Integer
    min: float | None = None
    max: float | None = None
    # min is exclusive (a strictly positive quantity); FMI's own min is inclusive
    min_exclusive: bool = False
    # for outputs: names of the inputs this output depends on directly
    depends: tuple[str, ...] = ()

    def check(self, value: float) -> str | None:
        """Return why `value` is not acceptable for this variable, or None."""
        if not isinstance(value, (int, float)) or isinstance(value, bool):
            return f"is not a number ({value!r})"
        if not math.isfinite(value):
            return f"= {value!r} is not finite"
        if self.min is not None:
            if self.min_exclusive and not value > self.min:
                return f"= {value!r} must be > {self.min!r} {self.unit}".rstrip()
            if not self.min_exclusive and value < self.min:
                return f"= {value!r} must be >= {self.min!r} {self.unit}".rstrip()
        if self.max is not None and value > self.max:
            return f"= {value!r} must be <= {self.max!r} {self.unit}".rstrip()
        return None


@dataclass(frozen=True)
class BlockInterface:
    """The variables of one block, in value-reference order."""

    name: str  # FMU model name, e.g. "Plant"
    description: str
    variables: tuple[Variable, ...]
    default_step: float  # natural communication step size [s]
    _index: dict[str, int] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        index = {v.name: k for k, v in enumerate(self.variables)}
        if len(index) != len(self.variables):
            raise ValueError(f"{self.name}: duplicate variable names")
        object.__setattr__(self, "_index", index)
        for v in self.outputs:
            for d in v.depends:
                if d not in index or self.variables[index[d]].causality != INPUT:
                    raise ValueError(f"{self.name}.{v.name} depends on unknown input {d!r}")

    def __getitem__(self, name: str) -> Variable:
        try:
            return self.variables[self._index[name]]
        except KeyError:
            raise KeyError(f"{self.name} has no variable {name!r}") from None

    def __contains__(self, name: str) -> bool:
        return name in self._index

    def _select(self, causality: str) -> tuple[Variable, ...]:
        return tuple(v for v in self.variables if v.causality == causality)

    @property
    def parameters(self) -> tuple[Variable, ...]:
        return self._select(PARAMETER)

    @property
    def inputs(self) -> tuple[Variable, ...]:
        return self._select(INPUT)

    @property
    def outputs(self) -> tuple[Variable, ...]:
        return self._select(OUTPUT)

    def default_parameters(self) -> dict[str, float]:
        return {v.name: v.start for v in self.parameters}


def vector(name: str, causality: str, variability: str, unit: str, description: str,
           n: int = N_MAGNETS, **kwargs: object) -> list[Variable]:
    """Variables name[1..n] (FMI structured naming, 1-based); `{n}` in texts is the index."""
    depends = kwargs.pop("depends", ())
    start = kwargs.pop("start", 0.0)
    out = []
    for k in range(1, n + 1):
        deps = tuple(d.format(n=k) for d in depends)  # type: ignore[union-attr]
        s = start[k - 1] if isinstance(start, (list, tuple)) else start
        out.append(Variable(f"{name}[{k}]", causality, variability, unit,
                            description.format(n=k), start=s, depends=deps, **kwargs))
    return out


def _param(name: str, unit: str, description: str, variability: str = "fixed",
           **kwargs: object) -> Variable:
    return Variable(name, PARAMETER, variability, unit, description, **kwargs)


# --------------------------------------------------------------------------- plant

_P = params.VEHICLE

PLANT = BlockInterface(
    name="Plant",
    description="EMS vehicle: rigid body in heave/roll/pitch, four U-magnets with coils, "
                "landing skids and catcher",
    default_step=5e-5,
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
            _param("L_leak", "H", "Leakage inductance per coil (makes no force)",
                   start=_P["L_leak"], min=0.0),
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
        ]
        + vector("v", INPUT, "continuous", "V", "Voltage applied to coil {n}")
        + [
            Variable("F_ext", INPUT, "continuous", "N",
                     "External vertical force on the centre, positive downward (opens gaps)"),
            Variable("T_alpha", INPUT, "continuous", "N.m", "External roll torque about x"),
            Variable("T_beta", INPUT, "continuous", "N.m", "External pitch torque about y"),
        ]
        + vector("rail", INPUT, "continuous", "m",
                 "Track irregularity at magnet {n}, added to its gap")
        + vector("gap", OUTPUT, "continuous", "m", "Air gap at magnet {n} (as its sensor reads)",
                 depends=("rail[{n}]",))
        + vector("i", OUTPUT, "continuous", "A", "Current in coil {n}", depends=("rail[{n}]",))
        + [
            Variable("z", OUTPUT, "continuous", "m", "Air gap at the vehicle centre"),
            Variable("alpha", OUTPUT, "continuous", "rad", "Roll angle about x"),
            Variable("beta", OUTPUT, "continuous", "rad", "Pitch angle about y"),
        ]
        + vector("F", OUTPUT, "continuous", "N", "Attractive force of magnet {n}",
                 depends=("rail[{n}]",))
        + vector("contact", OUTPUT, "discrete", "",
                 "Stop contact at magnet {n}: 1 on the skid, -1 on the catcher, 0 free",
                 type="Integer")
        + [
            Variable("steps", OUTPUT, "discrete", "", "Number of doStep calls so far",
                     type="Integer"),
        ]
    ),
)

# ---------------------------------------------------------------------- controller

_G = design.design_controller(params.VEHICLE, params.CURRENT_LOOP)
_C = params.CONTROLLER


def _loop_params(mode: str, unit_err: str, what: str) -> list[Variable]:
    g = _G[mode]
    return [
        _param(f"Kp_{mode}", f"A/{unit_err}", f"Proportional gain of the {what} loop",
               "tunable", start=g.Kp, min=0.0),
        _param(f"Ki_{mode}", f"A/({unit_err}.s)", f"Integral gain of the {what} loop",
               "tunable", start=g.Ki, min=0.0),
        _param(f"Kd_{mode}", f"A.s/{unit_err}", f"Derivative gain of the {what} loop "
               "(on the measurement)", "tunable", start=g.Kd, min=0.0),
        _param(f"Tf_{mode}", "s", f"Derivative filter time constant of the {what} loop",
               "tunable", start=g.Tf, min=0.0, min_exclusive=True),
        _param(f"i_{mode}_max", "A", f"Output limit |i_{mode}| of the {what} loop",
               "tunable", start=g.limit, min=0.0),
    ]


CONTROLLER = BlockInterface(
    name="Controller",
    description="Decoupled PID position controller (paper eqs. 10 and 11), sampled",
    default_step=_C["Ts"],
    variables=tuple(
        [
            _param("Ts", "s", "Sample period; outputs appear one period after their sample",
                   start=_C["Ts"], min=0.0, min_exclusive=True),
            _param("a", "m", "Magnet distance from the centre along x (for eqs. 10, 11)",
                   start=_P["a"], min=0.0, min_exclusive=True),
            _param("b", "m", "Magnet distance from the centre along y (for eqs. 10, 11)",
                   start=_P["b"], min=0.0, min_exclusive=True),
            _param("I_bias", "A", "Bias current added to every coil reference", "tunable",
                   start=_G["I_bias"], min=0.0),
            _param("I_max", "A", "Coil current reference limit (references are in [0, I_max])",
                   "tunable", start=_P["I_max"], min=0.0, min_exclusive=True),
            _param("w_ref", "rad/s", "Bandwidth of the critically damped reference prefilter",
                   start=_C["w_ref"], min=0.0, min_exclusive=True),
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
        + vector("i_ref", OUTPUT, "discrete", "A", "Current reference of coil {n}")
        + [
            Variable("z_ref", OUTPUT, "discrete", "m", "Gap reference after the prefilter"),
            Variable("z_est", OUTPUT, "discrete", "m", "Centre gap from the four gaps (eq. 10a)"),
            Variable("alpha_est", OUTPUT, "discrete", "rad", "Roll from the four gaps (eq. 10b)"),
            Variable("beta_est", OUTPUT, "discrete", "rad", "Pitch from the four gaps (eq. 10c)"),
            Variable("i_z", OUTPUT, "discrete", "A", "Heave control current (mode coordinates)"),
            Variable("i_alpha", OUTPUT, "discrete", "A", "Roll control current"),
            Variable("i_beta", OUTPUT, "discrete", "A", "Pitch control current"),
            Variable("steps", OUTPUT, "discrete", "", "Number of doStep calls so far",
                     type="Integer"),
        ]
    ),
)

# --------------------------------------------------------------------- current loop

_I = params.CURRENT_LOOP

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

BLOCKS: dict[str, BlockInterface] = {b.name: b for b in (PLANT, CONTROLLER, CURRENT_LOOP)}

# The wiring of the reference: (from block, output) -> (to block, input)
CONNECTIONS: tuple[tuple[str, str, str, str], ...] = tuple(
    [("Controller", f"i_ref[{n}]", "CurrentLoop", f"i_ref[{n}]") for n in range(1, 5)]
    + [("Plant", f"i[{n}]", "CurrentLoop", f"i[{n}]") for n in range(1, 5)]
    + [("CurrentLoop", f"v[{n}]", "Plant", f"v[{n}]") for n in range(1, 5)]
    + [("Plant", f"gap[{n}]", "Controller", f"gap[{n}]") for n in range(1, 5)]
)


def check_parameters(block: BlockInterface, values: dict[str, float]) -> dict[str, float]:
    """Full parameter set of `block`: its defaults updated by `values`, each checked.

    Raises ParameterError naming the block, the variable and the value.
    """
    out = block.default_parameters()
    for name, value in values.items():
        if name not in out:
            raise params.ParameterError(block.name, name, value, "is not a parameter")
        out[name] = value
    for name, value in out.items():
        why = block[name].check(value)
        if why is not None:
            raise params.ParameterError(block.name, name, value, why)
    return out
