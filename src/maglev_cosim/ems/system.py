"""The EMS vehicle as a system: blocks, FMU sources, wiring, rates and parameter sets.

Declared once here and read by the SSP writer, the builder, the plain closed loop,
the command line and the tests.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from ..model import params
from ..model.controller_interface import CONTROLLER
from ..model.current_loop_interface import CURRENT_LOOP
from ..model.declaration import BlockInterface
from ..model.plant_interface import PLANT

SYSTEM_NAME = "EMSVehicle"
# what build_fmus.py writes (relative to the working folder, as the CLI takes them): the
# system with the Python FMUs, and with their native twins (build/native/*.fmu)
DEFAULT_SSP = Path("build") / f"{SYSTEM_NAME}.ssp"
NATIVE_SSP = Path("build") / f"{SYSTEM_NAME}-native.ssp"
# the project's top folder (fmus/, ssp/, build/), for a checkout or an editable install
PROJECT = Path(__file__).resolve().parents[3]


@dataclass(frozen=True)
class Block:
    interface: BlockInterface
    folder: str  # fmus/<folder>/ holds <folder>_fmu.py, readme.md, <Name>_ref.csv
    parameter_set: str  # its parameters: resources/<parameter_set>.ssv

    @property
    def name(self) -> str:
        return self.interface.name

    @property
    def step_size(self) -> float:
        return self.interface.default_step

    def entry(self, fmus_root: Path) -> Path:
        return fmus_root / self.folder / f"{self.folder}_fmu.py"

    def reference_csv(self, fmus_root: Path) -> Path:
        return fmus_root / self.folder / f"{self.name}_ref.csv"


BLOCKS: dict[str, Block] = {b.name: b for b in (
    Block(PLANT, "plant", "Vehicle"),
    Block(CONTROLLER, "controller", "Controller"),
    Block(CURRENT_LOOP, "current_loop", "CurrentLoop"),
)}
INTERFACES: dict[str, BlockInterface] = {n: b.interface for n, b in BLOCKS.items()}

# each block at its natural rate (the paper's dSPACE/DSP split)
STEP_SIZES: dict[str, float] = {n: b.step_size for n, b in BLOCKS.items()}
BASE_STEP = min(STEP_SIZES.values())
STOP_TIME = params.LIFT_STOP_TIME
# every parameter set carries this one name: ecos applies the sets of one name only
PARAMETER_SET_NAME = "initialValues"

# The wiring: (from block, output) -> (to block, input); the controller and the current
# loop see the sensors' readings, never the true values
CONNECTIONS: tuple[tuple[str, str, str, str], ...] = tuple(
    [("Controller", f"i_ref[{n}]", "CurrentLoop", f"i_ref[{n}]") for n in range(1, 5)]
    + [("Plant", f"i_meas[{n}]", "CurrentLoop", f"i[{n}]") for n in range(1, 5)]
    + [("CurrentLoop", f"v[{n}]", "Plant", f"v[{n}]") for n in range(1, 5)]
    + [("Plant", f"gap_meas[{n}]", "Controller", f"gap[{n}]") for n in range(1, 5)]
    + [("Plant", f"i_meas[{n}]", "Controller", f"i[{n}]") for n in range(1, 5)]
)

# Connected inputs a replacement block may lack: the supervisor's current measurements
# (a controller from another tool that has no supervisor needs only the gaps)
OPTIONAL_INPUTS: dict[str, tuple[str, ...]] = {
    "Controller": tuple(f"i[{n}]" for n in range(1, 5)),
}

# Facts of the plant that another block keeps its own model of, by design: the
# controller's transform uses the geometry it was designed for, and its reference
# limit is its own.  Changing the left one leaves the right one where it is (the
# command line says so).
MODEL_COPIES: dict[str, str] = {
    "Plant.a": "Controller.a_model",
    "Plant.b": "Controller.b_model",
    "CurrentLoop.I_max": "Controller.i_ref_max",
}


def ticks(base_step: float = BASE_STEP) -> dict[str, int]:
    """Each block's step in base ticks."""
    out = {}
    for name, dt in STEP_SIZES.items():
        n = round(dt / base_step)
        if n < 1 or not math.isclose(n * base_step, dt, rel_tol=1e-9):
            raise ValueError(f"{name}: step {dt!r} s is not a multiple of {base_step!r} s")
        out[name] = n
    return out


def _check() -> None:
    for s, so, d, di in CONNECTIONS:  # the wiring names declared variables only
        if so not in INTERFACES[s] or di not in INTERFACES[d]:
            raise ValueError(f"connection {s}.{so} -> {d}.{di}: no such variable")
    ticks()  # every rate is a whole multiple of the base step


_check()
