"""The controller design and its exact sampled-data margins (``maglev-cosim design``).

The gains come from the loop-shaping rule (`maglev_cosim.model.design`), designed at
the vehicle's ``gap_nom``.  Each mode loop (heave z, roll alpha, pitch beta) is then
modelled exactly as the sampled-data system it is, at operating gaps g0 (the vehicle
with ``gap_nom = g0``, linearised at its equilibrium current):

* mechanics ``J q'' = -4 l k_i i + 4 l^2 k_z q + F`` (F the external generalised
  force: N for heave, N.m for roll and pitch) and coil ``L0 i' + R i = v + l k_i q'``,
  state ``x = [q, q', i]``;
* the current loop samples ``i`` every Tc and applies ``v = Kc (i_ref - i)`` one
  sample later, held: the plant discretised with a zero-order hold at Tc and closed
  with that delay (state ``[x, v]``);
* the fast loop lifted to the controller's period Ts = N Tc: ``i_ref`` and F held
  over N fast steps, q sampled every N-th, ``Phi = Af^N``, ``Gamma = sum Af^j Bf``;
* the controller's PID exactly as ``model/controller.py`` computes it
  ``C(z) = Kp + Ki Ts z/(z - 1) + Kd/Tf (z - 1)/(z - exp(-Ts/Tf))`` (all terms on the
  measurement for the loop) and its one-sample delay ``z^-1``.

The loop gain, broken at the current reference, is ``L(z) = -G(z) C(z) z^-1`` with
``G`` the lifted plant from ``i_ref`` to q (the sign flip makes negative feedback
``1 + L = 0``), evaluated on the unit circle ``z = exp(j w Ts)``, 0 < w <= pi/Ts.
Nothing is approximated: aliasing, both holds and both delays are in it.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING
from xml.etree import ElementTree as ET

import numpy as np
from scipy.optimize import brentq, minimize_scalar
from scipy.signal import cont2discrete

from ..cosim.ssp import NS, num, pretty, q, units_element
from ..model import design, params
from ..model.controller_interface import CONTROLLER
from ..model.design import MODES, LoopGains
from ..model.units import base_units
from . import analysis

if TYPE_CHECKING:
    import control

GAPS: tuple[float, ...] = (5e-3, 8e-3, 11e-3)  # operating gaps the margins are taken at [m]
LOOP_NAMES = {"z": "heave", "alpha": "roll", "beta": "pitch"}
# units of the mode coordinate and of its generalised force
COORD_UNIT = {"z": "m", "alpha": "rad", "beta": "rad"}
FORCE_UNIT = {"z": "N", "alpha": "N.m", "beta": "N.m"}
PARAMETER_SET_NAME = "initialValues"


# ------------------------------------------------------------------ the exact model
def at_gap(vehicle: dict[str, float], gap: float) -> dict[str, float]:
    """The vehicle linearised at another operating gap: ``gap_nom = gap``."""
    return {**vehicle, "gap_nom": gap}


def mode_plant(vehicle: dict[str, float], mode: str) -> tuple[np.ndarray, np.ndarray]:
    """Continuous (A, B) of one mode at ``vehicle["gap_nom"]``: state [q, q', i],
    inputs [v, F] (mode voltage, external generalised force)."""
    inertia, lever = design.mode_constants(vehicle)[mode]
    _, k_i, k_z, l0 = design.operating_point(vehicle)
    a = np.array([[0.0, 1.0, 0.0],
                  [4.0 * lever**2 * k_z / inertia, 0.0, -4.0 * lever * k_i / inertia],
                  [0.0, lever * k_i / l0, -vehicle["R"] / l0]])
    b = np.array([[0.0, 0.0], [0.0, 1.0 / inertia], [1.0 / l0, 0.0]])
    return a, b


def samples_per_period(ts: float, tc: float) -> int:
    """N = Ts / Tc, which must be a whole number."""
    n = round(ts / tc)
    if n < 1 or abs(n * tc - ts) > 1e-9 * ts:
        raise ValueError(f"the controller's period {ts!r} s is not a whole multiple of the "
                         f"current loop's {tc!r} s")
    return n


def fast_loop(vehicle: dict[str, float], current_loop: dict[str, float], mode: str
              ) -> tuple[np.ndarray, np.ndarray]:
    """(Af, Bf) at Tc of the plant with the P current loop closed: state [q, q', i, v]
    (v the voltage held over the present fast sample), inputs [i_ref, F];
    ``v[n+1] = Kc (i_ref[n] - i[n])``."""
    a, b = mode_plant(vehicle, mode)
    ad, bd, *_ = cont2discrete((a, b, np.eye(3), np.zeros((3, 2))), current_loop["Ts"],
                               method="zoh")
    kc = current_loop["Kp"]
    af = np.zeros((4, 4))
    af[:3, :3] = ad
    af[:3, 3] = bd[:, 0]
    af[3, 2] = -kc
    bf = np.zeros((4, 2))
    bf[3, 0] = kc
    bf[:3, 1] = bd[:, 1]
    return af, bf


def lift(af: np.ndarray, bf: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """(Phi, Gamma) of a fast discrete system over n steps with its input held:
    ``Phi = Af^n``, ``Gamma = sum_{j<n} Af^j Bf``."""
    phi = np.eye(af.shape[0])
    gam = np.zeros_like(bf)
    for _ in range(n):
        gam = gam + phi @ bf
        phi = af @ phi
    return phi, gam


@dataclass(frozen=True)
class SampledLoop:
    """The exact sampled-data loop of one mode at one gap (period ts)."""
    mode: str
    gap: float
    ts: float
    vehicle: dict  # the vehicle at this gap (gap_nom = gap)
    current_loop: dict
    gains: LoopGains
    phi: np.ndarray  # lifted fast closed loop at ts, state [q, q', i, v]
    gam: np.ndarray  # its inputs [i_ref, F]
    c: np.ndarray  # q = c x

    def plant(self, z: np.ndarray) -> np.ndarray:
        """G(z): lifted plant from i_ref to q (negative: more current closes the gap)."""
        z = np.atleast_1d(np.asarray(z, dtype=complex))
        m = z[:, None, None] * np.eye(self.phi.shape[0]) - self.phi
        x = np.linalg.solve(m, np.broadcast_to(self.gam[:, :1], (z.size,) + self.gam[:, :1].shape))
        return x[:, :, 0] @ self.c

    def controller(self, z: np.ndarray) -> np.ndarray:
        """C(z) z^-1: the discrete PID on the measurement and its computation delay."""
        z = np.atleast_1d(np.asarray(z, dtype=complex))
        g, ts = self.gains, self.ts
        c = g.Kp + g.Ki * ts * z / (z - 1.0) \
            + g.Kd / g.Tf * (z - 1.0) / (z - math.exp(-ts / g.Tf))
        return c / z

    def loop(self, w: np.ndarray) -> np.ndarray:
        """L = -G C z^-1 at z = exp(j w ts), w in rad/s."""
        z = np.exp(1j * np.atleast_1d(np.asarray(w, dtype=float)) * self.ts)
        return -self.plant(z) * self.controller(z)

    def closed_loop(self, k: float = 1.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(A, B, C) of the closed discrete loop with loop gain k L, inputs [r, F],
        output q; state [x (4), integrator, filtered measurement, delayed output].
        The PID as the controller computes it: e = q - r, P and I on e, D on q."""
        g, ts = self.gains, self.ts
        a_f = math.exp(-ts / g.Tf)
        ki_ts, kd_tf = g.Ki * ts, g.Kd / g.Tf
        nx = self.phi.shape[0]
        n = nx + 3
        ix, iff, iu = nx, nx + 1, nx + 2
        a = np.zeros((n, n))
        a[:nx, :nx] = self.phi
        a[:nx, iu] = k * self.gam[:, 0]
        a[ix, :nx] = ki_ts * self.c
        a[ix, ix] = 1.0
        a[iff, :nx] = (1.0 - a_f) * self.c
        a[iff, iff] = a_f
        a[iu, :nx] = (g.Kp + ki_ts + kd_tf) * self.c
        a[iu, ix] = 1.0
        a[iu, iff] = -kd_tf
        b = np.zeros((n, 2))
        b[:nx, 1] = self.gam[:, 1]
        b[ix, 0] = -ki_ts
        b[iu, 0] = -(g.Kp + ki_ts)
        c = np.zeros(n)
        c[:nx] = self.c
        return a, b, c

    def spectral_radius(self, k: float = 1.0) -> float:
        """Largest |eigenvalue| of the closed loop with gain factor k (< 1: stable)."""
        return float(np.max(np.abs(np.linalg.eigvals(self.closed_loop(k)[0]))))


def sampled_loop(vehicle: dict[str, float], current_loop: dict[str, float], ts: float,
                 mode: str, gains: LoopGains, gap: float | None = None) -> SampledLoop:
    """The exact sampled-data loop of `mode` with `gains` at `gap` (default the
    vehicle's gap_nom)."""
    p = at_gap(vehicle, vehicle["gap_nom"] if gap is None else gap)
    n = samples_per_period(ts, current_loop["Ts"])
    phi, gam = lift(*fast_loop(p, current_loop, mode), n)
    return SampledLoop(mode, p["gap_nom"], ts, p, dict(current_loop), gains, phi, gam,
                       np.array([1.0, 0.0, 0.0, 0.0]))


# ------------------------------------------------------------------------- margins
@dataclass(frozen=True)
class Margins:
    """Margins of one loop.  pm: phase margin 180 deg + arg L at the gain crossover
    |L| = 1 (the smallest if several) [deg], wc there [rad/s]; gm_down / gm_up: the
    factors by which the loop gain can be lowered / raised before a closed-loop pole
    leaves the unit circle (the critical gains -1/L where L is real and negative,
    nearest below and above 1; the open loop is unstable, so there is a lower one);
    ms = max |1/(1 + L)| (at w_ms); stable: every closed-loop eigenvalue inside the
    unit circle (radius rho); pm_design, wc_design: `analysis.phase_margin` of the
    design's aliasing-free loop model."""
    pm: float
    wc: float
    gm_down: float
    w_down: float
    gm_up: float
    w_up: float
    ms: float
    w_ms: float
    stable: bool
    rho: float
    pm_design: float
    wc_design: float

    @property
    def gm_down_db(self) -> float:
        return 20.0 * math.log10(self.gm_down) if self.gm_down > 0 else -math.inf

    @property
    def gm_up_db(self) -> float:
        return 20.0 * math.log10(self.gm_up) if math.isfinite(self.gm_up) else math.inf

    @property
    def pm_difference(self) -> float:
        """pm - pm_design [deg]."""
        return self.pm - self.pm_design


def frequency_grid(loop: SampledLoop, points: int = 6000) -> np.ndarray:
    """Log-spaced w from pole/500 up to Nyquist pi/Ts (inclusive) [rad/s]."""
    return np.geomspace(loop.gains.pole / 500.0, math.pi / loop.ts, points)


def _scalar(loop: SampledLoop, w: float) -> complex:
    return complex(loop.loop(np.array([w]))[0])


def margins(loop: SampledLoop, points: int = 6000) -> Margins:
    """The margins of an exact sampled-data loop (numpy/scipy), see `Margins`."""
    w = frequency_grid(loop, points)
    lw = loop.loop(w)
    mag = np.log(np.abs(lw))
    pms, wcs = [], []
    for k in np.nonzero(np.sign(mag[:-1]) != np.sign(mag[1:]))[0]:
        wk = brentq(lambda x: math.log(abs(_scalar(loop, x))), w[k], w[k + 1], xtol=1e-12)
        pms.append((math.degrees(np.angle(_scalar(loop, wk))) + 360.0) % 360.0 - 180.0)
        wcs.append(wk)
    if not pms:
        raise ValueError(f"{loop.mode} loop at {loop.gap * 1e3:g} mm: no gain crossover")
    j = int(np.argmin(np.abs(pms)))
    # critical gains: L real and negative (a closed-loop pole on the unit circle)
    crit: list[tuple[float, float]] = []
    im = lw.imag
    for k in np.nonzero(np.sign(im[:-1]) != np.sign(im[1:]))[0]:
        wk = brentq(lambda x: _scalar(loop, x).imag, w[k], w[k + 1], xtol=1e-12)
        lk = _scalar(loop, wk)
        if lk.real < 0.0:
            crit.append((1.0 / abs(lk), wk))
    if lw[-1].real < 0.0:  # z = -1: L is real there
        crit.append((1.0 / abs(lw[-1]), float(w[-1])))
    below = [c for c in crit if c[0] < 1.0]
    above = [c for c in crit if c[0] > 1.0]
    gm_down, w_down = max(below) if below else (0.0, math.nan)
    gm_up, w_up = min(above) if above else (math.inf, math.nan)
    # peak sensitivity, refined around the grid's maximum
    sens = 1.0 / np.abs(1.0 + lw)
    k = int(np.argmax(sens))
    lo, hi = w[max(k - 1, 0)], w[min(k + 1, w.size - 1)]
    res = minimize_scalar(lambda x: abs(1.0 + _scalar(loop, x)), bounds=(lo, hi),
                          method="bounded", options={"xatol": 1e-10 * hi})
    ms, w_ms = max((1.0 / res.fun, float(res.x)), (float(sens[k]), float(w[k])))
    rho = loop.spectral_radius()
    pm_d, wc_d = analysis.phase_margin(loop.vehicle, loop.current_loop, loop.ts, loop.mode,
                                       loop.gains)
    return Margins(pms[j], wcs[j], gm_down, w_down, gm_up, w_up, ms, w_ms, rho < 1.0, rho,
                   pm_d, wc_d)


# ---------------------------------------------------------- the python-control check
def control_loop(vehicle: dict[str, float], current_loop: dict[str, float], ts: float,
                 mode: str, gains: LoopGains, gap: float | None = None
                 ) -> control.StateSpace:
    """The same loop L(z), built independently with python-control: ``control.ss``,
    ``control.c2d(zoh)``, the current loop by ``control.series`` and
    ``control.feedback``, the lift to Ts from python-control's own simulation
    (``control.forced_response`` over N fast steps), the PID and delay as
    ``control.tf``.  Returns a discrete ``control.StateSpace`` (dt = ts)."""
    import control

    p = at_gap(vehicle, vehicle["gap_nom"] if gap is None else gap)
    tc, kc = current_loop["Ts"], current_loop["Kp"]
    n = samples_per_period(ts, tc)
    a, b = mode_plant(p, mode)
    plant = control.ss(a, b[:, :1], [[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]], [[0.0], [0.0]])
    plant_d = control.c2d(plant, tc, method="zoh")  # v -> [q, i]
    driver = control.tf([kc], [1.0, 0.0], tc)  # v = Kc z^-1 (i_ref - i)
    fast = control.feedback(control.series(driver, plant_d), np.array([[0.0, 1.0]]))
    fast = control.ss(fast.A, fast.B, fast.C[:1], fast.D[:1], tc)  # i_ref -> q
    nx = fast.nstates
    t = np.arange(n + 1) * tc
    cols = [control.forced_response(fast, t, np.zeros(n + 1), X0=np.eye(nx)[:, j],
                                    return_x=True).states[:, -1] for j in range(nx)]
    phi = np.column_stack(cols)
    gam = control.forced_response(fast, t, np.ones(n + 1), X0=np.zeros(nx),
                                  return_x=True).states[:, -1:]
    lifted = control.ss(phi, gam, fast.C, fast.D, ts)
    af = math.exp(-ts / gains.Tf)
    pid = control.tf([gains.Kp], [1.0], ts) \
        + control.tf([gains.Ki * ts, 0.0], [1.0, -1.0], ts) \
        + control.tf([gains.Kd / gains.Tf, -gains.Kd / gains.Tf], [1.0, -af], ts)
    delay = control.tf([1.0], [1.0, 0.0], ts)
    return control.series(-lifted, pid, delay)


def control_margins(vehicle: dict[str, float], current_loop: dict[str, float], ts: float,
                    mode: str, gains: LoopGains, gap: float | None = None
                    ) -> dict[str, float]:
    """Margins of `control_loop` by ``control.stability_margins`` (all crossings; the
    gain margins nearest below and above 1; its "frd" method, the one its "best"
    falls back to here: the polynomial method is inaccurate with poles this close to
    z = 1) and Ms = max 1/|1 + L| from ``control.frequency_response`` (the data of
    ``control.bode``) on a fine grid, and from stability_margins' own sm."""
    import control

    lo = control_loop(vehicle, current_loop, ts, mode, gains, gap)
    gm, pm, sm, wpc, wgc, _ = control.stability_margins(lo, returnall=True, method="frd")
    gm, pm, wpc, wgc = (np.atleast_1d(x) for x in (gm, pm, wpc, wgc))
    ok = np.isfinite(gm) & (wpc > 0)
    below, above = gm[ok & (gm < 1.0)], gm[ok & (gm > 1.0)]
    j = int(np.argmin(np.abs(pm)))
    w = np.geomspace(gains.pole / 500.0, math.pi / ts, 20001)
    resp = control.frequency_response(lo, w)
    lw = np.asarray(resp.magnitude).ravel() * np.exp(1j * np.asarray(resp.phase).ravel())
    return {"pm": float(pm[j]), "wc": float(wgc[j]),
            "gm_down": float(below.max()) if below.size else 0.0,
            "gm_up": float(above.min()) if above.size else math.inf,
            "ms": float(np.max(1.0 / np.abs(1.0 + lw))),
            "ms_margins": float(1.0 / np.min(np.atleast_1d(sm))),
            "stable": bool(np.all(np.abs(control.feedback(lo, 1).poles()) < 1.0))}


# ----------------------------------------------------------------------- responses
@dataclass(frozen=True)
class Responses:
    """Closed-loop responses of the mode coordinate at the samples t = k Ts: to a unit
    step of the reference (raw), to the same step through the controller's
    critically damped prefilter w_ref^2/(s + w_ref)^2 (heave only: the controller
    prefilters only the gap command; None for roll and pitch) and to a unit step of
    the external generalised force (m or rad per N or N.m)."""
    t: np.ndarray
    reference: np.ndarray
    prefilter: np.ndarray | None  # the prefiltered reference itself
    reference_prefiltered: np.ndarray | None
    force: np.ndarray


def prefilter(w_ref: float, ts: float, steps: int) -> np.ndarray:
    """The controller's prefilter output for a unit command from rest, sample by sample
    (exact discretisation for a held command, as ``model/controller.py``)."""
    e = math.exp(-w_ref * ts)
    f = ((e * (1.0 + w_ref * ts), e * ts), (-e * w_ref * w_ref * ts, e * (1.0 - w_ref * ts)))
    x, out = [0.0, 0.0], np.empty(steps)
    for k in range(steps):
        out[k] = x[0]
        d1, d2 = x[0] - 1.0, x[1]
        x = [1.0 + f[0][0] * d1 + f[0][1] * d2, f[1][0] * d1 + f[1][1] * d2]
    return out


def simulate(loop: SampledLoop, r: np.ndarray, f: np.ndarray) -> np.ndarray:
    """q at the samples of the closed loop driven by reference r[k] and force f[k]
    (arrays of shape (steps,) or (steps, cases): several cases at once)."""
    a, b, c = loop.closed_loop()
    r, f = np.asarray(r, dtype=float), np.asarray(f, dtype=float)
    x = np.zeros((a.shape[0],) + r.shape[1:])
    out = np.empty(r.shape)
    for k in range(r.shape[0]):
        out[k] = c @ x
        x = a @ x + np.multiply.outer(b[:, 0], r[k]) + np.multiply.outer(b[:, 1], f[k])
    return out


def responses(loop: SampledLoop, t_end: float = 1.0, w_ref: float | None = None
              ) -> Responses:
    """Step responses of the exact discrete loop over [0, t_end] (see `Responses`)."""
    steps = int(round(t_end / loop.ts)) + 1
    t = np.arange(steps) * loop.ts
    one, zero = np.ones(steps), np.zeros(steps)
    if loop.mode != "z":
        q = simulate(loop, np.column_stack([one, zero]), np.column_stack([zero, one]))
        return Responses(t, q[:, 0], None, None, q[:, 1])
    pre = prefilter(params.CONTROLLER["w_ref"] if w_ref is None else w_ref, loop.ts, steps)
    q = simulate(loop, np.column_stack([one, pre, zero]), np.column_stack([zero, zero, one]))
    return Responses(t, q[:, 0], pre, q[:, 1], q[:, 2])


# --------------------------------------------------------------------- the design
@dataclass(frozen=True)
class Row:
    """One line of the report: a loop at a gap, its gains and margins."""
    loop: str
    gap: float
    gains: LoopGains
    margins: Margins


@dataclass(frozen=True)
class Report:
    """The design (`design.design_controller`) and its rows at every gap."""
    vehicle: dict
    current_loop: dict
    ts: float
    gains: dict  # design.design_controller's result
    rows: list[Row]
    loops: dict  # (mode, gap) -> SampledLoop

    @property
    def parameters(self) -> dict[str, float]:
        """The Controller's gain parameters (`design.gains_to_parameters`)."""
        return design.gains_to_parameters(self.gains)


def analyse(vehicle: dict[str, float] | None = None,
            current_loop: dict[str, float] | None = None, ts: float | None = None,
            gaps: tuple[float, ...] = GAPS) -> Report:
    """Design the gains at the vehicle's gap_nom and take the exact margins of every
    loop at every gap."""
    vehicle = dict(params.VEHICLE if vehicle is None else vehicle)
    current_loop = dict(params.CURRENT_LOOP if current_loop is None else current_loop)
    ts = params.CONTROLLER["Ts"] if ts is None else ts
    gains = design.design_controller(vehicle, current_loop, ts)
    rows, loops = [], {}
    for m in MODES:
        for gap in gaps:
            lo = sampled_loop(vehicle, current_loop, ts, m, gains[m], gap)
            loops[(m, gap)] = lo
            rows.append(Row(m, gap, gains[m], margins(lo)))
    return Report(vehicle, current_loop, ts, gains, rows, loops)


def csv_row(row: Row) -> dict[str, object]:
    """The numbers of a row as design.csv holds them (SI units)."""
    g, mg = row.gains, row.margins
    return {"loop": row.loop, "gap_m": row.gap, "Kp": g.Kp, "Ki": g.Ki, "Kd": g.Kd,
            "Tf_s": g.Tf, "limit_A": g.limit, "pm_deg": mg.pm, "wc_rad_s": mg.wc,
            "gm_down": mg.gm_down, "gm_down_dB": mg.gm_down_db, "gm_up": mg.gm_up,
            "gm_up_dB": mg.gm_up_db, "ms": mg.ms, "stable": mg.stable,
            "pm_design_deg": mg.pm_design, "wc_design_rad_s": mg.wc_design,
            "pm_diff_deg": mg.pm_difference}


def _rule_lines(report: Report) -> list[str]:
    """The design rule in two lines, its ratios recovered from the designed gains."""
    g = report.gains["z"]
    # series form back from the parallel gains: Kd wz^2 - Kp wz + Ki = 0, wz > wi
    wz = (g.Kp + math.sqrt(g.Kp**2 - 4.0 * g.Kd * g.Ki)) / (2.0 * g.Kd)
    wi = g.Ki / (g.Kd * wz)
    wd = 1.0 / g.Tf
    return [
        f"Rule: series PID `Kx (1 + s/wz)(1 + wi/s)/(1 + s/wd)` per mode with crossover "
        f"`wc = {g.wc / g.pole:.3g} x` the open-loop pole, `wz = wc/{g.wc / wz:.3g}`, "
        f"`wi = wc/{g.wc / wi:.3g}`, `wd = {wd / g.wc:.3g} wc`, Kx for |L(j wc)| = 1 in "
        "the design's loop model (`model/design.py`).",
        f"Parallel form as the controller runs it: `Kp = Kx (1 + wi/wz)`, `Ki = Kx wi`, "
        f"`Kd = Kx/wz` (D on the measurement), `Tf = 1/wd`; designed at gap_nom = "
        f"{report.vehicle['gap_nom'] * 1e3:g} mm, M = {report.vehicle['M']:g} kg, Ts = "
        f"{report.ts * 1e3:g} ms, Tc = {report.current_loop['Ts'] * 1e3:g} ms, Kc = "
        f"{report.current_loop['Kp']:g} V/A, I_bias = {report.gains['I_bias']:.4g} A.",
    ]


def _markdown(report: Report) -> str:
    head = ["loop", "gap [mm]", "Kp", "Ki", "Kd", "Tf [ms]", "limit [A]", "PM [deg]",
            "crossover [rad/s]", "GM down", "GM up", "Ms", "stable", "PM design model [deg]",
            "PM difference [deg]"]
    lines = ["# Controller design: gains and exact sampled-data margins", "",
             *_rule_lines(report), "",
             "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in report.rows:
        g, m = r.gains, r.margins
        unit = COORD_UNIT[r.loop]
        cells = [f"{LOOP_NAMES[r.loop]} ({r.loop})", f"{r.gap * 1e3:g}",
                 f"{g.Kp:.6g} A/{unit}", f"{g.Ki:.6g} A/({unit}.s)", f"{g.Kd:.6g} A.s/{unit}",
                 f"{g.Tf * 1e3:.4g}", f"{g.limit:.4g}", f"{m.pm:.2f}", f"{m.wc:.2f}",
                 f"{m.gm_down:.4f} ({m.gm_down_db:.2f} dB)",
                 f"{m.gm_up:.4f} ({m.gm_up_db:.2f} dB)", f"{m.ms:.4f}",
                 "yes" if m.stable else "NO", f"{m.pm_design:.2f}", f"{m.pm_difference:+.2f}"]
        lines.append("| " + " | ".join(cells) + " |")
    lines += ["", "Margins of the exact sampled-data loop (ZOH plant at Tc, P current loop "
              "with its one-sample delay, lifted to Ts, the discrete PID with its delay), "
              "broken at the current reference. GM down / up: the factors by which the loop "
              "gain can be lowered / raised before instability (the open loop is unstable). "
              "Ms = max |1/(1 + L)|. PM design model: `analysis.phase_margin` (continuous "
              "response with exp delays, aliasing ignored).", "",
              "![Bode](bode.png)", "", "![Nyquist](nyquist.png)", "",
              "![Responses](responses.png)", ""]
    return "\n".join(lines)


def _write_csv(report: Report, path: Path) -> None:
    rows = [csv_row(r) for r in report.rows]
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        for r in rows:
            w.writerow({k: (repr(float(v)) if isinstance(v, float) else v)
                        for k, v in r.items()})


def read_csv(path: Path) -> list[dict[str, object]]:
    """design.csv back: numbers as floats, stable as bool."""
    with open(path, newline="") as fh:
        return [{k: (v if k == "loop" else v == "True" if k == "stable" else float(v))
                 for k, v in r.items()} for r in csv.DictReader(fh)]


# --------------------------------------------------------------------- parameter set
def gains_ssv(values: dict[str, float], name: str = PARAMETER_SET_NAME) -> bytes:
    """An SSP 1.0 parameter set of Controller parameters: ``ssv:Parameter`` with
    ``ssv:Real value unit`` (the unit the Controller declares) and the units' SI
    exponents in ``ssv:Units``."""
    root = ET.Element(q("ssv:ParameterSet"), version="1.0", name=name)
    pel = ET.SubElement(root, q("ssv:Parameters"))
    used: set[str] = set()
    for k, v in values.items():
        var = CONTROLLER[k]
        p = ET.SubElement(pel, q("ssv:Parameter"), name=k, description=var.description)
        ET.SubElement(p, q("ssv:Real"), value=num(v), unit=var.unit)
        used.add(var.unit)
    units_element(root, "ssv:Units", {u: base_units(u) for u in used})
    return pretty(root)


def read_gains(path: str | Path) -> dict[str, float]:
    """The values of an SSP parameter set such as gains.ssv ({name: value})."""
    root = ET.parse(path).getroot()
    if root.tag != q("ssv:ParameterSet"):
        raise ValueError(f"{path}: not an ssv:ParameterSet")
    out: dict[str, float] = {}
    for p in root.findall("ssv:Parameters/ssv:Parameter", NS):
        real = p.find("ssv:Real", NS)
        if real is None:
            raise ValueError(f"{path}: parameter {p.get('name')!r} is not an ssv:Real")
        out[p.get("name")] = float(real.get("value"))
    return out


# --------------------------------------------------------------------------- plots
def _pyplot():  # noqa: ANN202 - matplotlib's module
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


_COLORS = {"z": "tab:blue", "alpha": "tab:red", "beta": "tab:green"}


_WIDTH = {"z": 1.0, "alpha": 1.8, "beta": 1.0}  # roll wider: pitch nearly covers it


def _style(report: Report, mode: str, gap: float) -> dict:
    gaps = sorted({r.gap for r in report.rows})
    if gap == gaps[0]:
        return {"color": _COLORS[mode], "linestyle": "-", "linewidth": 1.6 * _WIDTH[mode]}
    dashes = [(6, 2), (2, 2), (6, 2, 2, 2)]
    return {"color": _COLORS[mode], "dashes": dashes[(gaps.index(gap) - 1) % len(dashes)],
            "linewidth": _WIDTH[mode], "alpha": 0.85}


def _plot_bode(report: Report, path: Path) -> None:
    plt = _pyplot()
    fig, ax = plt.subplots(2, 1, figsize=(9, 7), sharex=True)
    for (m, gap), lo in report.loops.items():
        w = frequency_grid(lo, 1000)
        lw = lo.loop(w)
        kw = _style(report, m, gap)
        label = f"{LOOP_NAMES[m]}, {gap * 1e3:g} mm"
        ax[0].semilogx(w, 20.0 * np.log10(np.abs(lw)), label=label, **kw)
        phase = np.degrees(np.unwrap(np.angle(lw)))
        ax[1].semilogx(w, phase - 360.0 * (phase[0] > 0.0), **kw)  # from -270 deg
    ax[0].axhline(0.0, color="k", linewidth=0.6)
    ax[1].axhline(-180.0, color="k", linewidth=0.6)
    ax[0].set_ylabel("|L| [dB]")
    ax[1].set_ylabel("arg L [deg]")
    ax[1].set_xlabel("w [rad/s] (up to Nyquist pi/Ts)")
    ax[0].legend(fontsize=7, ncol=3)
    ax[0].set_title(f"Exact sampled-data loop gains (Ts = {report.ts * 1e3:g} ms); "
                    f"{min(r.gap for r in report.rows) * 1e3:g} mm solid, other gaps dashed")
    for a in ax:
        a.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _plot_nyquist(report: Report, path: Path) -> None:
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7.5, 7))
    th = np.linspace(0.0, 2.0 * math.pi, 400)
    ax.plot(-1.0 + np.cos(th), np.sin(th), color="0.8", linewidth=0.8)
    for (m, gap), lo in report.loops.items():
        lw = lo.loop(frequency_grid(lo, 1500))
        kw = _style(report, m, gap)
        ax.plot(lw.real, lw.imag, label=f"{LOOP_NAMES[m]}, {gap * 1e3:g} mm", **kw)
        ax.plot(lw.real, -lw.imag, **{**kw, "alpha": 0.35})
        ms = next(r.margins for r in report.rows if r.loop == m and r.gap == gap).ms
        if gap == min(r.gap for r in report.rows):
            ax.plot(-1.0 + np.cos(th) / ms, np.sin(th) / ms, color=_COLORS[m], linewidth=0.6,
                    alpha=0.5)
    ax.plot([-1.0], [0.0], "k+", markersize=12)
    ax.set_xlim(-3.0, 1.0)
    ax.set_ylim(-2.0, 2.0)
    ax.set_aspect("equal")
    ax.set_xlabel("Re L")
    ax.set_ylabel("Im L")
    ax.set_title("Nyquist (circles: 1/Ms about -1 at the first gap)")
    ax.legend(fontsize=7, loc="lower right")
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _plot_responses(report: Report, path: Path, gap: float) -> None:
    plt = _pyplot()
    fig, ax = plt.subplots(2, 3, figsize=(13, 7))
    for j, m in enumerate(MODES):
        r = responses(report.loops[(m, gap)])
        a = ax[0, j]
        a.plot(r.t, r.reference, color=_COLORS[m], label="raw step")
        if r.reference_prefiltered is not None:
            a.plot(r.t, r.prefilter, "k--", linewidth=0.8, label="prefiltered reference")
            a.plot(r.t, r.reference_prefiltered, color="tab:purple", label="through prefilter")
        a.set_title(f"{LOOP_NAMES[m]}: unit reference step")
        a.set_ylabel(f"{m} per unit step")
        a.legend(fontsize=8)
        b = ax[1, j]
        scale = 1e6
        b.plot(r.t, r.force * scale, color=_COLORS[m])
        unit = "um" if m == "z" else "urad"
        b.set_title(f"{LOOP_NAMES[m]}: unit step of the generalised force")
        b.set_ylabel(f"{m} [{unit} per {FORCE_UNIT[m]}]")
        b.set_xlabel("time [s]")
        for x in (a, b):
            x.grid(True, alpha=0.3)
    fig.suptitle(f"Closed-loop responses of the exact discrete loops at {gap * 1e3:g} mm "
                 f"(samples every {report.ts * 1e3:g} ms)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# --------------------------------------------------------------------------- report
def write_report(out_dir: Path, vehicle: dict | None = None,
                 current_loop: dict | None = None, ts: float | None = None) -> list[Path]:
    """Design the controller and write design.md, design.csv, gains.ssv, bode.png,
    nyquist.png and responses.png into out_dir; returns their paths."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    report = analyse(vehicle, current_loop, ts)
    paths = {n: out_dir / n for n in ("design.md", "design.csv", "gains.ssv", "bode.png",
                                      "nyquist.png", "responses.png")}
    paths["design.md"].write_text(_markdown(report))
    _write_csv(report, paths["design.csv"])
    paths["gains.ssv"].write_bytes(gains_ssv(report.parameters))
    _plot_bode(report, paths["bode.png"])
    _plot_nyquist(report, paths["nyquist.png"])
    _plot_responses(report, paths["responses.png"], min(r.gap for r in report.rows))
    return list(paths.values())


__all__ = [
    "GAPS", "Margins", "Report", "Responses", "Row", "SampledLoop", "analyse", "control_loop",
    "control_margins", "fast_loop", "gains_ssv", "lift", "margins", "mode_plant", "read_csv",
    "read_gains", "responses", "sampled_loop", "write_report"]
