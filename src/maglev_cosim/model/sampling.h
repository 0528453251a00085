/*
 * sampling.h - the C mirror of SampledBlock (sampling.py): the sampling rule shared by the
 * sampled native twins (current_loop.c, controller.c), bit for bit.
 *
 * A block with sample period Ts samples its inputs at t_k = k Ts; the outputs computed
 * from them become visible at t_{k+1}.  A step (t, dt) processes every sample instant in
 * [t, t + dt) with the inputs held, then shows the output of the latest sample k with
 * (k + 1) Ts <= t + dt (instants within SAMPLED_EPS of a period count as equal).
 *
 * ---------------------------------------------------------------------------- API ----
 * Include after model.h (it needs MODEL_NAME, N_INPUTS, N_OUTPUTS, MODEL_VARIABLES and
 * MODEL_SIZE).  The model embeds one SampledState in its struct Model (plain values, no
 * pointers: the whole Model stays POD and is copied bytewise as FMU state and rollback):
 *
 *     struct Model { SampledState s; double p[N_PARAMETERS]; ...own dynamic state... };
 *     const size_t MODEL_SIZE = sizeof(Model);
 *
 * and supplies one sample as a SampledCompute function:
 *
 *     static int compute(Model *m, const double u[], double y[], char *why, size_t n);
 *
 * (Python's compute(): read u[], update the model's own state, write the outputs of
 * `computes` into their declared slots y[Y_<name>]; y[] arrives all 0.0, as _place
 * makes it, and slots not written stay 0.0.  Return 0, or non-zero with the reason in
 * why; a failed sample is rolled back with the rest of the step.)
 *
 *   sampled_reset(&m->s)          Python reset()'s part: k = 0, no pending samples,
 *                                 s.y all 0.0.  Then the model writes its
 *                                 initial_outputs() into m->s.y[Y_...] and resets its own
 *                                 state (reset_state()).
 *   sampled_start(&m->s, Ts, t0, why, n)
 *                                 start(t0): the first sample is the first k Ts >= t0.
 *   sampled_step(m, &before, &m->s, Ts, u, t, dt, compute, why, n)
 *                                 step(t, dt): the checks (step size, inputs, MAX_SAMPLES),
 *                                 the samples, the outputs' finiteness; on any failure the
 *                                 whole Model is restored from `before` (a Model the
 *                                 caller provides, e.g. a local: `Model before;`), so a
 *                                 failed step changes nothing.  `s` must lie inside *m.
 *   sampled_outputs(&m->s, y)     outputs(): y[] = the visible outputs (the caller may
 *                                 then override direct-feedthrough slots).
 *
 * Typical model_step:
 *
 *     int model_step(Model *m, const double u[], double t, double dt, char *why, size_t n)
 *     {
 *         Model before;
 *         return sampled_step(m, &before, &m->s, m->p[P_Ts], u, t, dt, compute, why, n);
 *     }
 *
 * compute must not touch m->s (the rule's own state).  Error texts are SampledBlock's
 * (numbers via py_repr).  Deliberate differences: (1) Python's sample index is an
 * unbounded int; here it is an int64_t compared as a double, exact below 2**53 samples
 * (4.5e11 s at Ts = 50 us), and sampled_start refuses a start time beyond that (for a
 * non-finite t0 / Ts Python raises OverflowError/ValueError: an internal error there,
 * another text here).  (2) A compute that fails rolls the whole step back here; Python
 * rolls back only on a non-finite output (a raising compute() keeps the samples before
 * it).  The FMU refuses to step after either, so only the FMU state could tell.
 *
 * ------------------------------------------------------------------ the pending queue --
 * Python appends every computed sample to a list and, after the step, pops its front
 * while (j + 1) <= t_end + EPS.  Here the same pops are done right after each append.
 * That gives the same result: within one step t_end is fixed and the queue's sample
 * indices increase, so the entries the final pass pops are a prefix, and popping each
 * as soon as it is appended pops that same prefix in the same order (y ends as the
 * same last popped entry).  Bound: write a = fl(t_end + EPS) >= t_end >= b =
 * fl(t_end - EPS).  A sample j is computed only when j < b, and stays after the pops
 * only when j + 1 > a.  Suppose the queue holds at most one entry when the step begins
 * (true after reset, which empties it).  After a pop pass, what stays is a suffix whose
 * every entry has j + 1 > a; if two stayed, the later one (larger index j2) was
 * appended in this step (at most one entry is older), so j2 < b <= a < j1 + 1, i.e.
 * j2 <= j1: impossible.  So at most one entry stays after each pass, and at most two
 * are held right after an append: SAMPLED_QUEUE = 2.  The code still refuses (and
 * rolls back) should the bound ever be exceeded, e.g. by a corrupt FMU state.
 */
#ifndef MAGLEV_SAMPLING_H
#define MAGLEV_SAMPLING_H

#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "model.h"

#define SAMPLED_EPS 1e-6           /* _EPS: instants closer than this fraction of Ts agree */
#define SAMPLED_MAX_SAMPLES 50000  /* MAX_SAMPLES per step */
#define SAMPLED_QUEUE 2            /* pending samples held at once (see the bound above) */
#define SAMPLED_K_LIMIT 9007199254740992.0 /* 2**53: sample indices exact as doubles */

typedef struct {
    int64_t k;                                /* index of the next sample */
    int64_t n_pending;                        /* entries in pending_k/pending_y */
    int64_t pending_k[SAMPLED_QUEUE];         /* sample index of each pending output */
    double pending_y[SAMPLED_QUEUE][N_OUTPUTS]; /* oldest first */
    double y[N_OUTPUTS];                      /* the visible outputs (declared order) */
} SampledState;

typedef int (*SampledCompute)(Model *m, const double u[], double y[], char *why, size_t n);

/* printf into why[0..n) (always terminated); returns 1 so that callers can `return` it */
static inline int sampled_fail(char *why, size_t n, const char *fmt, ...) {
    if (why != NULL && n > 0) {
        va_list ap;
        va_start(ap, fmt);
        vsnprintf(why, n, fmt, ap);
        va_end(ap);
    }
    return 1;
}

/* The declared name of input (CAUSALITY_INPUT) or output `index`. */
static inline const char *sampled_name(int causality, int index) {
#define SAMPLED_X_(vr, name, caus, idx, type, var, start, hmin, min, mine, hmax, max, unit) \
    {name, caus, idx},
    static const struct { const char *name; int causality, index; } vars[] = {
        MODEL_VARIABLES(SAMPLED_X_)};
#undef SAMPLED_X_
    for (size_t j = 0; j < sizeof vars / sizeof vars[0]; ++j)
        if (vars[j].causality == causality && vars[j].index == index) return vars[j].name;
    return "?";
}

static inline void sampled_reset(SampledState *s) {
    s->k = 0;
    s->n_pending = 0;
    memset(s->pending_k, 0, sizeof s->pending_k);
    for (int j = 0; j < SAMPLED_QUEUE; ++j)
        for (int o = 0; o < N_OUTPUTS; ++o) s->pending_y[j][o] = 0.0;
    for (int o = 0; o < N_OUTPUTS; ++o) s->y[o] = 0.0;
}

/* self.k = max(0, math.ceil(t0 / Ts - _EPS)) */
static inline int sampled_start(SampledState *s, double ts, double t0, char *why,
                                size_t n) {
    char a[32], b[32];
    double c = ceil(t0 / ts - SAMPLED_EPS);
    if (!isfinite(c))
        return sampled_fail(why, n, "%s: start time %s s has no sample index for Ts = %s s",
                            MODEL_NAME, py_repr(t0, a), py_repr(ts, b));
    if (c >= SAMPLED_K_LIMIT)
        return sampled_fail(why, n, "%s: start time %s s lies beyond 2**53 samples of "
                            "Ts = %s s", MODEL_NAME, py_repr(t0, a), py_repr(ts, b));
    s->k = c > 0.0 ? (int64_t)c : 0;
    return 0;
}

static inline void sampled_outputs(const SampledState *s, double y[]) {
    for (int o = 0; o < N_OUTPUTS; ++o) y[o] = s->y[o];
}

/* "{'a': 1.0, 'b': 2.0}": Python's repr of dict(zip(input names, u)) */
static inline void sampled_inputs_repr(const double u[], char *out, size_t n) {
    size_t len = 0;
    char num[32];
    if (n == 0) return;
    out[0] = '\0';
#define SAMPLED_APPEND_(...) do { \
        if (len < n) { int w_ = snprintf(out + len, n - len, __VA_ARGS__); \
                       if (w_ > 0) len += (size_t)w_; } } while (0)
    SAMPLED_APPEND_("{");
    for (int i = 0; i < N_INPUTS; ++i)
        SAMPLED_APPEND_("%s'%s': %s", i ? ", " : "", sampled_name(CAUSALITY_INPUT, i),
                        py_repr(u[i], num));
    SAMPLED_APPEND_("}");
#undef SAMPLED_APPEND_
}

/* Pop the front while (j + 1) <= t_end + EPS; the last popped becomes visible. */
static inline void sampled_pop(SampledState *s, double t_end) {
    while (s->n_pending > 0 && (double)(s->pending_k[0] + 1) <= t_end + SAMPLED_EPS) {
        memcpy(s->y, s->pending_y[0], sizeof s->y);
        for (int64_t j = 1; j < s->n_pending; ++j) {
            s->pending_k[j - 1] = s->pending_k[j];
            memcpy(s->pending_y[j - 1], s->pending_y[j], sizeof s->y);
        }
        s->n_pending--;
    }
}

static inline int sampled_step(Model *m, Model *before, SampledState *s, double ts,
                               const double u[], double t, double dt,
                               SampledCompute compute, char *why, size_t n) {
    char a[32], b[32];
    if (!(dt > 0.0) || !isfinite(dt))
        return sampled_fail(why, n, "%s: step size %s s must be positive and finite",
                            MODEL_NAME, py_repr(dt, a));
    for (int i = 0; i < N_INPUTS; ++i)  /* (Python: first non-finite one, in order) */
        if (!isfinite(u[i]))
            return sampled_fail(why, n, "%s: input %s = %s is not finite", MODEL_NAME,
                                sampled_name(CAUSALITY_INPUT, i), py_repr(u[i], a));
    const double t_end = (t + dt) / ts;
    if (t_end - (double)s->k > SAMPLED_MAX_SAMPLES)
        return sampled_fail(why, n, "%s: step size %s s holds more than %d samples of "
                            "Ts = %s s", MODEL_NAME, py_repr(dt, a), SAMPLED_MAX_SAMPLES,
                            py_repr(ts, b));
    if (s->n_pending < 0 || s->n_pending > SAMPLED_QUEUE - 1)  /* 1 at most between steps */
        return sampled_fail(why, n, "%s: internal error: %lld pending samples between "
                            "steps", MODEL_NAME, (long long)s->n_pending);
    int saved = 0;
    while ((double)s->k < t_end - SAMPLED_EPS) {
        if (!saved) {
            memcpy(before, m, MODEL_SIZE);
            saved = 1;
        }
        double y[N_OUTPUTS];
        for (int o = 0; o < N_OUTPUTS; ++o) y[o] = 0.0;
        if (compute(m, u, y, why, n) != 0) {
            memcpy(m, before, MODEL_SIZE);
            return 1;
        }
        for (int o = 0; o < N_OUTPUTS; ++o) {
            if (!isfinite(y[o])) {
                char inputs[4096];
                memcpy(m, before, MODEL_SIZE);  /* a failed step changes nothing */
                sampled_inputs_repr(u, inputs, sizeof inputs);
                return sampled_fail(why, n, "%s: output %s = %s is not finite at sample "
                                    "%lld (inputs %s)", MODEL_NAME,
                                    sampled_name(CAUSALITY_OUTPUT, o), py_repr(y[o], a),
                                    (long long)s->k, inputs);
            }
        }
        if (s->n_pending >= SAMPLED_QUEUE) {
            memcpy(m, before, MODEL_SIZE);
            return sampled_fail(why, n, "%s: internal error: more than %d pending samples",
                                MODEL_NAME, SAMPLED_QUEUE);
        }
        s->pending_k[s->n_pending] = s->k;
        memcpy(s->pending_y[s->n_pending], y, sizeof y);
        s->n_pending++;
        s->k++;
        sampled_pop(s, t_end);  /* the final pass's pops, done at once (see above) */
    }
    sampled_pop(s, t_end);  /* (a step without samples may show the one from before) */
    return 0;
}

#endif /* MAGLEV_SAMPLING_H */
