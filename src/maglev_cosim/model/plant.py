"""Plant: the EMS vehicle as a plain model (standard library only; bundled into the FMU).

Physics (ems-vehicle.md):

* rigid body in heave z (gap at the centre, positive downward), roll alpha and pitch
  beta, small angles; generalised coordinates q = (z, alpha, beta);
* magnet n at (x_n + dx_n, y_n + dy_n) with nominal (x_n, y_n) = (-a, +b), (-a, -b),
  (+a, +b), (+a, -b); its gap ``g_n = z + y_n alpha + x_n beta + rail_n``;
* force ``F_n = k_n i_n^2 / g_n^2`` (attractive), ``k_n = k (1 + dk_n)``,
  ``k = mu0 N^2 A / 4``;
* coil flux linkage ``lambda_n = L_n(g_n) i_n`` with ``L_n = L_leak + 2 k_n / g_n``,
  ``d lambda_n / dt = v_n - R i_n``; two-quadrant chopper: i_n >= 0;
* a vertical force f at (x, y), positive downward, has the generalised force
  f (1, y, x); gravity acts at the centre of gravity (x_cg, y_cg), which also
  couples the mass matrix ``[[M, M y_cg, M x_cg], [M y_cg, J_alpha, 0],
  [M x_cg, 0, J_beta]]`` (J about the axes through the centre, products of
  inertia neglected);
* rigid, one-sided, perfectly inelastic stops at the four nominal magnet points
  (contact.py): the landing skids hold each point's gap at most ``gap_land``,
  the catcher at least ``gap_min``; impact instants are located inside the step
  by bisection, so there is no penetration and no bouncing.  Resting on three or
  four skids the position is exact (z = gap_land, alpha = beta = 0 on a straight
  track).  The skids and the catcher belong to the track: they act on the gap with
  the rail irregularity included, so a rail step moves them under the body.

Integration: classical RK4 with a fixed internal step h = dt / ceil(dt / h_max)
inside each communication step dt.  Bound on h_max: with the inputs held, the
fastest modes of this plant are the mechanical ones, at most the current-held
open-loop poles (62.6 / 89.5 / 88.6 rad/s at 5 mm, and slower at larger gaps),
and the electrical R / L(gap) <= R / L(gap_land) = 21.5 1/s.  With
rho = 100 1/s and h_max = 1e-4 s, rho h = 0.01: RK4 is far inside its stability
limit (rho h < 2.78) and its local error is about (rho h)^5 / 120 < 1e-12
relative, so the integration error is negligible against the communication
step's zero-order hold, whatever step size the master uses.
"""

from __future__ import annotations

import math

from ..errors import ModelError, ParameterError
from . import magnet
from .arith import add
from .contact import TOL_POS, Stops, solve
from .declaration import INPUT, OUTPUT, BlockInterface, check_parameters, names
from .plant_interface import PLANT
from .sensors import SensorBank

_INF = math.inf
MAX_SUBSTEPS = 50_000  # per doStep: a larger step is refused, not run for hours


class _GapError(ModelError):
    """A magnetic gap <= 0: beyond the catcher in a trial step, or a rail input too large."""


class Plant:
    """The vehicle.  Set inputs in `u` (declared order), call `step(t, dt)`, read
    `outputs()` (declared order).  Signals are found by name in `interface`."""

    interface: BlockInterface = PLANT

    def __init__(self, parameters: dict[str, float] | None = None) -> None:
        itf = self.interface
        p = check_parameters(itf, dict(parameters or {}))
        if not p["gap_min"] < p["gap_land"]:
            raise ParameterError("Plant", "gap_min", p["gap_min"],
                                 f"must be below gap_land = {p['gap_land']!r} m")
        self.p = p
        self._inputs = [v.name for v in itf.inputs]
        self.u = [v.start for v in itf.inputs]
        self._iv = itf.slots(INPUT, names("v"))
        self._ir = itf.slots(INPUT, names("rail"))
        self._iload = itf.slots(INPUT, ("F_ext", "T_alpha", "T_beta"))
        self._ipay = itf.slots(INPUT, ("m_load", "x_load", "y_load"))
        self._ifault = itf.slots(INPUT, names("coil_fault"))
        self._n_out = len(itf.outputs)
        self._out_slots = itf.slots(OUTPUT, names("gap") + names("i") + ("z", "alpha", "beta")
                                    + names("F") + names("gap_meas") + names("i_meas")
                                    + ("gap_mean",) + names("contact"))
        a, b = p["a"], p["b"]
        xs, ys = (-a, -a, a, a), (b, -b, b, -b)
        k = magnet.force_constant(p)
        self._k = [k * (1.0 + p[f"dk[{n}]"]) for n in range(1, 5)]
        # magnet (gap sensor, stop point) positions, with placement errors
        self._xm = [xs[n] + p[f"dx[{n + 1}]"] for n in range(4)]
        self._ym = [ys[n] + p[f"dy[{n + 1}]"] for n in range(4)]
        self._l_leak, self._r = p["L_leak"], p["R"]
        # saturation: the magnetising current at which the gap flux density reaches B_sat
        # is i_sat = 2 gap B_sat / (mu0 N), i.e. c_sat * gap
        self._c_sat = 2.0 * p["B_sat"] / (magnet.MU0 * p["N"])
        self._open = (False,) * 4
        m, xc, yc = p["M"], p["x_cg"], p["y_cg"]
        self._mass0 = [[m, m * yc, m * xc], [m * yc, p["J_alpha"], 0.0],
                       [m * xc, 0.0, p["J_beta"]]]
        self._payload: tuple[float, float, float] | None = None
        self._configure_mass((0.0, 0.0, 0.0))
        ts = p["sensor_Ts"]
        self.gap_sensors = SensorBank("gap", 4, p["gap_sensor_noise"], p["gap_sensor_T"], ts,
                                      int(p["sensor_seed"]), stream=0)
        self.i_sensors = SensorBank("i", 4, p["i_sensor_noise"], p["i_sensor_T"], ts,
                                    int(p["sensor_seed"]), stream=1)
        self.reset()

    def _configure_mass(self, payload: tuple[float, float, float]) -> None:
        """Mass matrix, gravity and stops for the vehicle with a point payload (m, x, y):
        its mass at (x, y) adds m [[1, y, x], [y, y^2, x y], [x, x y, x^2]] (the parallel
        axis terms and the product of inertia)."""
        if payload == self._payload:
            return
        p = self.p
        ml, xl, yl = payload
        if not ml >= 0.0:
            raise ModelError(f"Plant: input m_load = {ml!r} kg must be >= 0")
        m0 = self._mass0
        mass = [[m0[0][0] + ml, m0[0][1] + ml * yl, m0[0][2] + ml * xl],
                [m0[1][0] + ml * yl, m0[1][1] + ml * yl * yl, m0[1][2] + ml * xl * yl],
                [m0[2][0] + ml * xl, m0[2][1] + ml * xl * yl, m0[2][2] + ml * xl * xl]]
        minv = [solve(mass, [1.0 if r == c else 0.0 for r in range(3)]) for c in range(3)]
        if any(col is None for col in minv):
            if self._payload is None:
                raise ParameterError("Plant", "x_cg", p["x_cg"],
                                     "makes the mass matrix singular (check y_cg too)")
            raise ModelError(f"Plant: payload m_load = {ml!r} kg at ({xl!r}, {yl!r}) m makes "
                             "the mass matrix singular")
        self._minv = [[minv[c][r] for c in range(3)] for r in range(3)]  # type: ignore[index]
        mg, g = p["M"] * p["g"], p["g"]
        self._qg = (mg + ml * g, mg * p["y_cg"] + ml * g * yl, mg * p["x_cg"] + ml * g * xl)
        rail = self.stops.r if self._payload is not None else None
        self.stops = Stops([(1.0, self._ym[n], self._xm[n]) for n in range(4)], p["gap_land"],
                           p["gap_min"], self._mv, p["a"], p["b"], rail)
        self._mass, self._payload = mass, payload

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        """Back to the initial state given by z0, alpha0, beta0 (coils without current),
        the payload, rail and faults as the inputs are now: the body is put on its
        stops on a straight track, then takes up the inputs as at a first step (so a
        rail given from the start gives the same rest pose).  A failed reset changes
        nothing."""
        before = self.get_state() if hasattr(self, "q") else None
        try:
            self._reset()
        except ModelError:
            if before is not None:
                self.set_state(before)
            raise

    def _reset(self) -> None:
        p = self.p
        self._configure_mass((0.0, 0.0, 0.0))
        self.stops.r = [0.0] * 4
        self.q = [p["z0"], p["alpha0"], p["beta0"]]
        for n in range(4):
            gap = self.stops.gap(self.q, n)
            if not p["gap_min"] - TOL_POS <= gap <= p["gap_land"] + TOL_POS:
                raise ParameterError(
                    "Plant", "z0", p["z0"],
                    f"with alpha0 = {p['alpha0']!r}, beta0 = {p['beta0']!r} puts magnet "
                    f"{n + 1} at gap {gap!r} m, outside [gap_min, gap_land]")
        self.qd = [0.0, 0.0, 0.0]
        self.lam = [0.0] * 4
        self.time = 0.0
        self.active: tuple[tuple[int, int], ...] = ()
        # the contacts on the straight track (the magnets carry no current: the rail
        # does not matter to the forces), which the inputs then change
        u, self.u = self.u, list(self.u)
        try:
            for k in self._ir:
                self.u[k] = 0.0
            self._update_contacts()
        finally:
            self.u = u
        self._project()
        self._apply_inputs()
        self._update_contacts()
        self.start(0.0)

    def start(self, t0: float) -> None:
        """Begin at time t0 (the sensors' sample grid starts there)."""
        ts = self.p["sensor_Ts"]
        if not math.isfinite(t0 / ts - 1e-9):  # the sample index math.ceil would fail on
            raise ModelError(f"Plant: start time {t0!r} s is not on the sensors' sample "
                             f"grid (t0 / sensor_Ts = {t0 / ts!r})")
        before = self.get_state()
        try:
            self.time = t0
            self.gap_sensors.reset(t0)
            self.i_sensors.reset(t0)
            self._sample_sensors(t0)
        except ModelError:  # the current sensors' first sample at a gap of 0
            self.set_state(before)
            raise

    def _apply_inputs(self) -> None:
        """Take up the inputs that change the body or the stops: the payload (momentum
        conserved: a load put down comes at rest, one lifted off leaves with the body's
        velocity), the rail under the stops (a stop the body now is beyond pushes it
        back, inelastically) and the coil faults."""
        u = self.u
        self._open = tuple(u[k] >= 0.5 for k in self._ifault)
        payload = (u[self._ipay[0]], u[self._ipay[1]], u[self._ipay[2]])
        if payload != self._payload:
            mom = [add(self._mass0[r][c] * self.qd[c] for c in range(3)) for r in range(3)]
            self._configure_mass(payload)
            self.qd = self._mv(mom)
            self._after_jump()
        rail = [u[k] for k in self._ir]
        if rail != self.stops.r:
            self.stops.r = rail
            self._after_jump()

    def _after_jump(self) -> None:
        """Contacts again after an instant change of the body or of the stops."""
        beyond = self.stops.penetrated(self.q)
        if beyond:
            self.active = tuple(sorted(set(self.active) | set(beyond)))
            self._project()
            self.qd = self.stops.impact(self.q, self.qd)
        self._update_contacts()
        self._project()

    def get_state(self) -> tuple:
        return (tuple(self.q), tuple(self.qd), tuple(self.lam), self.time, self.active,
                self._payload, tuple(self.stops.r), self.gap_sensors.get_state(),
                self.i_sensors.get_state())

    def set_state(self, state: tuple) -> None:
        q, qd, lam, self.time, active, payload, rail, gs, cs = state
        self._configure_mass(tuple(payload))
        self.stops.r = list(rail)
        self.q, self.qd, self.lam = list(q), list(qd), list(lam)
        self.active = tuple(tuple(x) for x in active)
        self.gap_sensors.set_state(gs)
        self.i_sensors.set_state(cs)

    # ----------------------------------------------------------------- helpers
    def _mv(self, v: tuple[float, float, float] | list[float]) -> list[float]:
        mi = self._minv
        return [mi[r][0] * v[0] + mi[r][1] * v[1] + mi[r][2] * v[2] for r in range(3)]

    def _rhs(self, q: list[float], qd: list[float], lam: list[float], active: tuple):
        a = self._accel_free(q[0], q[1], q[2], lam[0], lam[1], lam[2], lam[3])
        acc, dlam = list(a[:3]), list(a[3:])
        if active:
            acc = self.stops.constrain(acc, active)
        return qd, acc, dlam

    def _accel_free(self, z: float, al: float, be: float, l1: float, l2: float, l3: float,
                    l4: float) -> tuple[float, ...]:
        """Generalised accelerations without contact forces and the flux derivatives, on
        scalars (the hot path)."""
        u, k, xm, ym = self.u, self._k, self._xm, self._ym
        l_leak, r, c_sat, opened = self._l_leak, self._r, self._c_sat, self._open
        iv, ir, (i_f, i_ta, i_tb) = self._iv, self._ir, self._iload
        qz, qa, qb = self._qg[0] + u[i_f], self._qg[1] + u[i_ta], self._qg[2] + u[i_tb]
        out = []
        for n, lam in ((0, l1), (1, l2), (2, l3), (3, l4)):
            gap = z + ym[n] * al + xm[n] * be + u[ir[n]]
            if not gap > 0.0:
                raise _GapError(f"Plant: gap[{n + 1}] = {gap!r} m is not positive "
                                f"(rail[{n + 1}] = {u[ir[n]]!r} m)")
            kn = k[n]
            big_l = l_leak + 2.0 * kn / gap
            i = lam / big_l
            i_sat = c_sat * gap
            if i > i_sat:  # saturated: the gap flux stays at B_sat, the rest is leakage
                i = i_sat + (lam - big_l * i_sat) / l_leak
                f = kn * i_sat * i_sat / (gap * gap)
            else:
                f = kn * i * i / (gap * gap)
            if not f < _INF:
                raise ModelError(f"Plant: force of magnet {n + 1} = {f!r} N (current {i!r} A)")
            qz -= f
            qa -= ym[n] * f
            qb -= xm[n] * f
            d = -(r + self.p["R_open"]) * i if opened[n] else u[iv[n]] - r * i
            out.append(0.0 if (lam <= 0.0 and d < 0.0) else d)
        m = self._minv
        return (m[0][0] * qz + m[0][1] * qa + m[0][2] * qb,
                m[1][0] * qz + m[1][1] * qa + m[1][2] * qb,
                m[2][0] * qz + m[2][1] * qa + m[2][2] * qb,
                out[0], out[1], out[2], out[3])

    def _rk4_free(self, h: float) -> tuple[list[float], list[float], list[float]]:
        """`_rk4` without contact, on scalars (same arithmetic as the general path)."""
        z, al, be = self.q
        vz, va, vb = self.qd
        l1, l2, l3, l4 = self.lam
        f = self._accel_free
        h2 = h / 2
        a1 = f(z, al, be, l1, l2, l3, l4)
        zb, alb, beb = z + h2 * vz, al + h2 * va, be + h2 * vb
        vz2, va2, vb2 = vz + h2 * a1[0], va + h2 * a1[1], vb + h2 * a1[2]
        a2 = f(zb, alb, beb, l1 + h2 * a1[3], l2 + h2 * a1[4], l3 + h2 * a1[5],
               l4 + h2 * a1[6])
        zc, alc, bec = z + h2 * vz2, al + h2 * va2, be + h2 * vb2
        vz3, va3, vb3 = vz + h2 * a2[0], va + h2 * a2[1], vb + h2 * a2[2]
        a3 = f(zc, alc, bec, l1 + h2 * a2[3], l2 + h2 * a2[4], l3 + h2 * a2[5],
               l4 + h2 * a2[6])
        zd, ald, bed = z + h * vz3, al + h * va3, be + h * vb3
        vz4, va4, vb4 = vz + h * a3[0], va + h * a3[1], vb + h * a3[2]
        a4 = f(zd, ald, bed, l1 + h * a3[3], l2 + h * a3[4], l3 + h * a3[5], l4 + h * a3[6])
        h6 = h / 6
        q = [z + h6 * (vz + 2 * vz2 + 2 * vz3 + vz4), al + h6 * (va + 2 * va2 + 2 * va3 + va4),
             be + h6 * (vb + 2 * vb2 + 2 * vb3 + vb4)]
        v = [vz + h6 * (a1[0] + 2 * a2[0] + 2 * a3[0] + a4[0]),
             va + h6 * (a1[1] + 2 * a2[1] + 2 * a3[1] + a4[1]),
             vb + h6 * (a1[2] + 2 * a2[2] + 2 * a3[2] + a4[2])]
        lam = []
        for j, x in enumerate((l1, l2, l3, l4)):
            x = x + h6 * (a1[3 + j] + 2 * a2[3 + j] + 2 * a3[3 + j] + a4[3 + j])
            lam.append(x if x > 0.0 else 0.0)  # the chopper's diodes: i >= 0
        return q, v, lam

    def _rk4_pinned(self, h: float) -> tuple[list[float], list[float], list[float]]:
        """`_rk4` while three or four stops hold the body still: only the coils move (the
        same arithmetic as the general path, whose stages all see the same pose)."""
        q = self.q
        l1, l2, l3, l4 = self.lam
        f = self._accel_free
        h2 = h / 2
        a1 = f(q[0], q[1], q[2], l1, l2, l3, l4)
        a2 = f(q[0], q[1], q[2], l1 + h2 * a1[3], l2 + h2 * a1[4], l3 + h2 * a1[5],
               l4 + h2 * a1[6])
        a3 = f(q[0], q[1], q[2], l1 + h2 * a2[3], l2 + h2 * a2[4], l3 + h2 * a2[5],
               l4 + h2 * a2[6])
        a4 = f(q[0], q[1], q[2], l1 + h * a3[3], l2 + h * a3[4], l3 + h * a3[5],
               l4 + h * a3[6])
        h6 = h / 6
        lam = []
        for j, x in enumerate((l1, l2, l3, l4)):
            x = x + h6 * (a1[3 + j] + 2 * a2[3 + j] + 2 * a3[3 + j] + a4[3 + j])
            lam.append(x if x > 0.0 else 0.0)
        return list(q), [0.0, 0.0, 0.0], lam

    def _rk4(self, h: float, active: tuple) -> tuple[list[float], list[float], list[float]]:
        if not active:
            return self._rk4_free(h)
        if len({n for n, _ in active}) >= 3 and self.qd == [0.0, 0.0, 0.0]:
            return self._rk4_pinned(h)
        q0, v0, l0 = self.q, self.qd, self.lam

        def add(x: list[float], d: list[float], c: float) -> list[float]:
            return [x[j] + c * d[j] for j in range(len(x))]

        k1 = self._rhs(q0, v0, l0, active)
        k2 = self._rhs(add(q0, k1[0], h / 2), add(v0, k1[1], h / 2), add(l0, k1[2], h / 2),
                       active)
        k3 = self._rhs(add(q0, k2[0], h / 2), add(v0, k2[1], h / 2), add(l0, k2[2], h / 2),
                       active)
        k4 = self._rhs(add(q0, k3[0], h), add(v0, k3[1], h), add(l0, k3[2], h), active)
        out = []
        for j, x in enumerate((q0, v0, l0)):
            out.append([x[c] + h / 6 * (k1[j][c] + 2 * k2[j][c] + 2 * k3[j][c] + k4[j][c])
                        for c in range(len(x))])
        out[2] = [max(x, 0.0) for x in out[2]]  # the chopper's diodes: i >= 0
        return out[0], out[1], out[2]

    def _project(self) -> None:
        self.q, self.qd = self.stops.project(self.q, self.qd, self.active)

    def _update_contacts(self) -> None:
        """Contact set for the next interval from the acceleration LCP."""
        cand = self.stops.candidates(self.q, self.qd)
        if not cand:
            self.active = ()
            return
        q, lam = self.q, self.lam
        acc = self._accel_free(q[0], q[1], q[2], lam[0], lam[1], lam[2], lam[3])[:3]
        act, _ = self.stops.lcp(cand, {j: self.stops.phid(acc, *j) for j in cand})
        self.active = act

    def _substep(self, h: float) -> None:
        remaining = h
        for _ in range(16):  # at most a few impacts in one substep
            act = self.active
            try:
                q1, v1, l1 = self._rk4(remaining, act)
            except _GapError:
                # a trial stage went through the catcher (large steps): locate the impact
                q1 = None
            if q1 is not None and self.stops.max_penetration(q1, act) <= TOL_POS:
                self.q, self.qd, self.lam = q1, v1, l1
                self._project()
                self._update_contacts()
                return
            lo, hi = 0.0, 1.0  # bisection on the fraction of the step to the first impact
            for _ in range(50):
                mid = 0.5 * (lo + hi)
                try:
                    qm = self._rk4(mid * remaining, act)[0]
                    through = self.stops.max_penetration(qm, act) > 0.0
                except _GapError:
                    through = True
                if through:
                    hi = mid
                else:
                    lo = mid
            self.q, self.qd, self.lam = self._rk4(hi * remaining, act)
            remaining *= 1.0 - hi
            self.active = tuple(sorted(set(act) | set(self.stops.penetrated(self.q))))
            self._project()
            self.qd = self.stops.impact(self.q, self.qd)
            self._update_contacts()
            self._project()
            if remaining <= 0.0:
                return
        raise ModelError("Plant: too many impacts in one internal step")

    # -------------------------------------------------------------------- API
    def step(self, t: float, dt: float) -> None:
        """Advance from t by `dt` seconds with the inputs in `u` held (the plant is
        time-invariant; t places the sensors' samples)."""
        if not dt > 0.0 or not math.isfinite(dt):
            raise ModelError(f"Plant: step size {dt!r} s must be positive and finite")
        if not math.isfinite(sum(self.u)):  # one C loop; the names only on a failure
            for name, value in zip(self._inputs, self.u, strict=True):
                if not math.isfinite(value):
                    raise ModelError(f"Plant: input {name} = {value!r} is not finite")
        h_max = self.p["h_max"]
        if not math.isfinite(dt / h_max - 1e-9):  # math.ceil would fail on it
            raise ModelError(f"Plant: step size {dt!r} s needs more than {MAX_SUBSTEPS} "
                             f"internal steps of at most h_max = {h_max!r} s")
        n = max(1, math.ceil(dt / h_max - 1e-9))
        if n > MAX_SUBSTEPS:
            raise ModelError(f"Plant: step size {dt!r} s needs {n} internal steps of at most "
                             f"h_max = {h_max!r} s (more than {MAX_SUBSTEPS})")
        before = self.get_state()
        try:
            self._apply_inputs()
            if self.gap_sensors.ideal and self.i_sensors.ideal:
                h = dt / n
                for _ in range(n):
                    self._substep(h)
            else:  # the sensors sample inside the step: integrate up to each sample
                now, end = t, t + dt
                while True:
                    ts = min(b.next_time() for b in (self.gap_sensors, self.i_sensors)
                             if not b.ideal)
                    if ts > end + 1e-9 * dt:
                        break
                    if ts > now:
                        self._integrate(ts - now, h_max)
                        now = ts
                    self._sample_sensors(ts)
                if end > now:
                    self._integrate(end - now, h_max)
            if not all(map(math.isfinite, self.q + self.qd + self.lam)):
                raise ModelError(f"Plant: the state became non-finite in the step from "
                                 f"t = {t!r} s (q = {self.q}, flux = {self.lam}); inputs "
                                 f"{dict(zip(self._inputs, self.u, strict=True))}")
        except (ModelError, ArithmeticError) as exc:
            self.set_state(before)  # a failed step changes nothing
            if isinstance(exc, ModelError):
                raise
            raise ModelError(f"Plant: the step from t = {t!r} s failed ({exc}); inputs "
                             f"{dict(zip(self._inputs, self.u, strict=True))}") from None
        self.time += dt

    def _integrate(self, span: float, h_max: float) -> None:
        n = max(1, math.ceil(span / h_max - 1e-9))
        h = span / n
        for _ in range(n):
            self._substep(h)

    def _sample_sensors(self, t: float) -> None:
        """Take every sensor sample due at or before t."""
        for bank, values in ((self.gap_sensors, self.gaps),
                             (self.i_sensors, self.currents)):
            if not bank.ideal and bank.next_time() <= t + 1e-9 * bank.ts:
                bank.sample(values())

    def _coil(self, n: int, lam: float, gap: float) -> tuple[float, float]:
        """(current, force) of magnet n with flux linkage `lam` at `gap` (the same
        arithmetic as the hot path)."""
        kn = self._k[n]
        big_l = self._l_leak + 2.0 * kn / gap
        i = lam / big_l
        i_sat = self._c_sat * gap
        if i > i_sat:
            return i_sat + (lam - big_l * i_sat) / self._l_leak, kn * i_sat * i_sat / (gap * gap)
        return i, kn * i * i / (gap * gap)

    def forces(self, q: list[float] | None = None,
               currents: list[float] | None = None) -> list[float]:
        """Magnet forces at pose q (default: the present state) with coil currents
        (default: the present ones)."""
        gaps = self.gaps(q)
        if currents is None:
            return [self._coil(n, self.lam[n], gaps[n])[1] for n in range(4)]
        lam = self._flux(currents, gaps)
        return [self._coil(n, lam[n], gaps[n])[1] for n in range(4)]

    def gaps(self, q: list[float] | None = None) -> list[float]:
        """The true gaps at pose q (default: the present one), the rail included."""
        q = self.q if q is None else q
        u, ir = self.u, self._ir
        return [q[0] + self._ym[n] * q[1] + self._xm[n] * q[2] + u[ir[n]] for n in range(4)]

    def currents(self) -> list[float]:
        gaps = self.gaps()
        return [c[0] for c in self._coils(gaps)]

    def _coils(self, gaps: list[float]) -> list[tuple[float, float]]:
        """(current, force) of every magnet at `gaps` with the present flux linkages; a
        gap the coil law cannot take (0: a rail set onto the magnet after the step) is a
        ModelError."""
        out = []
        for n in range(4):
            try:
                out.append(self._coil(n, self.lam[n], gaps[n]))
            except ZeroDivisionError:
                raise ModelError(f"Plant: gap[{n + 1}] = {gaps[n]!r} m leaves the current and "
                                 f"force of magnet {n + 1} undefined (rail[{n + 1}] = "
                                 f"{self.u[self._ir[n]]!r} m)") from None
        return out

    def _flux(self, currents: list[float], gaps: list[float]) -> list[float]:
        """Flux linkages that carry `currents` at `gaps` (inverse of `_coil`)."""
        out = []
        for n in range(4):
            big_l = self._l_leak + 2.0 * self._k[n] / gaps[n]
            i_sat = self._c_sat * gaps[n]
            i = currents[n]
            out.append(i * big_l if i <= i_sat else big_l * i_sat + (i - i_sat) * self._l_leak)
        return out

    def set_currents(self, currents: list[float]) -> None:
        """Set the coil flux linkages so that the coils carry `currents` at the present gaps."""
        self.lam = self._flux(currents, self.gaps())

    def accelerations(self, q: list[float], currents: list[float]) -> list[float]:
        """Free (no contact) generalised accelerations at pose q with given coil currents."""
        lam = self._flux(currents, self.gaps(q))
        return list(self._accel_free(q[0], q[1], q[2], *lam)[:3])

    def contacts(self) -> list[int]:
        """Per magnet: 1 on the skid, -1 on the catcher, 0 free."""
        return self.stops.contacts(self.q)

    def outputs(self) -> list[float]:
        """All declared outputs in declared order (`steps` is the FMU wrapper's: 0 here)."""
        gaps = self.gaps()
        coils = self._coils(gaps)
        cur = [c[0] for c in coils]
        forces = [c[1] for c in coils]
        values = (gaps + cur + list(self.q) + forces + self.gap_sensors.read(gaps)
                  + self.i_sensors.read(cur)
                  + [(gaps[0] + gaps[1] + gaps[2] + gaps[3]) / 4.0] + self.contacts())
        y = [0.0] * self._n_out
        for k, v in zip(self._out_slots, values, strict=True):
            y[k] = v
        return y
