/*
 * plant.c - the C twin of plant.py (the EMS vehicle), behind fmi/native/model.h.
 *
 * The physics, the integration and the error texts are plant.py's; see there for the
 * model.  This file mirrors it function by function (with contact.c and sensors.c)
 * so that the two agree bit for bit: every expression keeps Python's operand order,
 * `x if x > 0.0 else 0.0` and `max(x, 0.0)` stay the different things they are for
 * -0.0 and NaN, and where Python fails (a ZeroDivisionError inside a step, the checks
 * that keep math.ceil from an OverflowError) the twin checks the same condition and
 * fails with the same text.
 *
 * Everything lives in struct Model (no pointers): the layer copies it as the FMU state.
 * A failing call puts the model back as it was (Python's step and reset do the same
 * with their get_state/set_state).
 */
#include "model.h"

#include <stdint.h>

#include "contact.h"
#include "sensors.h"

#define MAX_SUBSTEPS 50000 /* per doStep: a larger step is refused, not run for hours */

static const int IV[4] = {U_v_1, U_v_2, U_v_3, U_v_4};
static const int IR[4] = {U_rail_1, U_rail_2, U_rail_3, U_rail_4};
static const int IFAULT[4] = {U_coil_fault_1, U_coil_fault_2, U_coil_fault_3, U_coil_fault_4};

typedef struct {
    int causality, index;
    const char *name;
} VarName;
#define VAR_NAME(vr, name, causality, index, ...) {causality, index, name},
static const VarName VAR_NAMES[] = {MODEL_VARIABLES(VAR_NAME)};

struct Model {
    /* set by model_init only: the parameters and what follows from them */
    double p[N_PARAMETERS];
    double k[4], xm[4], ym[4], l_leak, r, c_sat;
    double mass0[3][3];
    /* what a step may change (save() copies from here) */
    int has_payload; /* self._payload is not None */
    double payload[3];
    double mass[3][3], minv[3][3], qg[3];
    Stops stops;
    int open[4];
    double q[3], qd[3], lam[4], time;
    Active active;
    SensorBank gap_sensors, i_sensors;
};

const size_t MODEL_SIZE = sizeof(Model);

/* ------------------------------------------------------------------ messages */

static const char *name_of(int causality, int index) {
    for (size_t k = 0; k < sizeof VAR_NAMES / sizeof VAR_NAMES[0]; k++)
        if (VAR_NAMES[k].causality == causality && VAR_NAMES[k].index == index)
            return VAR_NAMES[k].name;
    return "?";
}

/* appends to why[0..n) at *len, never past its end */
static void add(char *why, size_t n, size_t *len, const char *fmt, const char *s) {
    if (*len + 1 >= n) return;
    int w = snprintf(why + *len, n - *len, fmt, s);
    if (w > 0) *len += (size_t)w < n - *len ? (size_t)w : n - *len - 1;
}

/* str(list) of floats */
static void add_list(char *why, size_t n, size_t *len, const double *x, int k) {
    char b[32];
    add(why, n, len, "%s", "[");
    for (int j = 0; j < k; j++) add(why, n, len, j ? ", %s" : "%s", py_repr(x[j], b));
    add(why, n, len, "%s", "]");
}

/* str(dict(zip(inputs, u))) */
static void add_inputs(char *why, size_t n, size_t *len, const double *u) {
    char b[32];
    add(why, n, len, "%s", "{");
    for (int k = 0; k < N_INPUTS; k++) {
        add(why, n, len, k ? ", '%s': " : "'%s': ", name_of(CAUSALITY_INPUT, k));
        add(why, n, len, "%s", py_repr(u[k], b));
    }
    add(why, n, len, "%s", "}");
}

static int fail_ceil(double x, char *why, size_t n) { /* math.ceil of inf or nan */
    snprintf(why, n, "cannot convert float %s to integer", isnan(x) ? "NaN" : "infinity");
    return CONTACT_ERROR;
}

/* ------------------------------------------------------------------ helpers */

static void mv(const Model *m, const double v[3], double out[3]) {
    contact_mv(m->minv, v, out);
}

static void gaps_at(const Model *m, const double *u, const double q[3], double g[4]) {
    for (int n = 0; n < 4; n++) g[n] = q[0] + m->ym[n] * q[1] + m->xm[n] * q[2] + u[IR[n]];
}

/* _coil: (current, force) of magnet n; also the hot path's arithmetic */
static int coil(const Model *m, int n, double lam, double gap, double *i_out, double *f_out,
                char *why, size_t nw) {
    double kn = m->k[n];
    if (gap == 0.0) goto zero_div;
    double big_l = m->l_leak + 2.0 * kn / gap;
    if (big_l == 0.0) goto zero_div;
    double i = lam / big_l;
    double i_sat = m->c_sat * gap;
    double gg = gap * gap;
    if (i > i_sat) { /* saturated: the gap flux stays at B_sat, the rest is leakage */
        *i_out = i_sat + (lam - big_l * i_sat) / m->l_leak;
        if (gg == 0.0) goto zero_div;
        *f_out = kn * i_sat * i_sat / gg;
    } else {
        *i_out = i;
        if (gg == 0.0) goto zero_div;
        *f_out = kn * i * i / gg;
    }
    return 0;
zero_div:
    contact_error_text(CONTACT_ZERO_DIV, why, nw);
    return CONTACT_ZERO_DIV;
}

/* _coils: (current, force) of every magnet at the gaps g[]; a gap the coil law cannot
 * take (0: a rail set onto the magnet after the step) fails with the Python text */
static int coils(const Model *m, const double *u, const double g[4], double cur[4],
                 double f[4], char *why, size_t nw) {
    for (int n = 0; n < 4; n++)
        if (coil(m, n, m->lam[n], g[n], &cur[n], &f[n], why, nw)) {
            char b1[32], b2[32];
            snprintf(why, nw, "Plant: gap[%d] = %s m leaves the current and force of magnet "
                     "%d undefined (rail[%d] = %s m)", n + 1, py_repr(g[n], b1), n + 1, n + 1,
                     py_repr(u[IR[n]], b2));
            return CONTACT_ERROR;
        }
    return 0;
}

static int currents(const Model *m, const double *u, double cur[4], char *why, size_t nw) {
    double g[4], f[4];
    gaps_at(m, u, m->q, g);
    return coils(m, u, g, cur, f, why, nw);
}

/* _accel_free: generalised accelerations without contact forces, flux derivatives */
static int accel_free(const Model *m, const double *u, double z, double al, double be,
                      const double lam[4], double out[7], char *why, size_t nw) {
    double qz = m->qg[0] + u[U_F_ext], qa = m->qg[1] + u[U_T_alpha],
           qb = m->qg[2] + u[U_T_beta];
    for (int n = 0; n < 4; n++) {
        double gap = z + m->ym[n] * al + m->xm[n] * be + u[IR[n]];
        if (!(gap > 0.0)) {
            char b1[32], b2[32];
            snprintf(why, nw, "Plant: gap[%d] = %s m is not positive (rail[%d] = %s m)", n + 1,
                     py_repr(gap, b1), n + 1, py_repr(u[IR[n]], b2));
            return CONTACT_GAP;
        }
        double i, f;
        int st = coil(m, n, lam[n], gap, &i, &f, why, nw);
        if (st) return st;
        if (!(f < INFINITY)) {
            char b1[32], b2[32];
            snprintf(why, nw, "Plant: force of magnet %d = %s N (current %s A)", n + 1,
                     py_repr(f, b1), py_repr(i, b2));
            return CONTACT_ERROR;
        }
        qz -= f;
        qa -= m->ym[n] * f;
        qb -= m->xm[n] * f;
        double d = m->open[n] ? -(m->r + m->p[P_R_open]) * i : u[IV[n]] - m->r * i;
        out[3 + n] = (lam[n] <= 0.0 && d < 0.0) ? 0.0 : d;
    }
    const double(*mi)[3] = m->minv;
    out[0] = mi[0][0] * qz + mi[0][1] * qa + mi[0][2] * qb;
    out[1] = mi[1][0] * qz + mi[1][1] * qa + mi[1][2] * qb;
    out[2] = mi[2][0] * qz + mi[2][1] * qa + mi[2][2] * qb;
    return 0;
}

/* _rk4_free: without contact, on scalars */
static int rk4_free(const Model *m, const double *u, double h, double q[3], double v[3],
                    double lam[4], char *why, size_t nw) {
    double z = m->q[0], al = m->q[1], be = m->q[2];
    double vz = m->qd[0], va = m->qd[1], vb = m->qd[2];
    const double *l = m->lam;
    double a1[7], a2[7], a3[7], a4[7], ls[4];
    int st;
    double h2 = h / 2;
    if ((st = accel_free(m, u, z, al, be, l, a1, why, nw))) return st;
    double zb = z + h2 * vz, alb = al + h2 * va, beb = be + h2 * vb;
    double vz2 = vz + h2 * a1[0], va2 = va + h2 * a1[1], vb2 = vb + h2 * a1[2];
    for (int j = 0; j < 4; j++) ls[j] = l[j] + h2 * a1[3 + j];
    if ((st = accel_free(m, u, zb, alb, beb, ls, a2, why, nw))) return st;
    double zc = z + h2 * vz2, alc = al + h2 * va2, bec = be + h2 * vb2;
    double vz3 = vz + h2 * a2[0], va3 = va + h2 * a2[1], vb3 = vb + h2 * a2[2];
    for (int j = 0; j < 4; j++) ls[j] = l[j] + h2 * a2[3 + j];
    if ((st = accel_free(m, u, zc, alc, bec, ls, a3, why, nw))) return st;
    double zd = z + h * vz3, ald = al + h * va3, bed = be + h * vb3;
    double vz4 = vz + h * a3[0], va4 = va + h * a3[1], vb4 = vb + h * a3[2];
    for (int j = 0; j < 4; j++) ls[j] = l[j] + h * a3[3 + j];
    if ((st = accel_free(m, u, zd, ald, bed, ls, a4, why, nw))) return st;
    double h6 = h / 6;
    q[0] = z + h6 * (vz + 2 * vz2 + 2 * vz3 + vz4);
    q[1] = al + h6 * (va + 2 * va2 + 2 * va3 + va4);
    q[2] = be + h6 * (vb + 2 * vb2 + 2 * vb3 + vb4);
    v[0] = vz + h6 * (a1[0] + 2 * a2[0] + 2 * a3[0] + a4[0]);
    v[1] = va + h6 * (a1[1] + 2 * a2[1] + 2 * a3[1] + a4[1]);
    v[2] = vb + h6 * (a1[2] + 2 * a2[2] + 2 * a3[2] + a4[2]);
    for (int j = 0; j < 4; j++) {
        double x = l[j] + h6 * (a1[3 + j] + 2 * a2[3 + j] + 2 * a3[3 + j] + a4[3 + j]);
        lam[j] = x > 0.0 ? x : 0.0; /* the chopper's diodes: i >= 0 */
    }
    return 0;
}

/* _rk4_pinned: three or four stops hold the body still, only the coils move */
static int rk4_pinned(const Model *m, const double *u, double h, double q[3], double v[3],
                      double lam[4], char *why, size_t nw) {
    const double *p = m->q, *l = m->lam;
    double a1[7], a2[7], a3[7], a4[7], ls[4];
    int st;
    double h2 = h / 2;
    if ((st = accel_free(m, u, p[0], p[1], p[2], l, a1, why, nw))) return st;
    for (int j = 0; j < 4; j++) ls[j] = l[j] + h2 * a1[3 + j];
    if ((st = accel_free(m, u, p[0], p[1], p[2], ls, a2, why, nw))) return st;
    for (int j = 0; j < 4; j++) ls[j] = l[j] + h2 * a2[3 + j];
    if ((st = accel_free(m, u, p[0], p[1], p[2], ls, a3, why, nw))) return st;
    for (int j = 0; j < 4; j++) ls[j] = l[j] + h * a3[3 + j];
    if ((st = accel_free(m, u, p[0], p[1], p[2], ls, a4, why, nw))) return st;
    double h6 = h / 6;
    for (int j = 0; j < 4; j++) {
        double x = l[j] + h6 * (a1[3 + j] + 2 * a2[3 + j] + 2 * a3[3 + j] + a4[3 + j]);
        lam[j] = x > 0.0 ? x : 0.0;
    }
    memcpy(q, p, 3 * sizeof(double));
    v[0] = v[1] = v[2] = 0.0;
    return 0;
}

/* _rhs: (qd, acc, dlam) with the contact forces of `active` */
static int rhs(const Model *m, const double *u, const double q[3], const double qd[3],
               const double lam[4], const Active *active, double kq[3], double kv[3],
               double kl[4], char *why, size_t nw) {
    double a[7];
    int st = accel_free(m, u, q[0], q[1], q[2], lam, a, why, nw);
    if (st) return st;
    memcpy(kq, qd, 3 * sizeof(double));
    memcpy(kv, a, 3 * sizeof(double));
    memcpy(kl, a + 3, 4 * sizeof(double));
    if (active->len) return stops_constrain(&m->stops, kv, active, why, nw);
    return 0;
}

static int rk4(const Model *m, const double *u, double h, const Active *active, double q[3],
               double v[3], double lam[4], char *why, size_t nw) {
    if (!active->len) return rk4_free(m, u, h, q, v, lam, why, nw);
    int seen[4] = {0, 0, 0, 0}, points = 0;
    for (int i = 0; i < active->len; i++)
        if (!seen[active->j[i].n]++) points++;
    if (points >= 3 && m->qd[0] == 0.0 && m->qd[1] == 0.0 && m->qd[2] == 0.0)
        return rk4_pinned(m, u, h, q, v, lam, why, nw);
    const double *q0 = m->q, *v0 = m->qd, *l0 = m->lam;
    /* k[stage][0..2]: qd, k[stage][3..5]: acc, k[stage][6..9]: dlam */
    double k[4][10], xq[3], xv[3], xl[4];
    int st;
    if ((st = rhs(m, u, q0, v0, l0, active, k[0], k[0] + 3, k[0] + 6, why, nw))) return st;
    for (int s = 1; s < 4; s++) {
        double c = s < 3 ? h / 2 : h;
        for (int j = 0; j < 3; j++) xq[j] = q0[j] + c * k[s - 1][j];
        for (int j = 0; j < 3; j++) xv[j] = v0[j] + c * k[s - 1][3 + j];
        for (int j = 0; j < 4; j++) xl[j] = l0[j] + c * k[s - 1][6 + j];
        if ((st = rhs(m, u, xq, xv, xl, active, k[s], k[s] + 3, k[s] + 6, why, nw))) return st;
    }
    const double *x0[3] = {q0, v0, l0};
    double *out[3] = {q, v, lam};
    const int len[3] = {3, 3, 4}, off[3] = {0, 3, 6};
    for (int j = 0; j < 3; j++)
        for (int c = 0; c < len[j]; c++) {
            int i = off[j] + c;
            out[j][c] = x0[j][c] + h / 6 * (k[0][i] + 2 * k[1][i] + 2 * k[2][i] + k[3][i]);
        }
    for (int c = 0; c < 4; c++) /* max(x, 0.0): the chopper's diodes, NaN kept */
        lam[c] = 0.0 > lam[c] ? 0.0 : lam[c];
    return 0;
}

static int project(Model *m, char *why, size_t nw) {
    int st = stops_project(&m->stops, m->q, m->qd, &m->active, why, nw);
    if (st == CONTACT_NO_POSE) { /* Stops._settle's ModelError */
        char b1[32], b2[32];
        size_t len = 0;
        add(why, nw, &len, "%s", "Plant: no pose of the vehicle keeps every magnet between its "
            "catcher and its skid on the rail ");
        add_list(why, nw, &len, m->stops.r, 4);
        add(why, nw, &len, " m (gap_min = %s m, ", py_repr(m->stops.low, b1));
        add(why, nw, &len, "gap_land = %s m)", py_repr(m->stops.land, b2));
        st = CONTACT_ERROR;
    }
    return st;
}

/* _update_contacts: the contact set for the next interval from the acceleration LCP */
static int update_contacts(Model *m, const double *u, char *why, size_t nw) {
    Active cand;
    stops_candidates(&m->stops, m->q, m->qd, &cand);
    if (!cand.len) {
        m->active.len = 0;
        return 0;
    }
    double a[7], b[CONTACT_MAX], x[CONTACT_MAX];
    int st = accel_free(m, u, m->q[0], m->q[1], m->q[2], m->lam, a, why, nw);
    if (st) return st;
    for (int k = 0; k < cand.len; k++)
        b[k] = stops_phid(&m->stops, a, cand.j[k].n, cand.j[k].s);
    Active act;
    if ((st = stops_lcp(&m->stops, &cand, b, &act, x, why, nw))) return st;
    m->active = act;
    return 0;
}

/* _after_jump: contacts again after an instant change of the body or of the stops */
static int after_jump(Model *m, const double *u, char *why, size_t nw) {
    Active beyond;
    int st;
    stops_penetrated(&m->stops, m->q, &beyond);
    if (beyond.len) {
        active_union_sorted(&m->active, &beyond, &m->active);
        if ((st = project(m, why, nw))) return st;
        if ((st = stops_impact(&m->stops, m->q, m->qd, why, nw))) return st;
    }
    if ((st = update_contacts(m, u, why, nw))) return st;
    return project(m, why, nw);
}

/* _configure_mass: mass matrix, gravity and stops with a point payload (m, x, y) */
static int configure_mass(Model *m, const double pl[3], char *why, size_t nw) {
    if (m->has_payload && pl[0] == m->payload[0] && pl[1] == m->payload[1] &&
        pl[2] == m->payload[2])
        return 0;
    const double *p = m->p;
    double ml = pl[0], xl = pl[1], yl = pl[2];
    char b1[32], b2[32], b3[32];
    if (!(ml >= 0.0)) {
        snprintf(why, nw, "Plant: input m_load = %s kg must be >= 0", py_repr(ml, b1));
        return CONTACT_ERROR;
    }
    double(*m0)[3] = m->mass0;
    double mass[3][3] = {
        {m0[0][0] + ml, m0[0][1] + ml * yl, m0[0][2] + ml * xl},
        {m0[1][0] + ml * yl, m0[1][1] + ml * yl * yl, m0[1][2] + ml * xl * yl},
        {m0[2][0] + ml * xl, m0[2][1] + ml * xl * yl, m0[2][2] + ml * xl * xl}};
    double cols[3][3];
    for (int c = 0; c < 3; c++) {
        double e[3] = {c == 0 ? 1.0 : 0.0, c == 1 ? 1.0 : 0.0, c == 2 ? 1.0 : 0.0};
        int ok = contact_solve(3, &mass[0][0], e, cols[c]);
        if (ok == CONTACT_ZERO_DIV) {
            contact_error_text(ok, why, nw);
            return ok;
        }
        if (ok == 0) { /* singular: every column alike */
            if (!m->has_payload)
                snprintf(why, nw, "Plant: x_cg = %s makes the mass matrix singular "
                         "(check y_cg too)", py_repr(p[P_x_cg], b1));
            else
                snprintf(why, nw, "Plant: payload m_load = %s kg at (%s, %s) m makes the mass "
                         "matrix singular", py_repr(ml, b1), py_repr(xl, b2), py_repr(yl, b3));
            return CONTACT_ERROR;
        }
    }
    for (int r = 0; r < 3; r++)
        for (int c = 0; c < 3; c++) m->minv[r][c] = cols[c][r];
    double mg = p[P_M] * p[P_g], g = p[P_g];
    m->qg[0] = mg + ml * g;
    m->qg[1] = mg * p[P_y_cg] + ml * g * yl;
    m->qg[2] = mg * p[P_x_cg] + ml * g * xl;
    double points[4][3], rail[4];
    for (int n = 0; n < 4; n++) {
        points[n][0] = 1.0;
        points[n][1] = m->ym[n];
        points[n][2] = m->xm[n];
        rail[n] = m->stops.r[n];
    }
    stops_init(&m->stops, (const double(*)[3])points, p[P_gap_land], p[P_gap_min],
               (const double(*)[3])m->minv, p[P_a], p[P_b], m->has_payload ? rail : NULL);
    memcpy(m->mass, mass, sizeof mass);
    memcpy(m->payload, pl, sizeof m->payload);
    m->has_payload = 1;
    return 0;
}

/* _apply_inputs: the payload (momentum conserved), the rail under the stops, the faults */
static int apply_inputs(Model *m, const double *u, char *why, size_t nw) {
    int st;
    for (int n = 0; n < 4; n++) m->open[n] = u[IFAULT[n]] >= 0.5;
    double pl[3] = {u[U_m_load], u[U_x_load], u[U_y_load]};
    if (!(m->has_payload && pl[0] == m->payload[0] && pl[1] == m->payload[1] &&
          pl[2] == m->payload[2])) {
        double mom[3];
        for (int r = 0; r < 3; r++) {
            double s = 0.0;
            for (int c = 0; c < 3; c++) s += m->mass0[r][c] * m->qd[c];
            mom[r] = s;
        }
        if ((st = configure_mass(m, pl, why, nw))) return st;
        mv(m, mom, m->qd);
        if ((st = after_jump(m, u, why, nw))) return st;
    }
    int moved = 0;
    for (int n = 0; n < 4; n++) moved |= u[IR[n]] != m->stops.r[n];
    if (moved) {
        for (int n = 0; n < 4; n++) m->stops.r[n] = u[IR[n]];
        if ((st = after_jump(m, u, why, nw))) return st;
    }
    return 0;
}

/* _sample_sensors: every sensor sample due at or before t */
static int sample_sensors(Model *m, const double *u, double t, char *why, size_t nw) {
    SensorBank *b = &m->gap_sensors;
    if (!b->ideal && sensor_bank_next_time(b) <= t + 1e-9 * b->ts) {
        double g[4];
        gaps_at(m, u, m->q, g);
        sensor_bank_sample(b, g);
    }
    b = &m->i_sensors;
    if (!b->ideal && sensor_bank_next_time(b) <= t + 1e-9 * b->ts) {
        double c[4];
        int st = currents(m, u, c, why, nw);
        if (st) return st;
        sensor_bank_sample(b, c);
    }
    return 0;
}

static int start(Model *m, const double *u, double t0, char *why, size_t nw) {
    int st;
    double ts = m->p[P_sensor_Ts];
    if (!isfinite(t0 / ts - 1e-9)) { /* the sample index math.ceil would fail on */
        char b1[32], b2[32];
        snprintf(why, nw, "Plant: start time %s s is not on the sensors' sample grid "
                 "(t0 / sensor_Ts = %s)", py_repr(t0, b1), py_repr(t0 / ts, b2));
        return CONTACT_ERROR;
    }
    m->time = t0;
    if ((st = sensor_bank_reset(&m->gap_sensors, t0, why, nw))) return st;
    if ((st = sensor_bank_reset(&m->i_sensors, t0, why, nw))) return st;
    return sample_sensors(m, u, t0, why, nw);
}

static int reset(Model *m, const double *u, char *why, size_t nw) {
    const double *p = m->p;
    const double zero[3] = {0.0, 0.0, 0.0};
    int st;
    if ((st = configure_mass(m, zero, why, nw))) return st;
    for (int n = 0; n < 4; n++) m->stops.r[n] = 0.0;
    m->q[0] = p[P_z0];
    m->q[1] = p[P_alpha0];
    m->q[2] = p[P_beta0];
    for (int n = 0; n < 4; n++) {
        double gap = stops_gap(&m->stops, m->q, n);
        if (!(p[P_gap_min] - TOL_POS <= gap && gap <= p[P_gap_land] + TOL_POS)) {
            char b1[32], b2[32], b3[32], b4[32];
            snprintf(why, nw, "Plant: z0 = %s with alpha0 = %s, beta0 = %s puts magnet %d at "
                     "gap %s m, outside [gap_min, gap_land]", py_repr(p[P_z0], b1),
                     py_repr(p[P_alpha0], b2), py_repr(p[P_beta0], b3), n + 1,
                     py_repr(gap, b4));
            return CONTACT_ERROR;
        }
    }
    memset(m->qd, 0, sizeof m->qd);
    memset(m->lam, 0, sizeof m->lam);
    m->time = 0.0;
    m->active.len = 0;
    /* the contacts on the straight track (the magnets carry no current: the rail does
     * not matter to the forces), which the inputs then change */
    double u0[N_INPUTS];
    memcpy(u0, u, sizeof u0);
    for (int n = 0; n < 4; n++) u0[IR[n]] = 0.0;
    if ((st = update_contacts(m, u0, why, nw))) return st;
    if ((st = project(m, why, nw))) return st;
    if ((st = apply_inputs(m, u, why, nw))) return st;
    if ((st = update_contacts(m, u, why, nw))) return st;
    return start(m, u, 0.0, why, nw);
}

static int substep(Model *m, const double *u, double h, char *why, size_t nw) {
    double remaining = h;
    int st;
    for (int it = 0; it < 16; it++) { /* at most a few impacts in one substep */
        Active act = m->active;
        double q1[3], v1[3], l1[4];
        st = rk4(m, u, remaining, &act, q1, v1, l1, why, nw);
        if (st != 0 && st != CONTACT_GAP) return st;
        /* (a trial stage through the catcher, CONTACT_GAP, locates the impact too) */
        if (st == 0 && stops_max_penetration(&m->stops, q1, &act) <= TOL_POS) {
            memcpy(m->q, q1, sizeof q1);
            memcpy(m->qd, v1, sizeof v1);
            memcpy(m->lam, l1, sizeof l1);
            if ((st = project(m, why, nw))) return st;
            return update_contacts(m, u, why, nw);
        }
        double lo = 0.0, hi = 1.0; /* bisection on the fraction of the step to the impact */
        for (int b = 0; b < 50; b++) {
            double mid = 0.5 * (lo + hi);
            int through;
            st = rk4(m, u, mid * remaining, &act, q1, v1, l1, why, nw);
            if (st == CONTACT_GAP)
                through = 1;
            else if (st)
                return st;
            else
                through = stops_max_penetration(&m->stops, q1, &act) > 0.0;
            if (through)
                hi = mid;
            else
                lo = mid;
        }
        if ((st = rk4(m, u, hi * remaining, &act, q1, v1, l1, why, nw))) return st;
        memcpy(m->q, q1, sizeof q1);
        memcpy(m->qd, v1, sizeof v1);
        memcpy(m->lam, l1, sizeof l1);
        remaining *= 1.0 - hi;
        Active beyond;
        stops_penetrated(&m->stops, m->q, &beyond);
        active_union_sorted(&act, &beyond, &m->active);
        if ((st = project(m, why, nw))) return st;
        if ((st = stops_impact(&m->stops, m->q, m->qd, why, nw))) return st;
        if ((st = update_contacts(m, u, why, nw))) return st;
        if ((st = project(m, why, nw))) return st;
        if (remaining <= 0.0) return 0;
    }
    snprintf(why, nw, "Plant: too many impacts in one internal step");
    return CONTACT_ERROR;
}

static int integrate(Model *m, const double *u, double span, double h_max, char *why,
                     size_t nw) {
    double c = span / h_max - 1e-9;
    if (!isfinite(c)) return fail_ceil(c, why, nw);
    c = ceil(c);
    double n = c > 1.0 ? c : 1.0; /* max(1, ...) */
    double h = span / n;
    for (double k = 0; k < n; k++) {
        int st = substep(m, u, h, why, nw);
        if (st) return st;
    }
    return 0;
}

static int step_body(Model *m, const double *u, double t, double dt, double n, char *why,
                     size_t nw) {
    int st;
    double h_max = m->p[P_h_max];
    if ((st = apply_inputs(m, u, why, nw))) return st;
    SensorBank *gs = &m->gap_sensors, *is = &m->i_sensors;
    if (gs->ideal && is->ideal) {
        double h = dt / n;
        for (double k = 0; k < n; k++)
            if ((st = substep(m, u, h, why, nw))) return st;
        return 0;
    }
    /* the sensors sample inside the step: integrate up to each sample */
    double now = t, end = t + dt;
    for (;;) {
        double ts = 0.0;
        int first = 1;
        SensorBank *banks[2] = {gs, is};
        for (int k = 0; k < 2; k++) { /* min(...): the first least one */
            if (banks[k]->ideal) continue;
            double x = sensor_bank_next_time(banks[k]);
            if (first || x < ts) ts = x;
            first = 0;
        }
        if (ts > end + 1e-9 * dt) break;
        if (ts > now) {
            if ((st = integrate(m, u, ts - now, h_max, why, nw))) return st;
            now = ts;
        }
        if ((st = sample_sensors(m, u, ts, why, nw))) return st;
    }
    if (end > now) return integrate(m, u, end - now, h_max, why, nw);
    return 0;
}

/* ------------------------------------------------------------------ the contract */

int model_init(Model *m, const double p[], const double u[], char *why, size_t n) {
    memset(m, 0, sizeof *m); /* padding too: the state compares and hashes bytewise */
    memcpy(m->p, p, sizeof m->p);
    char b1[32], b2[32];
    if (!(p[P_gap_min] < p[P_gap_land])) {
        snprintf(why, n, "Plant: gap_min = %s must be below gap_land = %s m",
                 py_repr(p[P_gap_min], b1), py_repr(p[P_gap_land], b2));
        return CONTACT_ERROR;
    }
    double a = p[P_a], b = p[P_b];
    const double xs[4] = {-a, -a, a, a}, ys[4] = {b, -b, b, -b};
    const double mu0 = 4.0e-7 * 3.141592653589793; /* params.MU0 */
    double k = mu0 * pow(p[P_N], 2.0) * p[P_A] / 4.0; /* magnet.force_constant */
    for (int j = 0; j < 4; j++) {
        m->k[j] = k * (1.0 + p[P_dk_1 + j]);
        m->xm[j] = xs[j] + p[P_dx_1 + j];
        m->ym[j] = ys[j] + p[P_dy_1 + j];
    }
    m->l_leak = p[P_L_leak];
    m->r = p[P_R];
    /* saturation: i_sat = 2 gap B_sat / (mu0 N), i.e. c_sat * gap */
    m->c_sat = 2.0 * p[P_B_sat] / (mu0 * p[P_N]);
    double mm = p[P_M], xc = p[P_x_cg], yc = p[P_y_cg];
    const double mass0[3][3] = {{mm, mm * yc, mm * xc}, {mm * yc, p[P_J_alpha], 0.0},
                                {mm * xc, 0.0, p[P_J_beta]}};
    memcpy(m->mass0, mass0, sizeof mass0);
    m->has_payload = 0;
    const double zero[3] = {0.0, 0.0, 0.0};
    int st = configure_mass(m, zero, why, n);
    if (st) return st;
    double ts = p[P_sensor_Ts];
    uint64_t seed = (uint64_t)p[P_sensor_seed];
    sensor_bank_init(&m->gap_sensors, 4, p[P_gap_sensor_noise], p[P_gap_sensor_T], ts, seed, 0);
    sensor_bank_init(&m->i_sensors, 4, p[P_i_sensor_noise], p[P_i_sensor_T], ts, seed, 1);
    return reset(m, u, why, n);
}

int model_restart(Model *m, const double u[], double t0, char *why, size_t n) {
    Model before; /* memcpy, not assignment: the padding too */
    memcpy(&before, m, sizeof before);
    int st = reset(m, u, why, n);
    if (!st) st = start(m, u, t0, why, n);
    if (st) memcpy(m, &before, sizeof *m);
    return st;
}

int model_outputs(Model *m, const double u[], double y[], char *why, size_t n) {
    double g[4], cur[4], f[4], gm[4], im[4];
    int c[4];
    gaps_at(m, u, m->q, g);
    int st = coils(m, u, g, cur, f, why, n);
    if (st) return st;
    sensor_bank_read(&m->gap_sensors, g, gm);
    sensor_bank_read(&m->i_sensors, cur, im);
    stops_contacts(&m->stops, m->q, c);
    for (int j = 0; j < 4; j++) {
        y[Y_gap_1 + j] = g[j];
        y[Y_i_1 + j] = cur[j];
        y[Y_F_1 + j] = f[j];
        y[Y_gap_meas_1 + j] = gm[j];
        y[Y_i_meas_1 + j] = im[j];
        y[Y_contact_1 + j] = c[j];
    }
    y[Y_z] = m->q[0];
    y[Y_alpha] = m->q[1];
    y[Y_beta] = m->q[2];
    y[Y_gap_mean] = (g[0] + g[1] + g[2] + g[3]) / 4.0;
    return 0;
}

/* The model before a step, for a failed step to change nothing: bytewise (the padding
 * too), but without what no step writes: the parameters and the constants model_init
 * derives from them (the fields before has_payload), and the random generators of ideal
 * sensor banks, which never draw (2.5 kB each: copied at every step they would cost a
 * third of the step). */
#define SAVED_FROM offsetof(Model, has_payload)
static void save(Model *to, const Model *from) {
    memcpy((char *)to + SAVED_FROM, (const char *)from + SAVED_FROM,
           offsetof(Model, gap_sensors) - SAVED_FROM);
    const SensorBank *banks[2] = {&from->gap_sensors, &from->i_sensors};
    SensorBank *out[2] = {&to->gap_sensors, &to->i_sensors};
    for (int k = 0; k < 2; k++)
        memcpy(out[k], banks[k], banks[k]->ideal ? offsetof(SensorBank, rng)
                                                 : sizeof(SensorBank));
}

static void restore(Model *m, const Model *saved) {
    save(m, saved); /* (what save left out is the same in both) */
}

int model_step(Model *m, const double u[], double t, double dt, char *why, size_t n) {
    char b1[32], b2[32];
    if (!(dt > 0.0) || !isfinite(dt)) {
        snprintf(why, n, "Plant: step size %s s must be positive and finite", py_repr(dt, b1));
        return CONTACT_ERROR;
    }
    for (int k = 0; k < N_INPUTS; k++)
        if (!isfinite(u[k])) {
            snprintf(why, n, "Plant: input %s = %s is not finite", name_of(CAUSALITY_INPUT, k),
                     py_repr(u[k], b1));
            return CONTACT_ERROR;
        }
    double h_max = m->p[P_h_max];
    double c = dt / h_max - 1e-9;
    if (!isfinite(c)) { /* math.ceil would fail on it */
        snprintf(why, n, "Plant: step size %s s needs more than %d internal steps of at most "
                 "h_max = %s s", py_repr(dt, b1), MAX_SUBSTEPS, py_repr(h_max, b2));
        return CONTACT_ERROR;
    }
    c = ceil(c);
    double nsub = c > 1.0 ? c : 1.0; /* max(1, ...) */
    if (nsub > MAX_SUBSTEPS) {
        snprintf(why, n, "Plant: step size %s s needs %.0f internal steps of at most "
                 "h_max = %s s (more than %d)", py_repr(dt, b1), nsub, py_repr(h_max, b2),
                 MAX_SUBSTEPS);
        return CONTACT_ERROR;
    }
    Model before;
    save(&before, m);
    int st = step_body(m, u, t, dt, nsub, why, n);
    if (!st) {
        int finite = 1;
        for (int j = 0; j < 3; j++) finite &= isfinite(m->q[j]) && isfinite(m->qd[j]);
        for (int j = 0; j < 4; j++) finite &= isfinite(m->lam[j]) != 0;
        if (!finite) {
            size_t len = 0;
            add(why, n, &len, "Plant: the state became non-finite in the step from t = %s s ",
                py_repr(t, b1));
            add(why, n, &len, "%s", "(q = ");
            add_list(why, n, &len, m->q, 3);
            add(why, n, &len, "%s", ", flux = ");
            add_list(why, n, &len, m->lam, 4);
            add(why, n, &len, "%s", "); inputs ");
            add_inputs(why, n, &len, u);
            st = CONTACT_ERROR;
        }
    } else if (st == CONTACT_ZERO_DIV) { /* an ArithmeticError: Python says where */
        size_t len = 0;
        add(why, n, &len, "Plant: the step from t = %s s failed (float division by zero); "
            "inputs ", py_repr(t, b1));
        add_inputs(why, n, &len, u);
    }
    if (st) {
        restore(m, &before); /* a failed step changes nothing */
        return st;
    }
    m->time += dt;
    return 0;
}

int model_set_parameter(Model *m, int p_index, double value, char *why, size_t n) {
    (void)m;
    char b[32];
    snprintf(why, n, "Plant: %s = %s is a fixed parameter: it cannot change during a run",
             name_of(CAUSALITY_PARAMETER, p_index), py_repr(value, b));
    return CONTACT_ERROR;
}
