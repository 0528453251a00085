"""Current loop: the DSP's proportional coil current controller; plain model, stdlib only.

Per coil and sample (period Ts, see sampling.py): ``v = Kp (clip(i_ref, 0, I_max) - i)``
limited to [-V_max, V_max] (two-quadrant chopper).  Proportional only, as in the paper:
its static droop Kp / (Kp + R) is left to the position loop's integrators.
"""

from __future__ import annotations

from .interface import CURRENT_LOOP
from .sampling import SampledBlock, clamp


class CurrentLoop(SampledBlock):
    """Inputs u: i_ref[1..4], i[1..4].  Outputs: v[1..4]."""

    interface = CURRENT_LOOP

    def initial_outputs(self) -> list[float]:
        return [0.0] * 4

    def compute(self) -> list[float]:
        u, p = self.u, self.p
        kp, v_max, i_max = p["Kp"], p["V_max"], p["I_max"]
        return [clamp(kp * (clamp(u[n], 0.0, i_max) - u[4 + n]), -v_max, v_max)
                for n in range(4)]
