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
