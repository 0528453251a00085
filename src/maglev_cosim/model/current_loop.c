/*
 * current_loop.c - the native twin of current_loop.py (CurrentLoop), bit for bit: per coil
 * and sample v = clamp(Kp (clamp(i_ref, 0, I_max) - i), -V_max, V_max), sampled by
 * sampling.h like SampledBlock.
 */
#include "model.h"
#include "sampling.h"

struct Model {
    SampledState s;
    double p[N_PARAMETERS]; /* self.p: Ts fixed; Kp, V_max, I_max tunable */
};

const size_t MODEL_SIZE = sizeof(Model);

/* sampling.py's clamp: lo if x < lo else hi if x > hi else x (NaN passes through) */
static double clamp(double x, double lo, double hi) {
    return x < lo ? lo : x > hi ? hi : x;
}

static int compute(Model *m, const double u[], double y[], char *why, size_t n) {
    const double kp = m->p[P_Kp], v_max = m->p[P_V_max], i_max = m->p[P_I_max];
    static const int ir[4] = {U_i_ref_1, U_i_ref_2, U_i_ref_3, U_i_ref_4};
    static const int ii[4] = {U_i_1, U_i_2, U_i_3, U_i_4};
    static const int yv[4] = {Y_v_1, Y_v_2, Y_v_3, Y_v_4};
    (void)why;
    (void)n;
    for (int c = 0; c < 4; ++c)
        y[yv[c]] = clamp(kp * (clamp(u[ir[c]], 0.0, i_max) - u[ii[c]]), -v_max, v_max);
    return 0;
}

static void reset(Model *m) {
    sampled_reset(&m->s); /* initial_outputs: v = 0.0 */
}

int model_init(Model *m, const double p[], const double u[], char *why, size_t n) {
    (void)u;
    (void)why;
    (void)n;
    memset(m, 0, sizeof *m);
    for (int j = 0; j < N_PARAMETERS; ++j) m->p[j] = p[j];
    reset(m);
    return 0;
}

int model_restart(Model *m, const double u[], double t0, char *why, size_t n) {
    (void)u;
    reset(m);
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

int model_set_parameter(Model *m, int p_index, double value, char *why, size_t n) {
    if (p_index < 0 || p_index >= N_PARAMETERS)
        return sampled_fail(why, n, "%s: no parameter number %d", MODEL_NAME, p_index);
    m->p[p_index] = value; /* configure() derives nothing here */
    return 0;
}
