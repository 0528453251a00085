/*
 * plain_loop.c - the three blocks' C models (the .c files in src/maglev_cosim/model/)
 * in a closed loop with no FMI in between: the physical limit of the native twins.  bench_native.py
 * compiles each model into its own shared library (the models share symbol names),
 * hands their functions and the wiring to plain_run(), and times it.
 *
 * The schedule is the master's default transfer rule: at tick n every block due takes
 * its sources' outputs of their last finished step, then steps.
 */
#include <stddef.h>
#include <stdint.h>

typedef int (*InitFn)(void *, const double *, const double *, char *, size_t);
typedef int (*RestartFn)(void *, const double *, double, char *, size_t);
typedef int (*OutputsFn)(void *, const double *, double *, char *, size_t);
typedef int (*StepFn)(void *, const double *, double, double, char *, size_t);

typedef struct {
    void *model; /* MODEL_SIZE bytes */
    InitFn init;
    RestartFn restart;
    OutputsFn outputs;
    StepFn step;
    double *p, *u, *y; /* parameters, inputs, outputs */
    int64_t ticks;
} Block;

typedef struct {
    int32_t dst, k, src, j; /* dst.u[k] = src.y[j] */
} Wire;

/* Run n_ticks base steps of `base` seconds from t0; returns 0 or the failing block + 1. */
int plain_run(Block *b, int64_t n_blocks, const Wire *w, int64_t n_wires, double t0,
              double base, int64_t n_ticks, char *why, size_t n) {
    for (int64_t i = 0; i < n_blocks; ++i)
        if (b[i].init(b[i].model, b[i].p, b[i].u, why, n)) return (int)i + 1;
    for (int64_t pass = 0; pass < n_blocks; ++pass) { /* initial values, as the master */
        for (int64_t i = 0; i < n_blocks; ++i) {
            if (b[i].restart(b[i].model, b[i].u, t0, why, n)) return (int)i + 1;
            if (b[i].outputs(b[i].model, b[i].u, b[i].y, why, n)) return (int)i + 1;
        }
        for (int64_t c = 0; c < n_wires; ++c) b[w[c].dst].u[w[c].k] = b[w[c].src].y[w[c].j];
    }
    for (int64_t i = 0; i < n_blocks; ++i)
        if (b[i].restart(b[i].model, b[i].u, t0, why, n)) return (int)i + 1;
    char due[16];
    if (n_blocks > 16) return -1;
    for (int64_t tick = 0; tick < n_ticks; ++tick) {
        double t = t0 + (double)tick * base;
        int64_t left = n_ticks - tick;
        for (int64_t i = 0; i < n_blocks; ++i) due[i] = tick % b[i].ticks == 0;
        for (int64_t i = 0; i < n_blocks; ++i)
            if (due[i] && b[i].outputs(b[i].model, b[i].u, b[i].y, why, n)) return (int)i + 1;
        for (int64_t c = 0; c < n_wires; ++c)
            if (due[w[c].dst]) b[w[c].dst].u[w[c].k] = b[w[c].src].y[w[c].j];
        for (int64_t i = 0; i < n_blocks; ++i) {
            if (!due[i]) continue;
            int64_t m = b[i].ticks <= left ? b[i].ticks : left;
            if (b[i].step(b[i].model, b[i].u, t, (double)m * base, why, n)) return (int)i + 1;
        }
    }
    for (int64_t i = 0; i < n_blocks; ++i)
        if (b[i].outputs(b[i].model, b[i].u, b[i].y, why, n)) return (int)i + 1;
    return 0;
}
