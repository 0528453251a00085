/*
 * loop.c - the master's stepping loop in C (maglev_cosim.cosim.compiled).
 *
 * It runs the plan that master.py prepares (components, their ticks, value references,
 * buffers, wires, record columns, transfer rule) and calls the FMUs' own fmi2 functions
 * through their pointers; Python keeps setup, validation, events and signals (a
 * callback), progress, Ctrl-C and teardown.  It is a transcription of `_run_default`
 * and `_run_ecos` in master.py, statement for statement, so that the two loops give the
 * same calls with the same arguments in the same order, and the same record, bit for
 * bit; master.py's loops stay the reference and the fallback.
 *
 * loop_run() returns to Python at `max_tick`, when the record chunk is full, when a callback asks it to, or at the first FMI status above
 * fmi2Warning (the plan then names the port, the call and the status).  All the loop's
 * state between calls is `plan->tick` and `plan->done`.
 */
#define _POSIX_C_SOURCE 199309L
#include <stddef.h>
#include <stdint.h>
#include <time.h>

typedef int (*DoStepFn)(void *, double, double, int);
typedef int (*GetRealFn)(void *, const unsigned *, size_t, double *);
typedef int (*SetRealFn)(void *, const unsigned *, size_t, const double *);
typedef int (*GetIntFn)(void *, const unsigned *, size_t, int *);
/* (port, tick, t) -> 0 to go on, non-zero to return to Python at once */
typedef int (*DriveFn)(int, int64_t, double);

#define MAX_PORTS 4096 /* components in one system */

enum { CALL_DO_STEP = 0, CALL_GET_REAL = 1, CALL_SET_REAL = 2, CALL_GET_INT = 3 };
enum { MODE_DEFAULT = 0, MODE_LIBCOSIM = 1, MODE_ECOS = 2 };
enum { SRC_CO = 0, SRC_RR = 1, SRC_RI = 2, SRC_RN = 3 };
/* why loop_run returned */
enum { RET_DONE = 0, RET_CHUNK = 1, RET_ERROR = 2, RET_CALLBACK = 3 };

typedef struct {
    int32_t k, src, j, mapped; /* input slot, source port, source slot, a * x + b? */
    double a, b;
} Wire;

typedef struct {
    void *c;
    DoStepFn do_step;
    GetRealFn get_real;
    SetRealFn set_real;
    GetIntFn get_int;
    int64_t ticks;
    int64_t n_co, n_ri, n_rr, n_rn, n_wires;
    const unsigned *co_vr, *ri_vr, *rr_vr, *rn_vr;
    double *co_val, *ri_val, *rr_val;
    int *rn_val;
    const Wire *wires;
    int32_t has_drive, pad;
    int64_t steps, calls;
    /* with timing: calls and nanoseconds inside each fmi2 function (CALL_* order) */
    int64_t n_in[4], ns_in[4];
} Port;

typedef struct {
    int32_t src, port, k, pad; /* SRC_*, port, slot */
} Column;

typedef struct {
    int64_t n_ports, n_cols;
    Port *ports;
    const Column *cols;
    double t0, base;
    int64_t n_ticks, every;
    int32_t mode, timing;
    DriveFn drive;
    /* state */
    int64_t tick;
    int32_t done, pad;
    /* the failed call */
    int32_t err_port, err_call, err_status, pad2;
    double err_t;
} Plan;

static int64_t now_ns(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (int64_t)ts.tv_sec * 1000000000 + ts.tv_nsec;
}

#define TIMED(plan, p, call, expr)                                                        \
    ((plan)->timing ? timed_begin(&t_begin) : 0, st = (expr),                             \
     (plan)->timing ? timed_end(p, call, t_begin) : 0, st)

static int timed_begin(int64_t *t) {
    *t = now_ns();
    return 0;
}

static int timed_end(Port *p, int call, int64_t t) {
    p->ns_in[call] += now_ns() - t;
    p->n_in[call] += 1;
    return 0;
}

static int fail(Plan *plan, int64_t port, int call, int status, double t) {
    plan->err_port = (int32_t)port;
    plan->err_call = call;
    plan->err_status = status;
    plan->err_t = t;
    return RET_ERROR;
}

static int fetch(Plan *plan, int64_t i) {
    Port *p = &plan->ports[i];
    int st;
    int64_t t_begin = 0;
    if (p->n_co) {
        p->calls += 1;
        st = TIMED(plan, p, CALL_GET_REAL,
                   p->get_real(p->c, p->co_vr, (size_t)p->n_co, p->co_val));
        if (st > 1) return fail(plan, i, CALL_GET_REAL, st, 0.0);
    }
    return 0;
}

static int fetch_recorded(Plan *plan, int64_t i) {
    Port *p = &plan->ports[i];
    int st;
    int64_t t_begin = 0;
    if (p->n_rr) {
        p->calls += 1;
        st = TIMED(plan, p, CALL_GET_REAL,
                   p->get_real(p->c, p->rr_vr, (size_t)p->n_rr, p->rr_val));
        if (st > 1) return fail(plan, i, CALL_GET_REAL, st, 0.0);
    }
    if (p->n_rn) {
        p->calls += 1;
        st = TIMED(plan, p, CALL_GET_INT,
                   p->get_int(p->c, p->rn_vr, (size_t)p->n_rn, p->rn_val));
        if (st > 1) return fail(plan, i, CALL_GET_INT, st, 0.0);
    }
    return 0;
}

/* finishing < 0: from every source; else only from sources finishing a step then */
static int push(Plan *plan, int64_t i, int64_t finishing) {
    Port *p = &plan->ports[i];
    int st;
    int64_t t_begin = 0;
    if (!p->n_ri) return 0;
    double *val = p->ri_val;
    for (int64_t w = 0; w < p->n_wires; ++w) {
        const Wire *x = &p->wires[w];
        const Port *src = &plan->ports[x->src];
        if (finishing >= 0 && finishing % src->ticks != 0) continue;
        double v = src->co_val[x->j];
        val[x->k] = x->mapped ? x->a * v + x->b : v;
    }
    p->calls += 1;
    st = TIMED(plan, p, CALL_SET_REAL, p->set_real(p->c, p->ri_vr, (size_t)p->n_ri, val));
    if (st > 1) return fail(plan, i, CALL_SET_REAL, st, 0.0);
    return 0;
}

static int step(Plan *plan, int64_t i, double t, double dt) {
    Port *p = &plan->ports[i];
    int st;
    int64_t t_begin = 0;
    p->calls += 1;
    st = TIMED(plan, p, CALL_DO_STEP, p->do_step(p->c, t, dt, 1));
    if (st > 1) return fail(plan, i, CALL_DO_STEP, st, t);
    p->steps += 1;
    return 0;
}

static void sample(const Plan *plan, int64_t tick, double *row) {
    row[0] = plan->t0 + (double)tick * plan->base;
    for (int64_t c = 0; c < plan->n_cols; ++c) {
        const Column *col = &plan->cols[c];
        const Port *p = &plan->ports[col->port];
        switch (col->src) {
        case SRC_CO: row[c + 1] = p->co_val[col->k]; break;
        case SRC_RR: row[c + 1] = p->rr_val[col->k]; break;
        case SRC_RI: row[c + 1] = p->ri_val[col->k]; break;
        default: row[c + 1] = (double)p->rn_val[col->k]; break;
        }
    }
}

#define DUE(plan, i, tick) ((tick) % (plan)->ports[i].ticks == 0)
#define TRY(expr)                                                                         \
    do {                                                                                  \
        int r_ = (expr);                                                                  \
        if (r_) return r_;                                                                \
    } while (0)

/* the next tick at which something is due or recorded (master.py's idle skip) */
static int64_t next_busy(const Plan *plan, int64_t tick) {
    int64_t busy = plan->n_ticks;
    int64_t r = tick - tick % plan->every + plan->every;
    if (r < busy) busy = r;
    for (int64_t i = 0; i < plan->n_ports; ++i) {
        int64_t n = plan->ports[i].ticks;
        r = tick - tick % n + n;
        if (r < busy) busy = r;
    }
    return busy;
}

/* _run_default (and libcosim's push with only_finishing) */
static int run_default(Plan *plan, double *rows, int64_t *n_rows, int64_t max_rows,
                       int64_t max_tick, char *due) {
    const int64_t n_ticks = plan->n_ticks, every = plan->every;
    const double base = plan->base, t0 = plan->t0;
    const int finishing = plan->mode == MODE_LIBCOSIM;
    int64_t tick = plan->tick;
    while (tick < n_ticks) {
        if (tick >= max_tick || *n_rows >= max_rows) { /* a tick records one row at most */
            plan->tick = tick;
            return RET_CHUNK;
        }
        /* the due components, once a tick (a 64-bit division costs tens of cycles) */
        int any = 0;
        for (int64_t i = 0; i < plan->n_ports; ++i) any |= due[i] = DUE(plan, i, tick);
        const int64_t rec_phase = tick % every;
        if (!any && rec_phase) {
            tick = next_busy(plan, tick);
            continue;
        }
        double t = t0 + (double)tick * base;
        int64_t left = n_ticks - tick;
        plan->tick = tick;
        if (tick) {
            const int64_t to_record = rec_phase ? every - rec_phase : 0; /* (-tick) % every */
            for (int64_t i = 0; i < plan->n_ports; ++i) {
                if (!due[i]) continue;
                TRY(fetch(plan, i));
                if (to_record < plan->ports[i].ticks) TRY(fetch_recorded(plan, i));
            }
            for (int64_t i = 0; i < plan->n_ports; ++i) {
                if (!due[i]) continue;
                if (plan->ports[i].has_drive && plan->drive((int)i, tick, t))
                    return RET_CALLBACK;
                TRY(push(plan, i, finishing ? tick : -1));
            }
            if (rec_phase == 0) sample(plan, tick, rows + (*n_rows)++ * (plan->n_cols + 1));
        }
        for (int64_t i = 0; i < plan->n_ports; ++i) {
            if (!due[i]) continue;
            int64_t n = plan->ports[i].ticks;
            TRY(step(plan, i, t, (double)(n <= left ? n : left) * base));
        }
        tick += 1;
    }
    plan->tick = n_ticks;
    if (*n_rows >= max_rows) return RET_CHUNK; /* the last row in the next chunk */
    for (int64_t i = 0; i < plan->n_ports; ++i) {
        TRY(fetch(plan, i));
        TRY(fetch_recorded(plan, i));
    }
    for (int64_t i = 0; i < plan->n_ports; ++i) TRY(push(plan, i, finishing ? n_ticks : -1));
    sample(plan, n_ticks, rows + (*n_rows)++ * (plan->n_cols + 1));
    plan->done = 1;
    return RET_DONE;
}

/* _run_ecos */
static int run_ecos(Plan *plan, double *rows, int64_t *n_rows, int64_t max_rows,
                    int64_t max_tick, char *due) {
    const int64_t n_ticks = plan->n_ticks, every = plan->every;
    const double base = plan->base, t0 = plan->t0;
    int64_t tick = plan->tick;
    while (tick < n_ticks) {
        if (tick >= max_tick || *n_rows >= max_rows) { /* a tick records one row at most */
            plan->tick = tick;
            return RET_CHUNK;
        }
        int64_t nxt = tick + 1;
        int any = 0;
        char *due_now = due, *due_next = due + plan->n_ports;
        for (int64_t i = 0; i < plan->n_ports; ++i) {
            due_now[i] = DUE(plan, i, tick);
            due_next[i] = DUE(plan, i, nxt);
            any |= due_now[i] | due_next[i];
        }
        const int64_t rec_phase = nxt % every;
        if (!any && rec_phase && nxt < n_ticks) {
            tick = next_busy(plan, nxt) - 1;
            continue;
        }
        double t = t0 + (double)tick * base;
        int64_t left = n_ticks - tick;
        plan->tick = tick;
        for (int64_t i = 0; i < plan->n_ports; ++i) {
            if (!due_now[i]) continue;
            int64_t n = plan->ports[i].ticks;
            TRY(step(plan, i, t, (double)(n <= left ? n : left) * base));
        }
        const int64_t to_record = rec_phase ? every - rec_phase : 0; /* (-nxt) % every */
        for (int64_t i = 0; i < plan->n_ports; ++i) {
            if (!due_now[i]) continue;
            TRY(fetch(plan, i));
            if (to_record < plan->ports[i].ticks) TRY(fetch_recorded(plan, i));
        }
        for (int64_t i = 0; i < plan->n_ports; ++i) {
            if (!due_next[i]) continue;
            if (plan->ports[i].has_drive && nxt < n_ticks &&
                plan->drive((int)i, nxt, t0 + (double)nxt * base))
                return RET_CALLBACK;
            TRY(push(plan, i, -1));
        }
        if (rec_phase == 0) sample(plan, nxt, rows + (*n_rows)++ * (plan->n_cols + 1));
        tick = nxt;
    }
    plan->tick = n_ticks;
    if (*n_rows >= max_rows) return RET_CHUNK;
    if (n_ticks % every) {
        for (int64_t i = 0; i < plan->n_ports; ++i) TRY(fetch_recorded(plan, i));
        sample(plan, n_ticks, rows + (*n_rows)++ * (plan->n_cols + 1));
    }
    plan->done = 1;
    return RET_DONE;
}

/* Run from plan->tick until max_tick (or the end); rows go to rows[*n_rows...] of a
 * buffer of max_rows rows of n_cols + 1 doubles.  Returns RET_*. */
int loop_run(Plan *plan, double *rows, int64_t *n_rows, int64_t max_rows, int64_t max_tick) {
    char due[2 * MAX_PORTS];
    if (plan->n_ports > MAX_PORTS) return fail(plan, -1, CALL_DO_STEP, -1, 0.0);
    if (plan->mode == MODE_ECOS) return run_ecos(plan, rows, n_rows, max_rows, max_tick, due);
    return run_default(plan, rows, n_rows, max_rows, max_tick, due);
}

/* The layout check: Python's ctypes structures must have these sizes. */
int64_t loop_sizes(int64_t which) {
    switch (which) {
    case 0: return (int64_t)sizeof(Wire);
    case 1: return (int64_t)sizeof(Port);
    case 2: return (int64_t)sizeof(Column);
    default: return (int64_t)sizeof(Plan);
    }
}
