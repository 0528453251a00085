"""The landing skids and the catcher: rigid, one-sided, perfectly inelastic stops
(standard library only; bundled into the Plant FMU).

A stop point n (a magnet, at its actual position (x_n, y_n)) has the gap
``G_n q + r_n`` with ``G_n = (1, y_n, x_n)`` for the generalised coordinates
q = (z, alpha, beta) and the rail offset r_n there: the skids and the catcher
belong to the track.  The skids hold the gap at most at ``gap_land`` (side
s = +1), the catcher at least at ``gap_min`` (s = -1).
Contact forces come from a small linear complementarity problem (LCP) solved by
enumeration, impacts from the same LCP on velocities; the plant locates impact
instants inside its step by bisection, so there is no penetration and no
bouncing.  Resting on three or four skids the pose is exact.  A rail step moves the
stops under the body: the stops it brings up push the body, inelastically, into the
nearest pose between all eight stops (a tilted one if need be); only a track twisted
beyond what the stops allow leaves no pose (a ModelError naming the rail).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from itertools import combinations

from ..errors import ModelError
from .arith import add

TOL_POS = 1e-12  # m: a stop point this close to its stop is on it
TOL_VEL = 1e-9  # m/s: ... and not moving away faster than this is in contact
TOL_LCP = 1e-9  # relative tolerance of the complementarity conditions
FOLLOW = 1e-6  # m: a body held by a stop follows it when the rail moves it by less

Active = tuple[tuple[int, int], ...]  # (stop point, side) pairs in contact


def solve(a: list[list[float]], b: list[float]) -> list[float] | None:
    """Solve a small dense system by Gaussian elimination; None if singular."""
    n = len(b)
    m = [row[:] + [b[k]] for k, row in enumerate(a)]
    scale = max((abs(x) for row in a for x in row), default=0.0) or 1.0
    for c in range(n):
        piv = max(range(c, n), key=lambda r: abs(m[r][c]))
        if abs(m[piv][c]) <= 1e-12 * scale:
            return None
        m[c], m[piv] = m[piv], m[c]
        for r in range(c + 1, n):
            f = m[r][c] / m[c][c]
            if f:
                for k in range(c, n + 1):
                    m[r][k] -= f * m[c][k]
    x = [0.0] * n
    for r in range(n - 1, -1, -1):
        x[r] = (m[r][n] - add(m[r][k] * x[k] for k in range(r + 1, n))) / m[r][r]
    return x


def _supports(on: list[tuple[int, int]]) -> list[list[tuple[int, int]]]:
    """The sets of stops a resting body can be placed on: all four (when consistent),
    then every three."""
    out = [on] if len(on) == 4 else []
    return out + [list(c) for c in combinations(on, 3)]


class Stops:
    """Stop points with rows `points[n] = (1, y_n, x_n)` of the gap map, limits
    {+1: gap_land, -1: gap_min}, and `minv_times(v)` = M^-1 v of the body.  `a`, `b`:
    when the points sit exactly at (-a, +b), (-a, -b), (+a, +b), (+a, -b), poses on
    three or four stops follow from eq. 10 in closed form."""

    def __init__(self, points: list[tuple[float, float, float]], gap_land: float,
                 gap_min: float, minv_times: Callable[[tuple | list], list[float]],
                 a: float, b: float, rail: list[float] | None = None) -> None:
        self.points = points
        self.lim = {1: gap_land, -1: gap_min}
        self.a, self.b = a, b
        self.r = list(rail) if rail is not None else [0.0] * 4
        self.nominal = [(p[1], p[2]) for p in points] == [(b, -a), (-b, -a), (b, a), (-b, a)]
        # Minv G^T for each stop point, and G Minv G^T (the contact compliance)
        self.mg = [minv_times(gs) for gs in points]
        self.w = [[add(points[r][c] * self.mg[s][c] for c in range(3)) for s in range(4)]
                  for r in range(4)]
        self._inverses: dict[tuple, list[list[float]] | None] = {}

    def gap(self, q: list[float], n: int) -> float:
        """The gap at stop point n, the rail included."""
        gs = self.points[n]
        return gs[0] * q[0] + gs[1] * q[1] + gs[2] * q[2] + self.r[n]

    def phi(self, q: list[float], n: int, s: int) -> float:
        """Signed stop distance of point n against side s (skid +1, catcher -1); > 0
        penetrates."""
        gs = self.points[n]
        return s * (gs[0] * q[0] + gs[1] * q[1] + gs[2] * q[2] + self.r[n] - self.lim[s])

    def phid(self, qd: list[float], n: int, s: int) -> float:
        gs = self.points[n]
        return s * (gs[0] * qd[0] + gs[1] * qd[1] + gs[2] * qd[2])

    def compliance_inv(self, active: Active) -> list[list[float]] | None:
        inv = self._inverses.get(active, False)
        if inv is False:
            a = [[sn * sm * self.w[n][m] for (m, sm) in active] for (n, sn) in active]
            cols = [solve(a, [1.0 if r == c else 0.0 for r in range(len(a))])
                    for c in range(len(a))]
            inv = None if any(c is None for c in cols) else \
                [[cols[c][r] for c in range(len(a))] for r in range(len(a))]  # type: ignore
            self._inverses[active] = inv
        return inv  # type: ignore[return-value]

    def lcp(self, cand: Active, b: dict) -> tuple[Active, list[float]]:
        """Contact set and multipliers: w_j = b_j - sum_k A_jk x_k <= 0, x >= 0, x w = 0."""
        scale = max((abs(v) for v in b.values()), default=0.0) or 1.0
        # largest sets first: a body resting on three or four stops is then pinned
        for size in range(len(cand), -1, -1):
            for act in combinations(cand, size):
                inv = self.compliance_inv(act) if act else []
                if inv is None:
                    continue
                x = [add(inv[r][c] * b[act[c]] for c in range(size)) for r in range(size)]
                if any(xi < -TOL_LCP * scale for xi in x):
                    continue
                ok = True
                for j in cand:
                    if j in act:
                        continue
                    n, sn = j
                    wj = b[j] - add(sn * sm * self.w[n][m] * x[c]
                                    for c, (m, sm) in enumerate(act))
                    if wj > TOL_LCP * scale:
                        ok = False
                        break
                if ok:
                    return act, x
        raise ModelError("Plant: contact problem has no solution (inconsistent stops)")

    def candidates(self, q: list[float], qd: list[float]) -> Active:
        """Stop points on a stop and not moving away from it."""
        z, al, be = q
        vz, va, vb = qd
        land, low, r = self.lim[1], self.lim[-1], self.r
        out = []
        for n, (_, y, x) in enumerate(self.points):
            g = z + y * al + x * be + r[n]
            if g - land > -TOL_POS and vz + y * va + x * vb > -TOL_VEL:
                out.append((n, 1))
            elif low - g > -TOL_POS and -(vz + y * va + x * vb) > -TOL_VEL:
                out.append((n, -1))
        return tuple(out)

    def constrain(self, acc: list[float], active: Active) -> list[float]:
        """The accelerations with the contact forces of the active set added."""
        inv = self.compliance_inv(active)
        b = [self.phid(acc, n, s) for (n, s) in active]
        x = [add(inv[r][c] * b[c] for c in range(len(b))) for r in range(len(b))]
        for (n, s), xi in zip(active, x, strict=True):
            mg = self.mg[n]
            acc = [acc[c] - s * xi * mg[c] for c in range(3)]
        return acc

    def project(self, q: list[float], qd: list[float], active: Active
                ) -> tuple[list[float], list[float]]:
        """Put the points of the active set exactly on their stops (positions and
        velocities) with no point beyond any stop; `q` and `qd` are not changed.

        After an instant change of the rail `active` may hold stops that moved: a point
        beyond one of its stops is on that one (not on the other, which the rail took
        away), and a stop that moved away from its point by more than FOLLOW no longer
        holds it (the body falls onto it later, it is not pulled after it).  When the
        projection onto the active stops would put another point beyond its stop, or
        the active stops are more than the three degrees of freedom can meet, the
        stops push the body into the nearest pose between all of them (`_settle`)."""
        if not active:
            return q, qd
        on: dict[int, int] = {}  # point -> side: the stop it is nearer to or beyond
        for n, s in active:
            if n not in on or self.phi(q, n, s) > self.phi(q, n, on[n]):
                on[n] = s
        held = tuple((n, s) for n, s in sorted(on.items()) if self.phi(q, n, s) > -FOLLOW)
        if len(on) >= 3:
            # fully supported: the pose from the stop heights.  On a warped track four
            # heights disagree: the body rests on the three that keep the fourth clear
            # (a stop the chosen three would push it through is a support to try too:
            # one at the body, then one the rail moved away, but not far enough)
            pool = dict(held)
            for n in range(4):
                for side in (1, -1):
                    if n not in pool and abs(self.phi(q, n, side)) < FOLLOW:
                        pool[n] = side
            wider = {**pool, **{n: s for n, s in on.items() if n not in pool}}
            for supports in (pool, wider) if wider != pool else (pool,):
                for rows in _supports(sorted(supports.items())):
                    q3 = self._pose(rows)
                    if q3 is not None and self._clear(q3):
                        return q3, [0.0, 0.0, 0.0]
        if not held:
            if self._clear(q):  # every active stop moved away: the body stays
                return q, qd
        else:
            inv = self.compliance_inv(held)
            if inv is not None:
                q1, qd1 = list(q), list(qd)
                for vec, err in ((q1, [self.phi(q, n, s) for n, s in held]),
                                 (qd1, [self.phid(qd, n, s) for n, s in held])):
                    x = [add(inv[r][c] * err[c] for c in range(len(err)))
                         for r in range(len(err))]
                    for (n, s), xi in zip(held, x, strict=True):
                        mg = self.mg[n]
                        for c in range(3):
                            vec[c] -= s * xi * mg[c]
                if self._clear(q1):
                    return q1, qd1
        q1 = self._settle(q)
        return q1, self.impact(q1, qd)

    def _settle(self, q: list[float]) -> list[float]:
        """The pose nearest `q` in the body's mass metric with no point beyond any stop
        (where perfectly inelastic stops push the body): the LCP
        phi_j(q') = phi_j(q) - sum_k A_jk x_k <= 0, x >= 0, x phi(q') = 0 over all eight
        stops, A the signed contact compliance.  Its solution q' is unique (M is
        positive definite); it is found by enumeration, smallest sets first, of at most
        three stops (the body has three degrees of freedom: four stops, or both stops
        of one point, are singular).  A ModelError when no pose fits between the stops."""
        stops = [(n, s) for n in range(4) for s in (1, -1)]
        b = [self.phi(q, n, s) for n, s in stops]
        tol = 1e-3 * TOL_POS
        for size in range(4):
            for act in combinations(range(8), size):
                a = [[stops[j][1] * stops[k][1] * self.w[stops[j][0]][stops[k][0]]
                      for k in act] for j in act]
                x = solve(a, [b[j] for j in act])
                if x is None or any(x[r] * a[r][r] < -tol for r in range(size)):
                    continue
                if all(b[j] - add(stops[j][1] * stops[k][1] * self.w[stops[j][0]][stops[k][0]]
                                  * x[c] for c, k in enumerate(act)) <= tol
                       for j in range(8) if j not in act):
                    q1 = list(q)
                    for k, xi in zip(act, x, strict=True):
                        n, s = stops[k]
                        mg = self.mg[n]
                        for c in range(3):
                            q1[c] -= s * xi * mg[c]
                    return q1
        raise ModelError(f"Plant: no pose of the vehicle keeps every magnet between its "
                         f"catcher and its skid on the rail {self.r} m (gap_min = "
                         f"{self.lim[-1]!r} m, gap_land = {self.lim[1]!r} m)")

    def _clear(self, q: list[float]) -> bool:
        """No stop point beyond any stop."""
        return all(self.phi(q, n, s) <= TOL_POS for n in range(4) for s in (1, -1))

    def _pose(self, rows: list[tuple[int, int]]) -> list[float] | None:
        """The pose with the points of `rows` (three, or four consistent ones) exactly on
        their stops."""
        if not self.nominal:
            return solve([list(self.points[n]) for n, _ in rows[:3]],
                          [self.lim[s] - self.r[n] for n, s in rows[:3]])
        # the symmetric geometry: eq. 10 in closed form, the missing height from the
        # rigid body's redundancy g1 + g4 = g2 + g3
        g: list[float | None] = [None] * 4
        for n, s in rows:
            g[n] = self.lim[s] - self.r[n]
        if g[3] is None:
            g[3] = g[1] + g[2] - g[0]
        elif g[0] is None:
            g[0] = g[1] + g[2] - g[3]
        elif g[1] is None:
            g[1] = g[0] + g[3] - g[2]
        elif g[2] is None:
            g[2] = g[0] + g[3] - g[1]
        a, b = self.a, self.b
        return [(g[0] + g[1] + g[2] + g[3]) / 4.0, (g[0] - g[1] + g[2] - g[3]) / (4.0 * b),
                (-g[0] - g[1] + g[2] + g[3]) / (4.0 * a)]

    def impact(self, q: list[float], qd: list[float]) -> list[float]:
        """Velocities after a perfectly inelastic impact on the stops the body is at."""
        cand = tuple((n, s) for n in range(4) for s in (1, -1) if self.phi(q, n, s) > -TOL_POS)
        b = {j: self.phid(qd, *j) for j in cand}
        act, x = self.lcp(cand, b)
        for (n, s), xi in zip(act, x, strict=True):
            mg = self.mg[n]
            qd = [qd[c] - s * xi * mg[c] for c in range(3)]
        return qd

    def penetrated(self, q: list[float]) -> Active:
        """Every (point, side) beyond its stop."""
        return tuple((n, s) for n in range(4) for s in (1, -1) if self.phi(q, n, s) > 0.0)

    def max_penetration(self, q: list[float], active: Active) -> float:
        z, al, be = q
        land, low, r = self.lim[1], self.lim[-1], self.r
        worst = -math.inf
        for n, (_, y, x) in enumerate(self.points):
            g = z + y * al + x * be + r[n]
            if (n, 1) not in active and g - land > worst:
                worst = g - land
            if (n, -1) not in active and low - g > worst:
                worst = low - g
        return worst

    def contacts(self, q: list[float]) -> list[int]:
        """Per stop point: 1 on the skid, -1 on the catcher, 0 free."""
        out = []
        for n in range(4):
            if self.phi(q, n, 1) > -TOL_POS:
                out.append(1)
            elif self.phi(q, n, -1) > -TOL_POS:
                out.append(-1)
            else:
                out.append(0)
        return out
