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

``structure = 1`` (two degrees of freedom) replaces the constant bias by the
feedforward of the current the prefiltered reference needs, from the controller's
model of the force law and the vehicle: ``i_ff = z_ref sqrt(M (g - z_ref'') / (4 k))``
raised by the current loop's droop (Kc + R) / Kc, at least (1 + liftoff_margin)
times the holding current while on the skids (an exact feedforward would leave the
vehicle sitting there); its heave derivative acts on the error.  The integrators
then carry only what the model gets wrong.

The supervisor (``supervisor = 1``) is a small state machine (`mode`): parked
(references zero) -> lifting -> levitating; ``land = 1`` ramps the reference at
`v_land` to `land_margin` beyond the skids and, once every gap sits at the skids,
ramps the currents off (parked).  A coil whose measured current stays below
`fault_ratio` of its reference (above `fault_min_ref`) for `fault_time` is open:
its reference goes to zero, and the vehicle levitates on the other three magnets
(forces allocated from the statics of the centre of gravity estimated from the
four forces before the fault) when each of their static forces is above
`hold_margin` of the weight, and otherwise is landed by ramping every current to
zero in `fault_ramp` (it falls onto the skids, away from the catcher).  While
nothing of this happens the outputs are exactly those of the control law alone.
"""

from __future__ import annotations

import math

from .arith import add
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


PARKED, LIFTING, LEVITATING, LANDING, FAULT_LANDING, FAULT_HOLD = range(6)


class Controller(SampledBlock):
    """Inputs gap[1..4], z_cmd, alpha_cmd, beta_cmd, i[1..4], land; outputs i_ref[1..4],
    z_ref, z_est, alpha_est, beta_est, i_z, i_alpha, i_beta, mode, fault[1..4]."""

    interface = CONTROLLER
    computes = (names("i_ref") + ("z_ref", "z_est", "alpha_est", "beta_est", "i_z",
                                  "i_alpha", "i_beta", "mode") + names("fault"))

    def configure(self) -> None:
        p = self.p
        itf = self.interface
        self._ig = itf.slots(INPUT, names("gap"))
        self._icmd = itf.slots(INPUT, ("z_cmd", "alpha_cmd", "beta_cmd"))
        self._ii = itf.slots(INPUT, names("i"))
        self._iland = itf.slot(INPUT, "land")
        ts, w = p["Ts"], p["w_ref"]
        e = math.exp(-w * ts)
        # exact transition matrix of x1' = x2, x2' = w^2 (r - x1) - 2 w x2
        self._phi = ((e * (1.0 + w * ts), e * ts), (-e * w * w * ts, e * (1.0 - w * ts)))
        self._loops = []
        for m in MODES:
            tf = p[f"Tf_{m}"]
            self._loops.append((p[f"Kp_{m}"], p[f"Ki_{m}"] * ts, p[f"Kd_{m}"] / tf,
                                math.exp(-ts / tf), p[f"i_{m}_max"]))
        self._two_dof = int(p["structure"]) == 1
        self._supervised = int(p["supervisor"]) == 1
        self._droop = (p["Kc_model"] + p["R_model"]) / p["Kc_model"]
        a, b = p["a_model"], p["b_model"]
        self._x = [SX[n] * a for n in range(4)]
        self._y = [SY[n] * b for n in range(4)]
        # the current that holds the model vehicle, per metre of gap (the force law)
        self._i_hold_per_gap = math.sqrt(p["M_model"] * p["g_model"] / (4.0 * p["k_model"]))
        self._est_a = 1.0 - math.exp(-ts / 0.05)  # the force estimate's 50 ms filter

    def reset_state(self) -> None:
        self._started = False
        self._pre = [0.0, 0.0]  # prefilter state (z_ref, z_ref')
        self._xi = [0.0, 0.0, 0.0]  # integrators [A]
        self._xf = [0.0, 0.0, 0.0]  # derivative filter states (filtered measurement)
        self._ef = 0.0  # two-degree-of-freedom: filtered heave error
        self.mode = PARKED
        self._dead = [False] * 4
        self._suspect = [0.0] * 4  # how long each coil has looked open [s]
        self._last_ref = [0.0] * 4
        self._est: list[float] | None = None  # filtered (sum F, sum y F, sum x F) [N, N.m]
        self._frozen: list[float] | None = None
        self._land_cmd = 0.0  # the landing reference
        self._settled = 0.0  # how long the gaps have sat at the skids [s]
        self._fade = 1.0  # the currents' scale while they ramp off

    def _gaps(self) -> list[float]:
        u, ig = self.u, self._ig
        return [u[ig[0]], u[ig[1]], u[ig[2]], u[ig[3]]]

    def initial_outputs(self) -> list[float]:
        z, al, be = gaps_to_modes(self._gaps(), self.p["a_model"], self.p["b_model"])
        return [0.0] * 4 + [z, z, al, be, 0.0, 0.0, 0.0, float(PARKED)] + [0.0] * 4

    def dynamic_state(self) -> tuple:
        est = None if self._est is None else tuple(self._est)
        frozen = None if self._frozen is None else tuple(self._frozen)
        return (self._started, tuple(self._pre), tuple(self._xi), tuple(self._xf), self._ef,
                self.mode, tuple(self._dead), tuple(self._suspect), tuple(self._last_ref),
                est, frozen, self._land_cmd, self._settled, self._fade)

    def set_dynamic_state(self, state: tuple) -> None:
        (self._started, pre, xi, xf, self._ef, self.mode, dead, suspect, last, est, frozen,
         self._land_cmd, self._settled, self._fade) = state
        self._pre, self._xi, self._xf = list(pre), list(xi), list(xf)
        self._dead, self._suspect, self._last_ref = list(dead), list(suspect), list(last)
        self._est = None if est is None else list(est)
        self._frozen = None if frozen is None else list(frozen)

    # ------------------------------------------------------------- supervisor
    def _on_skids(self, gaps: list[float], tol: float) -> bool:
        land = self.p["gap_land_model"]
        return all(g >= land - tol for g in gaps)

    def _watch_coils(self, gaps: list[float], cur: list[float]) -> bool:
        """Fault detection on the previous references; True when a coil was found open
        at this sample."""
        p, ts = self.p, self.p["Ts"]
        k = p["k_model"]
        forces = [k * cur[n] * cur[n] / (gaps[n] * gaps[n]) for n in range(4)]
        sums = [add(forces), add(self._y[n] * forces[n] for n in range(4)),
                add(self._x[n] * forces[n] for n in range(4))]
        if not any(self._dead):
            if self._est is None:
                self._est = sums
            else:
                a = self._est_a
                self._est = [e + a * (s - e) for e, s in zip(self._est, sums, strict=True)]
        found = False
        for n in range(4):
            if self._dead[n]:
                continue
            ref = self._last_ref[n]
            if ref > p["fault_min_ref"] and cur[n] < p["fault_ratio"] * ref:
                if self._suspect[n] == 0.0 and not any(self._suspect):
                    self._frozen = list(self._est)  # the estimate from before it started
                self._suspect[n] += ts
                if self._suspect[n] >= p["fault_time"] - 1e-12:
                    self._dead[n] = True
                    found = True
            else:
                self._suspect[n] = 0.0
        return found

    def _three_magnet_forces(self, targets: list[float]) -> list[float] | None:
        """Forces of the live magnets that give (sum F, sum y F, sum x F) = targets."""
        live = [n for n in range(4) if not self._dead[n]]
        if len(live) != 3:
            return None
        rows = [[1.0] * 3, [self._y[n] for n in live], [self._x[n] for n in live]]
        f = _solve3(rows, targets)
        if f is None:
            return None
        out = [0.0] * 4
        for n, fn in zip(live, f, strict=True):
            out[n] = fn
        return out

    def _after_fault(self, meas_z: float) -> int:
        """Hold on three magnets if their statics allow it, else land."""
        est = self._frozen or self._est
        if est is None or self.mode == LIFTING:
            return FAULT_LANDING
        w = est[0]
        f = self._three_magnet_forces(est)
        if f is None or w <= 0.0:
            return FAULT_LANDING
        live = [f[n] for n in range(4) if not self._dead[n]]
        if min(live) <= self.p["hold_margin"] * w:
            return FAULT_LANDING
        self._xi = [0.0, 0.0, 0.0]  # the statics are now explicit: the integrators restart
        return FAULT_HOLD

    def _supervise(self, gaps: list[float], meas: tuple, cur: list[float], z_cmd: float,
                   land: bool) -> float:
        """Advance the state machine; returns the heave command to use."""
        p, ts = self.p, self.p["Ts"]
        land_gap = p["gap_land_model"]
        mode = self.mode
        if mode in (LIFTING, LEVITATING, FAULT_HOLD, LANDING) and self._watch_coils(gaps, cur):
            mode = self._after_fault(meas[0])
            if mode == FAULT_LANDING:
                self._fade = 1.0
        if mode == PARKED:
            if not land and not any(self._dead) and z_cmd < land_gap - p["land_margin"]:
                mode = LIFTING
        elif mode in (LIFTING, LEVITATING, FAULT_HOLD) and land:
            mode = LANDING
            self._land_cmd = self._pre[0]
            self._settled = 0.0
            self._fade = 1.0
        elif mode == LIFTING and abs(meas[0] - z_cmd) < 0.12e-3:
            mode = LEVITATING
        if mode == LANDING:
            target = land_gap + p["land_margin"]
            self._land_cmd = min(target, self._land_cmd + p["v_land"] * ts)
            if self._on_skids(gaps, 5e-5):
                self._settled += ts
            else:
                self._settled = 0.0
            if self._settled >= 0.05:  # resting on the skids: the currents ramp off
                self._fade = max(0.0, self._fade - ts / p["fault_ramp"])
                if self._fade == 0.0:
                    mode = PARKED
        elif mode == FAULT_LANDING:
            self._fade = max(0.0, self._fade - ts / p["fault_ramp"])
            if self._fade == 0.0 and self._on_skids(gaps, 0.2e-3):
                mode = PARKED
        self.mode = mode
        return self._land_cmd if mode == LANDING else z_cmd

    def _park(self, meas: tuple) -> list[float]:
        self._pre = [meas[0], 0.0]
        self._xf = list(meas)
        self._xi = [0.0, 0.0, 0.0]
        self._ef = 0.0
        self._last_ref = [0.0] * 4
        return ([0.0] * 4 + [meas[0], meas[0], meas[1], meas[2], 0.0, 0.0, 0.0,
                             float(PARKED)] + [float(d) for d in self._dead])

    # ------------------------------------------------------------ control law
    def compute(self) -> list[float]:
        u, p = self.u, self.p
        gaps = self._gaps()
        meas = gaps_to_modes(gaps, p["a_model"], p["b_model"])
        z_cmd, alpha_cmd, beta_cmd = (u[k] for k in self._icmd)
        if not self._started:
            self._pre = [meas[0], 0.0]
            self._xf = list(meas)
            self._started = True
        if self._supervised:
            cur = [u[k] for k in self._ii]
            z_cmd = self._supervise(gaps, meas, cur, z_cmd, u[self._iland] >= 0.5)
            if self.mode == PARKED:
                return self._park(meas)
        # prefilter: output at this sample, then advance with the held command
        z_ref = self._pre[0]
        (f11, f12), (f21, f22) = self._phi
        d1, d2 = self._pre[0] - z_cmd, self._pre[1]
        zdd_ref = -p["w_ref"] * (p["w_ref"] * d1 + 2.0 * d2)  # z_ref'' at this sample
        self._pre = [z_cmd + f11 * d1 + f12 * d2, f21 * d1 + f22 * d2]
        refs = (z_ref, alpha_cmd, beta_cmd)
        out = []
        for j in range(3):
            kp, ki_ts, kd_tf, a_f, lim = self._loops[j]
            y = meas[j]
            e = y - refs[j]
            if j == 0 and self._two_dof:  # D on the error
                d = kd_tf * (e - self._ef)
                self._ef = a_f * self._ef + (1.0 - a_f) * e
            else:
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
        i_max = p["i_ref_max"]
        if self._supervised and any(self._dead):
            i_ref = self._three_magnet_references(gaps, out)
        else:
            if self._two_dof:
                i_ff = z_ref * math.sqrt(max(0.0, p["M_model"] * (p["g_model"] - zdd_ref))
                                         / (4.0 * p["k_model"]))
                if self._on_skids(gaps, 1e-4):  # lift-off needs more than holding
                    i_ff = max(i_ff, (1.0 + p["liftoff_margin"]) * meas[0]
                               * self._i_hold_per_gap)
                bias = i_ff * self._droop
            else:
                bias = p["I_bias"]
            i_ref = [clamp(x, 0.0, i_max) for x in allocate(bias, *out)]
        if self._supervised and self.mode in (LANDING, FAULT_LANDING) and self._fade < 1.0:
            i_ref = [x * self._fade for x in i_ref]
        self._last_ref = i_ref
        return (i_ref + [z_ref, meas[0], meas[1], meas[2]] + out + [float(self.mode)]
                + [float(d) for d in self._dead])

    def _three_magnet_references(self, gaps: list[float], out: list[float]) -> list[float]:
        """References of the live coils for the mode commands, from forces: the static
        part from the estimate, the mode currents as force and moment changes at the
        nominal force per current."""
        p = self.p
        est = self._frozen or self._est
        if est is None or not est[0] > 0.0:  # no usable estimate: the model's weight
            est = [p["M_model"] * p["g_model"], 0.0, 0.0]
        k = p["k_model"]
        g0 = 5e-3  # the force per current at the nominal gap: k_i = 2 F0 / I0
        f0 = est[0] / 4.0
        k_i = 2.0 * f0 / (g0 * math.sqrt(f0 / k))
        a, b = p["a_model"], p["b_model"]
        targets = [est[0] + 4.0 * k_i * out[0], est[1] + 4.0 * b * k_i * out[1],
                   est[2] + 4.0 * a * k_i * out[2]]
        forces = self._three_magnet_forces(targets) if self.mode == FAULT_HOLD else None
        i_max = p["i_ref_max"]
        if forces is None:  # landing: the live coils as the four-magnet law has them
            base = allocate(p["I_bias"], *out)
            return [0.0 if self._dead[n] else clamp(base[n], 0.0, i_max) for n in range(4)]
        return [0.0 if self._dead[n] else
                clamp(gaps[n] * math.sqrt(max(0.0, forces[n]) / k) * self._droop, 0.0, i_max)
                for n in range(4)]


def _solve3(a: list[list[float]], b: list[float]) -> list[float] | None:
    """A 3x3 linear system by Cramer's rule; None if singular."""
    def det(m: list[list[float]]) -> float:
        return (m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
                - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
                + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]))

    d = det(a)
    if abs(d) < 1e-300:
        return None
    out = []
    for c in range(3):
        m = [row[:] for row in a]
        for r in range(3):
            m[r][c] = b[r]
        out.append(det(m) / d)
    return out
