"""Controller design: PID gains of the three mode loops from the plant parameters.

The rule is the loop-shaping rule of the reference (ems-vehicle.md, "Control"):
for each mode (heave, roll, pitch) with open-loop unstable pole p, a series PID
``Kx (1 + s/wz)(1 + wi/s)/(1 + s/wd)`` with crossover ``wc = 2.2 p``,
``wz = wc/3``, ``wi = wc/10``, ``wd = 8 wc``.  It is implemented in parallel form
(P and I on the error, D on the measurement through a first-order filter) with
``Kp = Kx (1 + wi/wz)``, ``Ki = Kx wi``, ``Kd = Kx / wz``, ``Tf = 1/wd``, and
``Kx`` is scaled so that the loop gain is exactly 1 at ``wc`` for the loop model
below.

Loop model, per mode m with inertia J, lever l (1, b, a) and force gain
k_i = 2 F0 / I0, stiffness k_z = 2 F0 / gap_nom at the nominal gap:

* mechanics ``J s^2 q = -4 l k_i i + 4 l^2 k_z q`` (coil currents i in mode
  coordinates);
* coil with motional EMF ``(L0 s + R) i = v + l k_i s q``;
* P current loop ``v = Kc D_c(s) (i_ref - i)``, D_c = one-sample delay and
  zero-order hold of the current loop;
* the discrete controller evaluated at ``z = exp(j w Ts)``, its one-sample
  computation delay and its zero-order hold.

The model ignores aliasing (standard for a sampled loop well below Nyquist)
and the voltage limit.  `loop_gain` is public: the margins are computed from it by
``maglev_cosim.ems.analysis`` (with scipy, outside the FMUs).

Standard library only: bundled into the Controller FMU (for its start values).
"""

from __future__ import annotations

import cmath
import math
from dataclasses import dataclass

from . import magnet
from . import params as _params

MODES = ("z", "alpha", "beta")


@dataclass(frozen=True)
class LoopGains:
    Kp: float
    Ki: float
    Kd: float
    Tf: float
    limit: float
    wc: float  # designed crossover [rad/s]
    pole: float  # open-loop unstable pole [rad/s]


def mode_constants(p: dict[str, float]) -> dict[str, tuple[float, float]]:
    """(inertia, lever) of each mode."""
    return {"z": (p["M"], 1.0), "alpha": (p["J_alpha"], p["b"]), "beta": (p["J_beta"], p["a"])}


def operating_point(p: dict[str, float]) -> tuple[float, float, float, float]:
    """(I0, k_i, k_z, L0) of one magnet at the nominal gap."""
    g0 = p["gap_nom"]
    i0 = magnet.equilibrium_current(p, g0)
    f0 = p["M"] * p["g"] / 4.0
    return i0, 2.0 * f0 / i0, 2.0 * f0 / g0, magnet.inductance(p, g0)


def _hold_delay(s: complex, ts: float) -> complex:
    """One-sample computation delay times a zero-order hold."""
    if ts <= 0.0:
        return 1.0
    return cmath.exp(-s * ts) * (1.0 - cmath.exp(-s * ts)) / (s * ts)


def plant_response(p: dict[str, float], cl: dict[str, float], mode: str, w: float) -> complex:
    """Mode plant from mode current reference to measured mode coordinate (sign flipped
    so that negative feedback through the controller stabilises it), at s = j w."""
    s = 1j * w
    inertia, lever = mode_constants(p)[mode]
    _, k_i, k_z, l0 = operating_point(p)
    kc = cl["Kp"] * _hold_delay(s, cl["Ts"])
    den = (inertia * s * s - 4.0 * lever**2 * k_z) * (l0 * s + p["R"] + kc) \
        + 4.0 * lever**2 * k_i**2 * s
    return 4.0 * lever * k_i * kc / den


def controller_response(g: LoopGains, ts: float, w: float) -> complex:
    """Discrete PID (feedback path, all terms on the measurement) at z = exp(j w Ts),
    including its computation delay and hold."""
    s = 1j * w
    z = cmath.exp(s * ts)
    a = math.exp(-ts / g.Tf)
    c = g.Kp + g.Ki * ts * z / (z - 1.0) + g.Kd / g.Tf * (z - 1.0) / (z - a)
    return c * _hold_delay(s, ts)


def loop_gain(p: dict[str, float], cl: dict[str, float], ts: float, mode: str,
              g: LoopGains, w: float) -> complex:
    return controller_response(g, ts, w) * plant_response(p, cl, mode, w)


def design_loop(p: dict[str, float], cl: dict[str, float], ts: float, mode: str,
                limit: float) -> LoopGains:
    """Gains of one mode loop by the reference's loop-shaping rule."""
    inertia, lever = mode_constants(p)[mode]
    _, _, k_z, _ = operating_point(p)
    pole = math.sqrt(4.0 * lever**2 * k_z / inertia)
    wc = 2.2 * pole
    wz, wi, wd = wc / 3.0, wc / 10.0, 8.0 * wc
    unit = LoopGains(1.0 + wi / wz, wi, 1.0 / wz, 1.0 / wd, limit, wc, pole)
    kx = 1.0 / abs(loop_gain(p, cl, ts, mode, unit, wc))
    return LoopGains(kx * unit.Kp, kx * unit.Ki, kx * unit.Kd, unit.Tf, limit, wc, pole)


def design_controller(vehicle: dict[str, float], current_loop: dict[str, float],
                      ts: float | None = None) -> dict:
    """Gains of the three loops and the bias current for a vehicle.

    `vehicle` needs M, g, J_alpha, J_beta, a, b, N, A, R, L_leak, gap_nom, I_max;
    `current_loop` needs Kp and Ts.  Returns {"z"|"alpha"|"beta": LoopGains,
    "I_bias": A}.  The bias current is the equilibrium current at the nominal gap
    raised by the P current loop's static droop Kp/(Kp + R), so the mode currents
    settle at zero.
    """
    ts = _params.CONTROLLER["Ts"] if ts is None else ts
    i0 = operating_point(vehicle)[0]
    i_bias = i0 * (current_loop["Kp"] + vehicle["R"]) / current_loop["Kp"]
    limits = {"z": vehicle["I_max"] - i_bias, "alpha": 0.25 * vehicle["I_max"],
              "beta": 0.25 * vehicle["I_max"]}
    out: dict = {m: design_loop(vehicle, current_loop, ts, m, limits[m]) for m in MODES}
    out["I_bias"] = i_bias
    return out


def gains_to_parameters(gains: dict) -> dict[str, float]:
    """The Controller's parameters for the result of `design_controller`."""
    out = {"I_bias": gains["I_bias"]}
    for m in MODES:
        g = gains[m]
        out.update({f"Kp_{m}": g.Kp, f"Ki_{m}": g.Ki, f"Kd_{m}": g.Kd, f"Tf_{m}": g.Tf,
                    f"i_{m}_max": g.limit})
    return out
