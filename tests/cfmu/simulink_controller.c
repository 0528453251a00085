/*
 * PidSimulink: the paper's decoupled PID position controller, as a controller built with
 * FMI Kit for Simulink (grtfmi target) would present it; see build_swap.py for the
 * conventions copied.  The law is exactly that of the Python Controller
 * (src/maglev_cosim/model/controller.py) with structure = 0 and supervisor = 0, written
 * with the same operations in the same order so that both give the same doubles:
 *
 * 1. modes from the four gaps by eq. 10:
 *    z = (g0+g1+g2+g3)/4, alpha = (g0-g1+g2-g3)/(4b), beta = (-g0-g1+g2+g3)/(4a);
 * 2. the gap command through the critically damped prefilter w^2/(s + w)^2, discretised
 *    exactly for a command held over the sample, started at the measured heave gap at
 *    the first sample; its output at this sample is the heave reference;
 * 3. per mode a PID on e = measured - reference: P and I on e, the integrator by
 *    backward Euler (Ki Ts z/(z - 1)), D on the measurement through a first-order filter
 *    Tf discretised exactly (Kd/Tf (z - 1)/(z - exp(-Ts/Tf))), output limited to
 *    +/-i_<mode>_max with clamping anti-windup (while limited and the error drives it
 *    further, the integrator grows only up to what the limit leaves, never beyond);
 * 4. eq. 11: i_ref[n] = I_bias + i_z + sgn(y_n) i_alpha + sgn(x_n) i_beta, each limited
 *    to [0, i_ref_max].
 *
 * One sample per fmi2DoStep at the fixed step Ts = FIXED_STEP; the references computed
 * from the inputs at t are visible at t + Ts (zero before the first step).
 */

#include <math.h>
#include <stdio.h>

#include "swap_model.h"

#define TS FIXED_STEP

/* sgn(y_n), sgn(x_n) of the magnets at (-a, +b), (-a, -b), (+a, +b), (+a, -b) */
static const double SY[4] = {1.0, -1.0, 1.0, -1.0};
static const double SX[4] = {-1.0, -1.0, 1.0, 1.0};

static const int GAP[4] = {V_gap_0, V_gap_1, V_gap_2, V_gap_3};
static const int I_REF[4] = {V_i_ref_0, V_i_ref_1, V_i_ref_2, V_i_ref_3};
static const char *const MODE[3] = {"z", "alpha", "beta"};
static const int KP[3] = {V_Kp_z, V_Kp_alpha, V_Kp_beta};
static const int KI[3] = {V_Ki_z, V_Ki_alpha, V_Ki_beta};
static const int KD[3] = {V_Kd_z, V_Kd_alpha, V_Kd_beta};
static const int TF[3] = {V_Tf_z, V_Tf_alpha, V_Tf_beta};
static const int LIM[3] = {V_i_z_max, V_i_alpha_max, V_i_beta_max};

typedef struct {
    /* derived constants (model_configure) */
    double phi[2][2]; /* prefilter transition matrix over one sample */
    double kp[3], ki_ts[3], kd_tf[3], a_f[3], lim[3];
    /* dynamic state */
    int started;
    double pre[2]; /* prefilter state (z_ref, z_ref') */
    double xi[3];  /* integrators [A] */
    double xf[3];  /* derivative filter states (filtered measurement) */
} Pid;

const size_t MODEL_STATE_SIZE = sizeof(Pid);

static double clamp(double x, double lo, double hi) { return x < lo ? lo : x > hi ? hi : x; }

int model_configure(void *state, const double x[], char *why, size_t n) {
    Pid *s = (Pid *)state;
    const double ts = TS, w = x[V_w_ref];
    double e;
    int j;

    (void)why; /* the parameters' bounds are checked when they are set */
    (void)n;
    e = exp(-w * ts);
    /* exact transition matrix of x1' = x2, x2' = w^2 (r - x1) - 2 w x2 */
    s->phi[0][0] = e * (1.0 + w * ts);
    s->phi[0][1] = e * ts;
    s->phi[1][0] = -e * w * w * ts;
    s->phi[1][1] = e * (1.0 - w * ts);
    for (j = 0; j < 3; j++) {
        const double tf = x[TF[j]];
        s->kp[j] = x[KP[j]];
        s->ki_ts[j] = x[KI[j]] * ts;
        s->kd_tf[j] = x[KD[j]] / tf;
        s->a_f[j] = exp(-ts / tf);
        s->lim[j] = x[LIM[j]];
    }
    return 0;
}

void model_reset(void *state) {
    Pid *s = (Pid *)state;
    int j;
    s->started = 0;
    s->pre[0] = s->pre[1] = 0.0;
    for (j = 0; j < 3; j++) s->xi[j] = s->xf[j] = 0.0;
}

int model_step(void *state, double x[], char *why, size_t n) {
    Pid next = *(Pid *)state; /* committed only if the outputs are finite */
    const double a = x[V_a_model], b = x[V_b_model];
    const double g0 = x[GAP[0]], g1 = x[GAP[1]], g2 = x[GAP[2]], g3 = x[GAP[3]];
    const double z_cmd = x[V_z_cmd];
    double meas[3], refs[3], out[3], i_ref[4], d1, d2;
    int j, k;

    /* 1. eq. 10 */
    meas[0] = (g0 + g1 + g2 + g3) / 4.0;
    meas[1] = (g0 - g1 + g2 - g3) / (4.0 * b);
    meas[2] = (-g0 - g1 + g2 + g3) / (4.0 * a);
    if (!next.started) {
        next.pre[0] = meas[0];
        next.pre[1] = 0.0;
        for (j = 0; j < 3; j++) next.xf[j] = meas[j];
        next.started = 1;
    }

    /* 2. prefilter: its output at this sample, then advance with the held command */
    refs[0] = next.pre[0];
    refs[1] = x[V_alpha_cmd];
    refs[2] = x[V_beta_cmd];
    d1 = next.pre[0] - z_cmd;
    d2 = next.pre[1];
    next.pre[0] = z_cmd + next.phi[0][0] * d1 + next.phi[0][1] * d2;
    next.pre[1] = next.phi[1][0] * d1 + next.phi[1][1] * d2;

    /* 3. the three loops */
    for (j = 0; j < 3; j++) {
        const double kp = next.kp[j], lim = next.lim[j], a_f = next.a_f[j];
        const double y = meas[j], e = y - refs[j];
        const double d = next.kd_tf[j] * (y - next.xf[j]);
        double xi, v, cand;

        next.xf[j] = a_f * next.xf[j] + (1.0 - a_f) * y;
        xi = next.xi[j] + next.ki_ts[j] * e;
        v = kp * e + xi + d;
        /* anti-windup: integrate only up to the limit, never further into it */
        if (v > lim && e > 0.0) {
            cand = lim - kp * e - d;
            xi = cand > next.xi[j] ? cand : next.xi[j];
            v = kp * e + xi + d;
        } else if (v < -lim && e < 0.0) {
            cand = -lim - kp * e - d;
            xi = cand < next.xi[j] ? cand : next.xi[j];
            v = kp * e + xi + d;
        }
        next.xi[j] = xi;
        out[j] = clamp(v, -lim, lim);
        if (!isfinite(out[j]) || !isfinite(xi) || !isfinite(next.xf[j])) {
            snprintf(why, n, "the %s loop is not finite (i_%s = %g, integrator %g; inputs "
                     "gap = [%g, %g, %g, %g])", MODE[j], MODE[j], out[j], xi, g0, g1, g2, g3);
            return 1;
        }
    }

    /* 4. eq. 11 with the bias current, limited to [0, i_ref_max] */
    for (k = 0; k < 4; k++) {
        i_ref[k] = clamp(x[V_I_bias] + out[0] + SY[k] * out[1] + SX[k] * out[2], 0.0,
                         x[V_i_ref_max]);
    }
    if (!isfinite(next.pre[0]) || !isfinite(next.pre[1])) {
        snprintf(why, n, "the prefilter is not finite (z_cmd = %g)", z_cmd);
        return 1;
    }

    *(Pid *)state = next;
    for (k = 0; k < 4; k++) x[I_REF[k]] = i_ref[k];
    return 0;
}
