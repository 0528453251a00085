"""Current loop: the DSP's proportional coil current controller; plain model, stdlib only.

Per coil and sample (period Ts, see sampling.py): ``v = Kp (clip(i_ref, 0, I_max) - i)``
limited to [-V_max, V_max] (two-quadrant chopper).  Proportional only, as in the paper:
its static droop Kp / (Kp + R) is left to the position loop's integrators.
"""

from __future__ import annotations

from .current_loop_interface import CURRENT_LOOP
from .declaration import INPUT, names
from .sampling import SampledBlock, clamp


class CurrentLoop(SampledBlock):
    """Inputs i_ref[1..4], i[1..4]; outputs v[1..4]."""

    interface = CURRENT_LOOP
    computes = names("v")

    def configure(self) -> None:
        self._ir = self.interface.slots(INPUT, names("i_ref"))
        self._ii = self.interface.slots(INPUT, names("i"))

    def initial_outputs(self) -> list[float]:
        return [0.0] * 4

    def compute(self) -> list[float]:
        u, p, ir, ii = self.u, self.p, self._ir, self._ii
        kp, v_max, i_max = p["Kp"], p["V_max"], p["I_max"]
        return [clamp(kp * (clamp(u[ir[n]], 0.0, i_max) - u[ii[n]]), -v_max, v_max)
                for n in range(4)]
