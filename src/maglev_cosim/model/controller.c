/*
 * controller.c - the Controller's native twin: controller.py in C, bit for bit (see
 * fmi/native/model.h for the contract, controller.py for what the control law does and
 * why).  Every expression keeps Python's operands and order: a * b * c is (a * b) * c,
 * sum() is 0 + x0 + x1 + ... (CPython 3.11; from 3.12 on sum() of floats is compensated
 * and the supervisor's force sums would have to follow), min()/max() keep the first of
 * equal or unordered arguments (Python compares the next item against the current
 * best, so NaN never wins from second place), math.sqrt/exp are sqrt/exp.
 *
 * Where Python's `/` raises ZeroDivisionError (a zero gap in the fault detection) the
 * step fails with the text the FMU wrapper reports; unlike Python, which leaves that
 * sample half done, the step is rolled back like any failed one.
 */
#include "model.h"
#include "sampling.h"

enum { PARKED, LIFTING, LEVITATING, LANDING, FAULT_LANDING, FAULT_HOLD };

/* sgn(y_n), sgn(x_n) of the magnets (-a, +b), (-a, -b), (+a, +b), (+a, -b) */
static const double SY[4] = {1.0, -1.0, 1.0, -1.0};
static const double SX[4] = {-1.0, -1.0, 1.0, 1.0};
static const int P_LOOP[3][5] = {
    {P_Kp_z, P_Ki_z, P_Kd_z, P_Tf_z, P_i_z_max},
    {P_Kp_alpha, P_Ki_alpha, P_Kd_alpha, P_Tf_alpha, P_i_alpha_max},
    {P_Kp_beta, P_Ki_beta, P_Kd_beta, P_Tf_beta, P_i_beta_max},
};
static const int U_GAP[4] = {U_gap_1, U_gap_2, U_gap_3, U_gap_4};
static const int U_CUR[4] = {U_i_1, U_i_2, U_i_3, U_i_4};
static const int Y_IREF[4] = {Y_i_ref_1, Y_i_ref_2, Y_i_ref_3, Y_i_ref_4};
static const int Y_FAULT[4] = {Y_fault_1, Y_fault_2, Y_fault_3, Y_fault_4};

/* the loops' constants, as the tuples of Controller._loops */
typedef struct {
    double kp, ki_ts, kd_tf, a_f, lim;
} Loop;

struct Model {
    double p[N_PARAMETERS];
    /* configure() */
    double phi[2][2];
    Loop loops[3];
    int two_dof, supervised;
    double droop, x[4], y[4], i_hold_per_gap, est_a;
    /* reset_state(); Python's None estimates are a flag beside the array (the ints
     * together: no padding in the FMU state) */
    int started, mode, has_est, has_frozen;
    int dead[4];
    double pre[2], xi[3], xf[3], ef;
    double suspect[4], last_ref[4];
    double est[3], frozen[3];
    double land_cmd, settled, fade;
    /* SampledBlock: k, y, the pending queue */
    SampledState s;
};

const size_t MODEL_SIZE = sizeof(Model);

/* Python's min(a, b), max(a, b), clamp() */
static double py_min(double a, double b) { return b < a ? b : a; }
static double py_max(double a, double b) { return b > a ? b : a; }
static double clamp(double x, double lo, double hi) { return x < lo ? lo : x > hi ? hi : x; }

static int any4i(const int v[4]) { return v[0] || v[1] || v[2] || v[3]; }
/* any() of floats: truthiness, NaN counts as true */
static int any4d(const double v[4]) {
    return v[0] != 0.0 || v[1] != 0.0 || v[2] != 0.0 || v[3] != 0.0;
}

/* Python's float `/` raises on a zero divisor where C gives inf or NaN: the text the
 * FMU wrapper reports for that exception (its traceback aside). */
static int zero_division(char *why, size_t n) {
    snprintf(why, n, "%s: internal error: ZeroDivisionError('float division by zero')",
             MODEL_NAME);
    return 1;
}

static void configure(Model *m) {
    const double *p = m->p;
    double ts = p[P_Ts], w = p[P_w_ref];
    double e = exp(-w * ts);
    m->phi[0][0] = e * (1.0 + w * ts);
    m->phi[0][1] = e * ts;
    m->phi[1][0] = -e * w * w * ts;
    m->phi[1][1] = e * (1.0 - w * ts);
    for (int j = 0; j < 3; ++j) {
        const int *q = P_LOOP[j];
        double tf = p[q[3]];
        m->loops[j] = (Loop){p[q[0]], p[q[1]] * ts, p[q[2]] / tf, exp(-ts / tf), p[q[4]]};
    }
    m->two_dof = (int)p[P_structure] == 1;
    m->supervised = (int)p[P_supervisor] == 1;
    m->droop = (p[P_Kc_model] + p[P_R_model]) / p[P_Kc_model];
    for (int n = 0; n < 4; ++n) {
        m->x[n] = SX[n] * p[P_a_model];
        m->y[n] = SY[n] * p[P_b_model];
    }
    m->i_hold_per_gap = sqrt(p[P_M_model] * p[P_g_model] / (4.0 * p[P_k_model]));
    m->est_a = 1.0 - exp(-ts / 0.05);
}

static void reset_state(Model *m) {
    m->started = 0;
    m->pre[0] = m->pre[1] = 0.0;
    for (int j = 0; j < 3; ++j) m->xi[j] = m->xf[j] = 0.0;
    m->ef = 0.0;
    m->mode = PARKED;
    for (int n = 0; n < 4; ++n) {
        m->dead[n] = 0;
        m->suspect[n] = m->last_ref[n] = 0.0;
    }
    m->has_est = m->has_frozen = 0;
    for (int j = 0; j < 3; ++j) m->est[j] = m->frozen[j] = 0.0;
    m->land_cmd = 0.0;
    m->settled = 0.0;
    m->fade = 1.0;
}

/* paper eq. 10 */
static void gaps_to_modes(const double g[4], double a, double b, double meas[3]) {
    meas[0] = (g[0] + g[1] + g[2] + g[3]) / 4.0;
    meas[1] = (g[0] - g[1] + g[2] - g[3]) / (4.0 * b);
    meas[2] = (-g[0] - g[1] + g[2] + g[3]) / (4.0 * a);
}

static void allocate(double i_bias, const double out[3], double i[4]) {
    for (int n = 0; n < 4; ++n) i[n] = i_bias + out[0] + SY[n] * out[1] + SX[n] * out[2];
}

static void read_gaps(const double u[], double g[4]) {
    for (int n = 0; n < 4; ++n) g[n] = u[U_GAP[n]];
}

/* the outputs before the first computed sample is visible (declared order) */
static void initial_outputs(const Model *m, const double u[], double y[]) {
    double g[4], meas[3];
    read_gaps(u, g);
    gaps_to_modes(g, m->p[P_a_model], m->p[P_b_model], meas);
    for (int k = 0; k < N_OUTPUTS; ++k) y[k] = 0.0;
    y[Y_z_ref] = y[Y_z_est] = meas[0];
    y[Y_alpha_est] = meas[1];
    y[Y_beta_est] = meas[2];
    y[Y_mode] = (double)PARKED;
}

/* ---------------------------------------------------------------- supervisor */
static int on_skids(const Model *m, const double gaps[4], double tol) {
    double land = m->p[P_gap_land_model];
    for (int n = 0; n < 4; ++n)
        if (!(gaps[n] >= land - tol)) return 0;
    return 1;
}

/* fault detection on the previous references; *found = a coil was found open now */
static int watch_coils(Model *m, const double gaps[4], const double cur[4], int *found,
                       char *why, size_t nw) {
    const double *p = m->p;
    double ts = p[P_Ts], k = p[P_k_model];
    double forces[4], sums[3];
    for (int n = 0; n < 4; ++n) {
        double den = gaps[n] * gaps[n];
        if (den == 0.0) return zero_division(why, nw);
        forces[n] = k * cur[n] * cur[n] / den;
    }
    sums[0] = sums[1] = sums[2] = 0.0; /* sum() starts from (integer) 0 */
    for (int n = 0; n < 4; ++n) sums[0] += forces[n];
    for (int n = 0; n < 4; ++n) sums[1] += m->y[n] * forces[n];
    for (int n = 0; n < 4; ++n) sums[2] += m->x[n] * forces[n];
    if (!any4i(m->dead)) {
        if (!m->has_est) {
            for (int j = 0; j < 3; ++j) m->est[j] = sums[j];
            m->has_est = 1;
        } else {
            double a = m->est_a;
            for (int j = 0; j < 3; ++j) m->est[j] = m->est[j] + a * (sums[j] - m->est[j]);
        }
    }
    *found = 0;
    for (int n = 0; n < 4; ++n) {
        if (m->dead[n]) continue;
        double ref = m->last_ref[n];
        if (ref > p[P_fault_min_ref] && cur[n] < p[P_fault_ratio] * ref) {
            if (m->suspect[n] == 0.0 && !any4d(m->suspect)) {
                /* the estimate from before it started (always set here: the first
                 * watch with no coil dead sets it) */
                m->has_frozen = m->has_est;
                for (int j = 0; j < 3; ++j) m->frozen[j] = m->est[j];
            }
            m->suspect[n] += ts;
            if (m->suspect[n] >= p[P_fault_time] - 1e-12) {
                m->dead[n] = 1;
                *found = 1;
            }
        } else {
            m->suspect[n] = 0.0;
        }
    }
    return 0;
}

static double det3(double a[3][3]) {
    return (a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1])
            - a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0])
            + a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0]));
}

/* _solve3: a 3x3 system by Cramer's rule; 0 if singular */
static int solve3(double a[3][3], const double b[3], double out[3]) {
    double d = det3(a);
    if (fabs(d) < 1e-300) return 0;
    for (int c = 0; c < 3; ++c) {
        double mm[3][3];
        memcpy(mm, a, sizeof mm);
        for (int r = 0; r < 3; ++r) mm[r][c] = b[r];
        out[c] = det3(mm) / d;
    }
    return 1;
}

/* forces of the live magnets that give (sum F, sum y F, sum x F) = targets; 0: none */
static int three_magnet_forces(const Model *m, const double targets[3], double out[4]) {
    int live[4], nl = 0;
    for (int n = 0; n < 4; ++n)
        if (!m->dead[n]) live[nl++] = n;
    if (nl != 3) return 0;
    double rows[3][3], f[3];
    for (int c = 0; c < 3; ++c) {
        rows[0][c] = 1.0;
        rows[1][c] = m->y[live[c]];
        rows[2][c] = m->x[live[c]];
    }
    if (!solve3(rows, targets, f)) return 0;
    for (int n = 0; n < 4; ++n) out[n] = 0.0;
    for (int c = 0; c < 3; ++c) out[live[c]] = f[c];
    return 1;
}

/* `self._frozen or self._est`: NULL for None */
static const double *estimate(const Model *m) {
    return m->has_frozen ? m->frozen : m->has_est ? m->est : NULL;
}

/* hold on three magnets if their statics allow it, else land */
static int after_fault(Model *m) {
    const double *est = estimate(m);
    if (est == NULL || m->mode == LIFTING) return FAULT_LANDING;
    double w = est[0], f[4];
    if (!three_magnet_forces(m, est, f) || w <= 0.0) return FAULT_LANDING;
    double lo = 0.0;
    int first = 1;
    for (int n = 0; n < 4; ++n) {
        if (m->dead[n]) continue;
        lo = first ? f[n] : py_min(lo, f[n]);
        first = 0;
    }
    if (lo <= m->p[P_hold_margin] * w) return FAULT_LANDING;
    m->xi[0] = m->xi[1] = m->xi[2] = 0.0; /* the statics are explicit now */
    return FAULT_HOLD;
}

/* advance the state machine; *z_cmd becomes the heave command to use */
static int supervise(Model *m, const double gaps[4], const double meas[3],
                     const double cur[4], double *z_cmd, int land, char *why, size_t nw) {
    const double *p = m->p;
    double ts = p[P_Ts], land_gap = p[P_gap_land_model];
    int mode = m->mode;
    if (mode == LIFTING || mode == LEVITATING || mode == FAULT_HOLD || mode == LANDING) {
        int found;
        if (watch_coils(m, gaps, cur, &found, why, nw)) return 1;
        if (found) {
            mode = after_fault(m);
            if (mode == FAULT_LANDING) m->fade = 1.0;
        }
    }
    if (mode == PARKED) {
        if (!land && !any4i(m->dead) && *z_cmd < land_gap - p[P_land_margin]) mode = LIFTING;
    } else if ((mode == LIFTING || mode == LEVITATING || mode == FAULT_HOLD) && land) {
        mode = LANDING;
        m->land_cmd = m->pre[0];
        m->settled = 0.0;
        m->fade = 1.0;
    } else if (mode == LIFTING && fabs(meas[0] - *z_cmd) < 0.12e-3) {
        mode = LEVITATING;
    }
    if (mode == LANDING) {
        double target = land_gap + p[P_land_margin];
        m->land_cmd = py_min(target, m->land_cmd + p[P_v_land] * ts);
        if (on_skids(m, gaps, 5e-5))
            m->settled += ts;
        else
            m->settled = 0.0;
        if (m->settled >= 0.05) { /* resting on the skids: the currents ramp off */
            m->fade = py_max(0.0, m->fade - ts / p[P_fault_ramp]);
            if (m->fade == 0.0) mode = PARKED;
        }
    } else if (mode == FAULT_LANDING) {
        m->fade = py_max(0.0, m->fade - ts / p[P_fault_ramp]);
        if (m->fade == 0.0 && on_skids(m, gaps, 0.2e-3)) mode = PARKED;
    }
    m->mode = mode;
    if (mode == LANDING) *z_cmd = m->land_cmd;
    return 0;
}

static void faults_out(const Model *m, double y[]) {
    for (int n = 0; n < 4; ++n) y[Y_FAULT[n]] = (double)m->dead[n];
}

static void park(Model *m, const double meas[3], double y[]) {
    m->pre[0] = meas[0];
    m->pre[1] = 0.0;
    for (int j = 0; j < 3; ++j) {
        m->xf[j] = meas[j];
        m->xi[j] = 0.0;
    }
    m->ef = 0.0;
    for (int n = 0; n < 4; ++n) m->last_ref[n] = 0.0;
    for (int k = 0; k < N_OUTPUTS; ++k) y[k] = 0.0;
    y[Y_z_ref] = y[Y_z_est] = meas[0];
    y[Y_alpha_est] = meas[1];
    y[Y_beta_est] = meas[2];
    y[Y_mode] = (double)PARKED;
    faults_out(m, y);
}

/* references of the live coils for the mode commands, from forces */
static int three_magnet_references(const Model *m, const double gaps[4],
                                   const double out[3], double i_ref[4], char *why,
                                   size_t nw) {
    const double *p = m->p;
    const double *est = estimate(m);
    double fallback[3];
    if (est == NULL || !(est[0] > 0.0)) { /* no usable estimate: the model's weight */
        fallback[0] = p[P_M_model] * p[P_g_model];
        fallback[1] = fallback[2] = 0.0;
        est = fallback;
    }
    double k = p[P_k_model];
    double g0 = 5e-3; /* the force per current at the nominal gap: k_i = 2 F0 / I0 */
    double f0 = est[0] / 4.0;
    double den = g0 * sqrt(f0 / k);
    if (den == 0.0) return zero_division(why, nw);
    double k_i = 2.0 * f0 / den;
    double a = p[P_a_model], b = p[P_b_model];
    double targets[3] = {est[0] + 4.0 * k_i * out[0], est[1] + 4.0 * b * k_i * out[1],
                         est[2] + 4.0 * a * k_i * out[2]};
    double forces[4];
    double i_max = p[P_i_ref_max];
    if (!(m->mode == FAULT_HOLD && three_magnet_forces(m, targets, forces))) {
        double base[4]; /* landing: the live coils as the four-magnet law has them */
        allocate(p[P_I_bias], out, base);
        for (int n = 0; n < 4; ++n) i_ref[n] = m->dead[n] ? 0.0 : clamp(base[n], 0.0, i_max);
        return 0;
    }
    for (int n = 0; n < 4; ++n)
        i_ref[n] = m->dead[n] ? 0.0
                              : clamp(gaps[n] * sqrt(py_max(0.0, forces[n]) / k) * m->droop,
                                      0.0, i_max);
    return 0;
}

/* -------------------------------------------------------------- control law */
/* one sample: read u, update the state, the outputs to show one period later */
static int compute(Model *m, const double u[], double y[], char *why, size_t nw) {
    const double *p = m->p;
    double gaps[4], meas[3];
    read_gaps(u, gaps);
    gaps_to_modes(gaps, p[P_a_model], p[P_b_model], meas);
    double z_cmd = u[U_z_cmd], alpha_cmd = u[U_alpha_cmd], beta_cmd = u[U_beta_cmd];
    if (!m->started) {
        m->pre[0] = meas[0];
        m->pre[1] = 0.0;
        for (int j = 0; j < 3; ++j) m->xf[j] = meas[j];
        m->started = 1;
    }
    if (m->supervised) {
        double cur[4];
        for (int n = 0; n < 4; ++n) cur[n] = u[U_CUR[n]];
        if (supervise(m, gaps, meas, cur, &z_cmd, u[U_land] >= 0.5, why, nw)) return 1;
        if (m->mode == PARKED) {
            park(m, meas, y);
            return 0;
        }
    }
    /* prefilter: output at this sample, then advance with the held command */
    double z_ref = m->pre[0];
    double f11 = m->phi[0][0], f12 = m->phi[0][1], f21 = m->phi[1][0], f22 = m->phi[1][1];
    double d1 = m->pre[0] - z_cmd, d2 = m->pre[1];
    double w = p[P_w_ref];
    double zdd_ref = -w * (w * d1 + 2.0 * d2); /* z_ref'' at this sample */
    m->pre[0] = z_cmd + f11 * d1 + f12 * d2;
    m->pre[1] = f21 * d1 + f22 * d2;
    double refs[3] = {z_ref, alpha_cmd, beta_cmd}, out[3];
    for (int j = 0; j < 3; ++j) {
        const Loop *L = &m->loops[j];
        double kp = L->kp, lim = L->lim;
        double ym = meas[j];
        double e = ym - refs[j], d;
        if (j == 0 && m->two_dof) { /* D on the error */
            d = L->kd_tf * (e - m->ef);
            m->ef = L->a_f * m->ef + (1.0 - L->a_f) * e;
        } else {
            d = L->kd_tf * (ym - m->xf[j]);
            m->xf[j] = L->a_f * m->xf[j] + (1.0 - L->a_f) * ym;
        }
        double xi = m->xi[j] + L->ki_ts * e;
        double v = kp * e + xi + d;
        /* anti-windup: integrate only up to the limit, never further into it */
        if (v > lim && e > 0.0) {
            xi = py_max(m->xi[j], lim - kp * e - d);
            v = kp * e + xi + d;
        } else if (v < -lim && e < 0.0) {
            xi = py_min(m->xi[j], -lim - kp * e - d);
            v = kp * e + xi + d;
        }
        m->xi[j] = xi;
        out[j] = clamp(v, -lim, lim);
    }
    double i_max = p[P_i_ref_max], i_ref[4];
    if (m->supervised && any4i(m->dead)) {
        if (three_magnet_references(m, gaps, out, i_ref, why, nw)) return 1;
    } else {
        double bias;
        if (m->two_dof) {
            double i_ff = z_ref * sqrt(py_max(0.0, p[P_M_model] * (p[P_g_model] - zdd_ref))
                                       / (4.0 * p[P_k_model]));
            if (on_skids(m, gaps, 1e-4)) /* lift-off needs more than holding */
                i_ff = py_max(i_ff, (1.0 + p[P_liftoff_margin]) * meas[0] * m->i_hold_per_gap);
            bias = i_ff * m->droop;
        } else {
            bias = p[P_I_bias];
        }
        allocate(bias, out, i_ref);
        for (int n = 0; n < 4; ++n) i_ref[n] = clamp(i_ref[n], 0.0, i_max);
    }
    if (m->supervised && (m->mode == LANDING || m->mode == FAULT_LANDING) && m->fade < 1.0)
        for (int n = 0; n < 4; ++n) i_ref[n] = i_ref[n] * m->fade;
    for (int n = 0; n < 4; ++n) {
        m->last_ref[n] = i_ref[n];
        y[Y_IREF[n]] = i_ref[n];
    }
    y[Y_z_ref] = z_ref;
    y[Y_z_est] = meas[0];
    y[Y_alpha_est] = meas[1];
    y[Y_beta_est] = meas[2];
    y[Y_i_z] = out[0];
    y[Y_i_alpha] = out[1];
    y[Y_i_beta] = out[2];
    y[Y_mode] = (double)m->mode;
    faults_out(m, y);
    y[Y_steps] = 0.0;
    return 0;
}

/* ------------------------------------------------------------------ protocol */
/* SampledBlock.reset(): k, y from initial_outputs(), the queue; then reset_state() */
static void reset(Model *m, const double u[]) {
    sampled_reset(&m->s);
    initial_outputs(m, u, m->s.y);
    reset_state(m);
}

int model_init(Model *m, const double p[], const double u[], char *why, size_t n) {
    (void)why;
    (void)n;
    memset(m, 0, sizeof *m);
    for (int j = 0; j < N_PARAMETERS; ++j) m->p[j] = p[j];
    configure(m);
    reset(m, u);
    return 0;
}

int model_restart(Model *m, const double u[], double t0, char *why, size_t n) {
    reset(m, u);
    return sampled_start(&m->s, m->p[P_Ts], t0, why, n);
}

int model_outputs(Model *m, const double u[], double y[], char *why, size_t n) {
    (void)u;
    (void)why;
    (void)n;
    sampled_outputs(&m->s, y);
    return 0;
}

int model_step(Model *m, const double u[], double t, double dt, char *why, size_t n) {
    Model before;
    return sampled_step(m, &before, &m->s, m->p[P_Ts], u, t, dt, compute, why, n);
}

/* set_parameter(): the new value (checked by the layer), then configure() again */
int model_set_parameter(Model *m, int p_index, double value, char *why, size_t n) {
    if (p_index < 0 || p_index >= N_PARAMETERS)
        return sampled_fail(why, n, "%s: no parameter number %d", MODEL_NAME, p_index);
    m->p[p_index] = value;
    configure(m);
    return 0;
}
