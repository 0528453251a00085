"""Margins of the controller design, with scipy (host side only, never in an FMU)."""

from __future__ import annotations

import cmath
import math

import numpy as np
from scipy.optimize import brentq

from ..model.design import LoopGains, loop_gain


def phase_margin(p: dict[str, float], cl: dict[str, float], ts: float, mode: str,
                 g: LoopGains) -> tuple[float, float]:
    """(phase margin [deg], crossover [rad/s]) at the highest gain crossover of the
    sampled loop model (both delays, current loop), up to Nyquist."""
    w_lo, w_hi = g.pole / 20.0, min(50.0 * g.wc, math.pi / ts)
    ws = np.geomspace(w_lo, w_hi, 4001)

    def log_mag(w: float) -> float:
        return math.log(abs(loop_gain(p, cl, ts, mode, g, w)))

    mags = np.array([log_mag(w) for w in ws])
    cross = np.nonzero((mags[:-1] >= 0.0) & (mags[1:] < 0.0))[0]
    if cross.size == 0:
        raise ValueError(f"{mode} loop: no gain crossover between {w_lo:g} and {w_hi:g} rad/s")
    k = int(cross[-1])
    wc = brentq(log_mag, ws[k], ws[k + 1], xtol=1e-12, rtol=1e-14)
    ph = math.degrees(cmath.phase(loop_gain(p, cl, ts, mode, g, wc)))
    pm = (180.0 + ph + 180.0) % 360.0 - 180.0
    return pm, wc


def disturbance_response(p: dict[str, float], cl: dict[str, float], ts: float, mode: str,
                         g: LoopGains, times: np.ndarray) -> np.ndarray:
    """Step response of the mode coordinate to a unit step of the external generalised
    force on that mode (N for heave, N.m for roll and pitch), from the design's linear
    sampled-data loop model (both delays and holds, the P current loop, motional EMF),
    by inverting its frequency response.

    With the controller u = C q on the measurement, the loop closes to
    q / F = (L0 s + R + Kc D) / (den0 (1 + C P)), den0 the plant's denominator
    (`design.plant_response`), and the step response is
    y(t) = (2 / pi) int_0^inf Im T(jw) / w cos(w t) dw (T has a zero at s = 0: the
    integrator rejects a constant force)."""
    from ..model import design

    inertia, lever = design.mode_constants(p)[mode]
    _, k_i, k_z, l0 = design.operating_point(p)
    w = np.linspace(1e-3, 40.0 * g.wc, 200_001)
    s = 1j * w
    hold = np.exp(-s * cl["Ts"]) * (1.0 - np.exp(-s * cl["Ts"])) / (s * cl["Ts"])
    kc = cl["Kp"] * hold
    den0 = (inertia * s * s - 4.0 * lever**2 * k_z) * (l0 * s + p["R"] + kc) \
        + 4.0 * lever**2 * k_i**2 * s
    loop = np.array([loop_gain(p, cl, ts, mode, g, x) for x in w])
    t_f = (l0 * s + p["R"] + kc) / (den0 * (1.0 + loop))
    integrand = t_f.imag / w
    dw = w[1] - w[0]
    out = []
    for t in np.atleast_1d(times):
        f = integrand * np.cos(w * t)
        out.append((2.0 / math.pi) * dw * (f.sum() - 0.5 * (f[0] + f[-1])))
    return np.array(out)
