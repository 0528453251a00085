"""Controller: decoupled PID position control (paper section II.C); plain model, stdlib only.

Per sample k (period Ts, see sampling.py for when inputs are read and outputs shown):

1. modes from the four gaps by eq. 10:
   ``z = (g1+g2+g3+g4)/4``, ``alpha = (g1-g2+g3-g4)/(4b)``, ``beta = (-g1-g2+g3+g4)/(4a)``;
2. the gap command through a critically damped prefilter ``w^2/(s + w)^2``,
   discretised exactly for a command held over the sample, started at the
   measured gap at the first sample;
3. one PID per mode on the error ``e = measured - reference`` (positive when the
   gap is too large, which calls for more current): P and I on e, D on the
   measurement through a first-order filter Tf discretised exactly
   (``D(z) = Kd/Tf (z - 1)/(z - exp(-Ts/Tf))``), the integrator by backward
   Euler (``Ki Ts z/(z - 1)``); anti-windup by clamping: while the output is
   limited and the error drives it further, the integrator grows only up to
   what the limit leaves and never beyond;
4. the mode currents back to the coils by eq. 11:
   ``i_ref[n] = I_bias + i_z + sgn(y_n) i_alpha + sgn(x_n) i_beta``, each limited
   to [0, i_ref_max].
"""

from __future__ import annotations

import math

from .controller_interface import CONTROLLER
from .declaration import INPUT, names
from .sampling import SampledBlock, clamp

# sgn(y_n), sgn(x_n) of the magnets (-a, +b), (-a, -b), (+a, +b), (+a, -b)
SY = (1.0, -1.0, 1.0, -1.0)
SX = (-1.0, -1.0, 1.0, 1.0)
MODES = ("z", "alpha", "beta")


def gaps_to_modes(g: list[float], a: float, b: float) -> tuple[float, float, float]:
    """Paper eq. 10."""
    return ((g[0] + g[1] + g[2] + g[3]) / 4.0,
            (g[0] - g[1] + g[2] - g[3]) / (4.0 * b),
            (-g[0] - g[1] + g[2] + g[3]) / (4.0 * a))


def modes_to_gaps(z: float, alpha: float, beta: float, a: float, b: float) -> list[float]:
    """Paper eq. 11 (the plant's kinematics): gap[n] = z + y_n alpha + x_n beta."""
    return [z + SY[n] * b * alpha + SX[n] * a * beta for n in range(4)]


def allocate(i_bias: float, i_z: float, i_alpha: float, i_beta: float) -> list[float]:
    """Mode currents to the four coil references (eq. 11 columns), without limits."""
    return [i_bias + i_z + SY[n] * i_alpha + SX[n] * i_beta for n in range(4)]


def currents_to_modes(i: list[float]) -> tuple[float, float, float, float]:
    """Inverse of `allocate` on its range, plus the unused 'warp' pattern (bias, z, alpha,
    beta are not separable: returns (mean, roll, pitch, warp) with mean = I_bias + i_z)."""
    mean = (i[0] + i[1] + i[2] + i[3]) / 4.0
    roll = (i[0] - i[1] + i[2] - i[3]) / 4.0
    pitch = (-i[0] - i[1] + i[2] + i[3]) / 4.0
    warp = (i[0] - i[1] - i[2] + i[3]) / 4.0
    return mean, roll, pitch, warp


class Controller(SampledBlock):
    """Inputs gap[1..4], z_cmd, alpha_cmd, beta_cmd; outputs i_ref[1..4], z_ref, z_est,
    alpha_est, beta_est, i_z, i_alpha, i_beta."""

    interface = CONTROLLER
    computes = names("i_ref") + ("z_ref", "z_est", "alpha_est", "beta_est",
                                 "i_z", "i_alpha", "i_beta")

    def configure(self) -> None:
        p = self.p
        self._ig = self.interface.slots(INPUT, names("gap"))
        self._icmd = self.interface.slots(INPUT, ("z_cmd", "alpha_cmd", "beta_cmd"))
        ts, w = p["Ts"], p["w_ref"]
        e = math.exp(-w * ts)
        # exact transition matrix of x1' = x2, x2' = w^2 (r - x1) - 2 w x2
        self._phi = ((e * (1.0 + w * ts), e * ts), (-e * w * w * ts, e * (1.0 - w * ts)))
        self._loops = []
        for m in MODES:
            tf = p[f"Tf_{m}"]
            self._loops.append((p[f"Kp_{m}"], p[f"Ki_{m}"] * ts, p[f"Kd_{m}"] / tf,
                                math.exp(-ts / tf), p[f"i_{m}_max"]))

    def reset_state(self) -> None:
        self._started = False
        self._pre = [0.0, 0.0]  # prefilter state (z_ref, z_ref')
        self._xi = [0.0, 0.0, 0.0]  # integrators [A]
        self._xf = [0.0, 0.0, 0.0]  # derivative filter states (filtered measurement)

    def _gaps(self) -> list[float]:
        u, ig = self.u, self._ig
        return [u[ig[0]], u[ig[1]], u[ig[2]], u[ig[3]]]

    def initial_outputs(self) -> list[float]:
        z, al, be = gaps_to_modes(self._gaps(), self.p["a_model"], self.p["b_model"])
        return [0.0] * 4 + [z, z, al, be, 0.0, 0.0, 0.0]

    def dynamic_state(self) -> tuple:
        return (self._started, tuple(self._pre), tuple(self._xi), tuple(self._xf))

    def set_dynamic_state(self, state: tuple) -> None:
        self._started = state[0]
        self._pre, self._xi, self._xf = list(state[1]), list(state[2]), list(state[3])

    def compute(self) -> list[float]:
        u, p = self.u, self.p
        meas = gaps_to_modes(self._gaps(), p["a_model"], p["b_model"])
        z_cmd, alpha_cmd, beta_cmd = (u[k] for k in self._icmd)
        if not self._started:
            self._pre = [meas[0], 0.0]
            self._xf = list(meas)
            self._started = True
        # prefilter: output at this sample, then advance with the held command
        z_ref = self._pre[0]
        (f11, f12), (f21, f22) = self._phi
        d1, d2 = self._pre[0] - z_cmd, self._pre[1]
        self._pre = [z_cmd + f11 * d1 + f12 * d2, f21 * d1 + f22 * d2]
        refs = (z_ref, alpha_cmd, beta_cmd)
        out = []
        for j in range(3):
            kp, ki_ts, kd_tf, a_f, lim = self._loops[j]
            y = meas[j]
            e = y - refs[j]
            d = kd_tf * (y - self._xf[j])
            self._xf[j] = a_f * self._xf[j] + (1.0 - a_f) * y
            xi = self._xi[j] + ki_ts * e
            v = kp * e + xi + d
            # anti-windup: integrate only up to the limit, never further into it
            if v > lim and e > 0.0:
                xi = max(self._xi[j], lim - kp * e - d)
                v = kp * e + xi + d
            elif v < -lim and e < 0.0:
                xi = min(self._xi[j], -lim - kp * e - d)
                v = kp * e + xi + d
            self._xi[j] = xi
            out.append(clamp(v, -lim, lim))
        i_ref = [clamp(x, 0.0, p["i_ref_max"]) for x in allocate(p["I_bias"], *out)]
        return i_ref + [z_ref, meas[0], meas[1], meas[2]] + out
