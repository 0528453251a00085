/*
 * contact.c - the C twin of contact.py (see contact.h).  Every expression keeps
 * Python's operand order; `sum(...)` starts from 0.0 (Python's int 0 + x is 0.0 + x);
 * `max`/`min` keep the first extreme item and replace it only on a strict comparison,
 * so NaNs go the way Python's go; subsets are enumerated in itertools.combinations'
 * order.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "contact.h"

int contact_solve(int n, const double *a, const double *b, double *x) {
    double m[CONTACT_MAX][CONTACT_MAX + 1];
    double scale = 0.0; /* max((abs(x) for row in a for x in row), default=0.0) or 1.0 */
    for (int r = 0; r < n; r++) {
        for (int c = 0; c < n; c++) {
            m[r][c] = a[r * n + c];
            double v = fabs(m[r][c]);
            if ((r == 0 && c == 0) || v > scale) scale = v;
        }
        m[r][n] = b[r];
    }
    if (scale == 0.0) scale = 1.0;
    for (int c = 0; c < n; c++) {
        int piv = c;
        double best = fabs(m[c][c]);
        for (int r = c + 1; r < n; r++) {
            double v = fabs(m[r][c]);
            if (v > best) {
                best = v;
                piv = r;
            }
        }
        if (fabs(m[piv][c]) <= 1e-12 * scale) return 0;
        if (piv != c) {
            double tmp[CONTACT_MAX + 1];
            memcpy(tmp, m[c], sizeof tmp);
            memcpy(m[c], m[piv], sizeof tmp);
            memcpy(m[piv], tmp, sizeof tmp);
        }
        for (int r = c + 1; r < n; r++) {
            if (m[c][c] == 0.0) return CONTACT_ZERO_DIV; /* only with a NaN scale */
            double f = m[r][c] / m[c][c];
            if (f != 0.0)
                for (int k = c; k <= n; k++) m[r][k] -= f * m[c][k];
        }
    }
    for (int r = n - 1; r >= 0; r--) {
        double s = 0.0;
        for (int k = r + 1; k < n; k++) s += m[r][k] * x[k];
        if (m[r][r] == 0.0) return CONTACT_ZERO_DIV;
        x[r] = (m[r][n] - s) / m[r][r];
    }
    return 1;
}

void contact_mv(const double mi[3][3], const double v[3], double out[3]) {
    double o[3];
    for (int r = 0; r < 3; r++) o[r] = mi[r][0] * v[0] + mi[r][1] * v[1] + mi[r][2] * v[2];
    memcpy(out, o, sizeof o);
}

static double lim(const Stops *st, int s) { return s == 1 ? st->land : st->low; }

void stops_init(Stops *st, const double points[4][3], double gap_land, double gap_min,
                const double minv[3][3], double a, double b, const double rail[4]) {
    memcpy(st->points, points, sizeof st->points);
    st->land = gap_land;
    st->low = gap_min;
    st->a = a;
    st->b = b;
    for (int n = 0; n < 4; n++) st->r[n] = rail != NULL ? rail[n] : 0.0;
    const double ny[4] = {b, -b, b, -b}, nx[4] = {-a, -a, a, a};
    st->nominal = 1;
    for (int n = 0; n < 4; n++)
        if (!(points[n][1] == ny[n] && points[n][2] == nx[n])) st->nominal = 0;
    for (int s = 0; s < 4; s++) contact_mv(minv, points[s], st->mg[s]);
    for (int r = 0; r < 4; r++)
        for (int s = 0; s < 4; s++) {
            double sum = 0.0;
            for (int c = 0; c < 3; c++) sum += points[r][c] * st->mg[s][c];
            st->w[r][s] = sum;
        }
}

double stops_gap(const Stops *st, const double q[3], int n) {
    const double *gs = st->points[n];
    return gs[0] * q[0] + gs[1] * q[1] + gs[2] * q[2] + st->r[n];
}

double stops_phi(const Stops *st, const double q[3], int n, int s) {
    const double *gs = st->points[n];
    return (double)s * (gs[0] * q[0] + gs[1] * q[1] + gs[2] * q[2] + st->r[n] - lim(st, s));
}

double stops_phid(const Stops *st, const double qd[3], int n, int s) {
    const double *gs = st->points[n];
    return (double)s * (gs[0] * qd[0] + gs[1] * qd[1] + gs[2] * qd[2]);
}

/* compliance_inv: 1 with inv[r][c] (row stride CONTACT_MAX), 0 for None, or
 * CONTACT_ZERO_DIV.  Python memoises it; the result is the same computed afresh. */
static int compliance_inv(const Stops *st, const Active *act,
                          double inv[CONTACT_MAX][CONTACT_MAX]) {
    int k = act->len;
    double a[CONTACT_MAX * CONTACT_MAX], e[CONTACT_MAX], col[CONTACT_MAX];
    for (int i = 0; i < k; i++)
        for (int j = 0; j < k; j++)
            a[i * k + j] =
                (double)(act->j[i].s * act->j[j].s) * st->w[act->j[i].n][act->j[j].n];
    /* a singular (or dividing-by-zero) matrix fails on every column alike */
    for (int c = 0; c < k; c++) {
        for (int r = 0; r < k; r++) e[r] = r == c ? 1.0 : 0.0;
        int ok = contact_solve(k, a, e, col);
        if (ok != 1) return ok;
        for (int r = 0; r < k; r++) inv[r][c] = col[r];
    }
    return 1;
}

void contact_error_text(int code, char *why, size_t nwhy) {
    if (code == CONTACT_ZERO_DIV)
        snprintf(why, nwhy, "float division by zero");
    else if (code == CONTACT_SINGULAR) /* what the Python FMU reports for contact.py's */
        snprintf(why, nwhy, "Plant: internal error: TypeError(\"'NoneType' object is not "
                            "subscriptable\")");
}

int stops_lcp(const Stops *st, const Active *cand, const double b[], Active *act, double x[],
              char *why, size_t nwhy) {
    int len = cand->len;
    double scale = 0.0;
    for (int k = 0; k < len; k++) {
        double v = fabs(b[k]);
        if (k == 0 || v > scale) scale = v;
    }
    if (scale == 0.0) scale = 1.0;
    double inv[CONTACT_MAX][CONTACT_MAX];
    /* largest sets first: a body resting on three or four stops is then pinned */
    for (int size = len; size >= 0; size--) {
        int idx[CONTACT_MAX];
        for (int i = 0; i < size; i++) idx[i] = i;
        for (;;) {
            Active a = {.len = size};
            int in[CONTACT_MAX] = {0};
            for (int i = 0; i < size; i++) {
                a.j[i] = cand->j[idx[i]];
                in[idx[i]] = 1;
            }
            int ok = size ? compliance_inv(st, &a, inv) : 1;
            if (ok == CONTACT_ZERO_DIV) {
                contact_error_text(ok, why, nwhy);
                return ok;
            }
            if (ok == 1) {
                double xs[CONTACT_MAX];
                int good = 1;
                for (int r = 0; r < size; r++) {
                    double s = 0.0;
                    for (int c = 0; c < size; c++) s += inv[r][c] * b[idx[c]];
                    xs[r] = s;
                }
                for (int r = 0; r < size; r++)
                    if (xs[r] < -TOL_LCP * scale) good = 0;
                for (int jj = 0; good && jj < len; jj++) {
                    if (in[jj]) continue;
                    int n = cand->j[jj].n, sn = cand->j[jj].s;
                    double s = 0.0;
                    for (int c = 0; c < size; c++)
                        s += (double)(sn * a.j[c].s) * st->w[n][a.j[c].n] * xs[c];
                    double wj = b[jj] - s;
                    if (wj > TOL_LCP * scale) good = 0;
                }
                if (good) {
                    *act = a;
                    memcpy(x, xs, sizeof(double) * (size_t)size);
                    return 0;
                }
            }
            /* the next combination in lexicographic order */
            int i = size - 1;
            while (i >= 0 && idx[i] == len - size + i) i--;
            if (i < 0) break;
            idx[i]++;
            for (int j = i + 1; j < size; j++) idx[j] = idx[j - 1] + 1;
        }
    }
    snprintf(why, nwhy, "Plant: contact problem has no solution (inconsistent stops)");
    return CONTACT_ERROR;
}

void stops_candidates(const Stops *st, const double q[3], const double qd[3], Active *out) {
    double z = q[0], al = q[1], be = q[2], vz = qd[0], va = qd[1], vb = qd[2];
    double land = st->land, low = st->low;
    out->len = 0;
    for (int n = 0; n < 4; n++) {
        double y = st->points[n][1], x = st->points[n][2];
        double g = z + y * al + x * be + st->r[n];
        if (g - land > -TOL_POS && vz + y * va + x * vb > -TOL_VEL)
            out->j[out->len++] = (StopSide){n, 1};
        else if (low - g > -TOL_POS && -(vz + y * va + x * vb) > -TOL_VEL)
            out->j[out->len++] = (StopSide){n, -1};
    }
}

int stops_constrain(const Stops *st, double acc[3], const Active *active, char *why,
                    size_t nwhy) {
    double inv[CONTACT_MAX][CONTACT_MAX], b[CONTACT_MAX], x[CONTACT_MAX];
    int ok = compliance_inv(st, active, inv);
    if (ok != 1) {
        ok = ok == 0 ? CONTACT_SINGULAR : ok;
        contact_error_text(ok, why, nwhy);
        return ok;
    }
    int k = active->len;
    for (int i = 0; i < k; i++) b[i] = stops_phid(st, acc, active->j[i].n, active->j[i].s);
    for (int r = 0; r < k; r++) {
        double s = 0.0;
        for (int c = 0; c < k; c++) s += inv[r][c] * b[c];
        x[r] = s;
    }
    for (int i = 0; i < k; i++) {
        const double *mg = st->mg[active->j[i].n];
        for (int c = 0; c < 3; c++) acc[c] = acc[c] - (double)active->j[i].s * x[i] * mg[c];
    }
    return 0;
}

/* _pose: 1 with q, 0 for None, or CONTACT_ZERO_DIV */
static int pose(const Stops *st, const StopSide rows[], int nrows, double q[3]) {
    if (!st->nominal) {
        double a[9], b[3];
        for (int i = 0; i < 3; i++) {
            int n = rows[i].n;
            for (int c = 0; c < 3; c++) a[3 * i + c] = st->points[n][c];
            b[i] = lim(st, rows[i].s) - st->r[n];
        }
        return contact_solve(3, a, b, q);
    }
    /* the symmetric geometry: eq. 10 in closed form, the missing height from the
     * rigid body's redundancy g1 + g4 = g2 + g3 */
    double g[4] = {0.0, 0.0, 0.0, 0.0};
    int has[4] = {0, 0, 0, 0};
    for (int i = 0; i < nrows; i++) {
        g[rows[i].n] = lim(st, rows[i].s) - st->r[rows[i].n];
        has[rows[i].n] = 1;
    }
    if (!has[3])
        g[3] = g[1] + g[2] - g[0];
    else if (!has[0])
        g[0] = g[1] + g[2] - g[3];
    else if (!has[1])
        g[1] = g[0] + g[3] - g[2];
    else if (!has[2])
        g[2] = g[0] + g[3] - g[1];
    double a = st->a, b = st->b;
    q[0] = (g[0] + g[1] + g[2] + g[3]) / 4.0;
    q[1] = (g[0] - g[1] + g[2] - g[3]) / (4.0 * b);
    q[2] = (-g[0] - g[1] + g[2] + g[3]) / (4.0 * a);
    return 1;
}

static int clear(const Stops *st, const double q[3]) {
    for (int n = 0; n < 4; n++)
        if (!(stops_phi(st, q, n, 1) <= TOL_POS) || !(stops_phi(st, q, n, -1) <= TOL_POS))
            return 0;
    return 1;
}

/* _settle: the pose nearest q in the mass metric with no point beyond any stop, by the
 * position LCP over all eight stops (sets of at most three, smallest first); 0 with
 * out[], CONTACT_NO_POSE when no pose fits, or CONTACT_ZERO_DIV */
static int settle(const Stops *st, const double q[3], double out[3]) {
    StopSide stops[8];
    double b[8];
    int k = 0;
    for (int n = 0; n < 4; n++)
        for (int s = 1; s >= -1; s -= 2) {
            stops[k] = (StopSide){n, s};
            b[k++] = stops_phi(st, q, n, s);
        }
    double tol = 1e-3 * TOL_POS;
    for (int size = 0; size < 4; size++) {
        int idx[3];
        for (int i = 0; i < size; i++) idx[i] = i;
        for (;;) {
            double a[9], bs[3], x[3];
            int in[8] = {0};
            for (int r = 0; r < size; r++) {
                in[idx[r]] = 1;
                bs[r] = b[idx[r]];
                for (int c = 0; c < size; c++)
                    a[r * size + c] = (double)(stops[idx[r]].s * stops[idx[c]].s) *
                                      st->w[stops[idx[r]].n][stops[idx[c]].n];
            }
            int ok = contact_solve(size, a, bs, x);
            if (ok == CONTACT_ZERO_DIV) return ok;
            int good = ok == 1;
            for (int r = 0; good && r < size; r++)
                if (x[r] * a[r * size + r] < -tol) good = 0;
            for (int j = 0; good && j < 8; j++) {
                if (in[j]) continue;
                double sum = 0.0;
                for (int c = 0; c < size; c++)
                    sum += (double)(stops[j].s * stops[idx[c]].s) *
                           st->w[stops[j].n][stops[idx[c]].n] * x[c];
                if (!(b[j] - sum <= tol)) good = 0;
            }
            if (good) {
                double q1[3] = {q[0], q[1], q[2]};
                for (int i = 0; i < size; i++) {
                    const double *mg = st->mg[stops[idx[i]].n];
                    for (int c = 0; c < 3; c++) q1[c] -= (double)stops[idx[i]].s * x[i] * mg[c];
                }
                memcpy(out, q1, sizeof q1);
                return 0;
            }
            /* the next combination in lexicographic order */
            int i = size - 1;
            while (i >= 0 && idx[i] == 8 - size + i) i--;
            if (i < 0) break;
            idx[i]++;
            for (int j = i + 1; j < size; j++) idx[j] = idx[j - 1] + 1;
        }
    }
    return CONTACT_NO_POSE;
}

int stops_project(const Stops *st, double q[3], double qd[3], const Active *active,
                  char *why, size_t nwhy) {
    if (active->len == 0) return 0;
    /* point -> side: the stop it is nearer to or beyond (a rail jump may have put it
     * beyond the other one); the first pair wins a tie, as in Python's dict */
    int side[4] = {0, 0, 0, 0};
    int count = 0;
    for (int i = 0; i < active->len; i++) {
        int n = active->j[i].n, s = active->j[i].s;
        if (side[n] == 0)
            count++;
        else if (!(stops_phi(st, q, n, s) > stops_phi(st, q, n, side[n])))
            continue;
        side[n] = s;
    }
    /* held: the stops that did not move away by more than FOLLOW */
    Active held = {.len = 0};
    for (int n = 0; n < 4; n++)
        if (side[n] != 0 && stops_phi(st, q, n, side[n]) > -FOLLOW)
            held.j[held.len++] = (StopSide){n, side[n]};
    if (count >= 3) {
        /* fully supported: the pose from the stop heights.  On a warped track four
         * heights disagree: the body rests on the three that keep the fourth clear
         * (a stop the chosen three would push it through is a support to try too:
         * one at the body, then one the rail moved away, but not far enough) */
        int ps[2][4] = {{0, 0, 0, 0}, {0, 0, 0, 0}};
        for (int i = 0; i < held.len; i++) ps[0][held.j[i].n] = held.j[i].s;
        for (int n = 0; n < 4; n++) {
            if (ps[0][n] == 0 && fabs(stops_phi(st, q, n, 1)) < FOLLOW)
                ps[0][n] = 1;
            else if (ps[0][n] == 0 && fabs(stops_phi(st, q, n, -1)) < FOLLOW)
                ps[0][n] = -1;
        }
        int wider = 0;
        for (int n = 0; n < 4; n++) {
            ps[1][n] = ps[0][n] != 0 ? ps[0][n] : side[n];
            wider |= ps[1][n] != ps[0][n];
        }
        for (int pass = 0; pass <= wider; pass++) {
            StopSide pool[4];
            int np = 0;
            for (int n = 0; n < 4; n++)
                if (ps[pass][n] != 0) pool[np++] = (StopSide){n, ps[pass][n]};
            /* _supports: all four (when four), then every three in combinations' order */
            StopSide sets[5][4];
            int sizes[5], nsets = 0;
            if (np == 4) {
                memcpy(sets[0], pool, sizeof pool);
                sizes[nsets++] = 4;
            }
            for (int i = 0; i < np; i++)
                for (int j = i + 1; j < np; j++)
                    for (int k = j + 1; k < np; k++) {
                        sets[nsets][0] = pool[i];
                        sets[nsets][1] = pool[j];
                        sets[nsets][2] = pool[k];
                        sizes[nsets++] = 3;
                    }
            for (int i = 0; i < nsets; i++) {
                double q3[3];
                int ok = pose(st, sets[i], sizes[i], q3);
                if (ok == CONTACT_ZERO_DIV) {
                    contact_error_text(ok, why, nwhy);
                    return ok;
                }
                if (ok == 1 && clear(st, q3)) {
                    memcpy(q, q3, sizeof q3);
                    qd[0] = qd[1] = qd[2] = 0.0;
                    return 0;
                }
            }
        }
    }
    if (held.len == 0) {
        if (clear(st, q)) return 0; /* every active stop moved away: the body stays */
    } else {
        double inv[CONTACT_MAX][CONTACT_MAX];
        int ok = compliance_inv(st, &held, inv);
        if (ok == CONTACT_ZERO_DIV) {
            contact_error_text(ok, why, nwhy);
            return ok;
        }
        if (ok == 1) {
            int k = held.len;
            double err[2][CONTACT_MAX];
            for (int i = 0; i < k; i++) {
                err[0][i] = stops_phi(st, q, held.j[i].n, held.j[i].s);
                err[1][i] = stops_phid(st, qd, held.j[i].n, held.j[i].s);
            }
            double q1[3] = {q[0], q[1], q[2]}, qd1[3] = {qd[0], qd[1], qd[2]};
            double *vecs[2] = {q1, qd1};
            for (int v = 0; v < 2; v++) {
                double x[CONTACT_MAX];
                for (int r = 0; r < k; r++) {
                    double s = 0.0;
                    for (int c = 0; c < k; c++) s += inv[r][c] * err[v][c];
                    x[r] = s;
                }
                for (int i = 0; i < k; i++) {
                    const double *mg = st->mg[held.j[i].n];
                    for (int c = 0; c < 3; c++)
                        vecs[v][c] -= (double)held.j[i].s * x[i] * mg[c];
                }
            }
            if (clear(st, q1)) {
                memcpy(q, q1, sizeof q1);
                memcpy(qd, qd1, sizeof qd1);
                return 0;
            }
        }
    }
    /* the stops push the body into the nearest pose between all of them */
    double q1[3];
    int ok = settle(st, q, q1);
    if (ok == CONTACT_ZERO_DIV) contact_error_text(ok, why, nwhy);
    if (ok) return ok;
    memcpy(q, q1, sizeof q1);
    return stops_impact(st, q, qd, why, nwhy);
}

int stops_impact(const Stops *st, const double q[3], double qd[3], char *why, size_t nwhy) {
    Active cand = {.len = 0}, act;
    double b[CONTACT_MAX], x[CONTACT_MAX];
    for (int n = 0; n < 4; n++)
        for (int s = 1; s >= -1; s -= 2)
            if (stops_phi(st, q, n, s) > -TOL_POS) cand.j[cand.len++] = (StopSide){n, s};
    for (int k = 0; k < cand.len; k++) b[k] = stops_phid(st, qd, cand.j[k].n, cand.j[k].s);
    int ok = stops_lcp(st, &cand, b, &act, x, why, nwhy);
    if (ok != 0) return ok;
    for (int i = 0; i < act.len; i++) {
        const double *mg = st->mg[act.j[i].n];
        for (int c = 0; c < 3; c++) qd[c] = qd[c] - (double)act.j[i].s * x[i] * mg[c];
    }
    return 0;
}

void stops_penetrated(const Stops *st, const double q[3], Active *out) {
    out->len = 0;
    for (int n = 0; n < 4; n++)
        for (int s = 1; s >= -1; s -= 2)
            if (stops_phi(st, q, n, s) > 0.0) out->j[out->len++] = (StopSide){n, s};
}

static int has(const Active *a, int n, int s) {
    for (int i = 0; i < a->len; i++)
        if (a->j[i].n == n && a->j[i].s == s) return 1;
    return 0;
}

double stops_max_penetration(const Stops *st, const double q[3], const Active *active) {
    double z = q[0], al = q[1], be = q[2], land = st->land, low = st->low;
    double worst = -INFINITY;
    for (int n = 0; n < 4; n++) {
        double y = st->points[n][1], x = st->points[n][2];
        double g = z + y * al + x * be + st->r[n];
        if (!has(active, n, 1) && g - land > worst) worst = g - land;
        if (!has(active, n, -1) && low - g > worst) worst = low - g;
    }
    return worst;
}

void stops_contacts(const Stops *st, const double q[3], int out[4]) {
    for (int n = 0; n < 4; n++) {
        if (stops_phi(st, q, n, 1) > -TOL_POS)
            out[n] = 1;
        else if (stops_phi(st, q, n, -1) > -TOL_POS)
            out[n] = -1;
        else
            out[n] = 0;
    }
}

void active_union_sorted(const Active *a, const Active *b, Active *out) {
    Active u = {.len = 0};
    const Active *both[2] = {a, b};
    for (int k = 0; k < 2; k++)
        for (int i = 0; i < both[k]->len; i++)
            if (!has(&u, both[k]->j[i].n, both[k]->j[i].s)) u.j[u.len++] = both[k]->j[i];
    for (int i = 1; i < u.len; i++) /* insertion sort on (n, s) */
        for (int j = i; j > 0; j--) {
            StopSide p = u.j[j - 1], c = u.j[j];
            if (p.n < c.n || (p.n == c.n && p.s < c.s)) break;
            u.j[j - 1] = c;
            u.j[j] = p;
        }
    *out = u;
}
