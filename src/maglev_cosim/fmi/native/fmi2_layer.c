/*
 * fmi2_layer.c - the FMI 2.0 co-simulation API of a native twin, generic over model.h.
 *
 * It does for the C model what fmi/slave.py (BlockSlave) does for the Python model, call
 * for call, so that a native FMU and the Python FMU of a block behave alike (the same
 * values, the same statuses as the Python FMU behind its shim, the same messages):
 *
 *  - value reference = declaration index (MODEL_VARIABLES); a value reference that is not
 *    a variable of the call's type is an error; there are no Boolean or String variables;
 *  - TIME_VR (after them) is the independent variable `time`, the layer's own: Real, the
 *    current communication time (the start time until the first step), not settable;
 *  - parameters are checked like Variable.check before they are taken; fixed ones cannot
 *    change after fmi2ExitInitializationMode, tunable ones go to model_set_parameter;
 *  - a non-finite input is refused and the old value stays;
 *  - outputs are computed lazily and cached until an input, a parameter or a step changes;
 *    before initialization ends they follow the inputs (the model is restarted first);
 *  - the model is (re)built lazily from the parameters, as slave._ensure_model;
 *  - every error is logged (category logStatusError) and makes the call return fmi2Error;
 *    the first one is kept, and after it the instance refuses to step (fmi2Reset, or
 *    fmi2SetFMUstate to a state taken before it, recovers);
 *  - the FMU state is this file's Core plus the model's bytes; serialized with this
 *    FMU's GUID and sizes, so a blob of another FMU or build is refused.
 *
 * No mutable globals: everything lives in the instance, allocated through the host's
 * allocateMemory (calloc when it gives none) and freed in fmi2FreeInstance.
 */
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "model.h"

#define TIME_TOL 1e-9 /* slave._TIME_TOL: relative tolerance on the communication point */
#define MSG_SIZE 2048 /* the first error's text, kept in the state */
#define WHY_SIZE 4096 /* a model's reason (set only why[0] before use: an initializer such
                        * as = "" would zero all of it at every call) */
#define LOG_ERROR "logStatusError"
#define LOG_DISCARD "logStatusDiscard"
#define STATE_MAGIC 0x4d474c5653544154ULL /* "MGLVSTAT" */

#define NP (N_PARAMETERS > 0 ? N_PARAMETERS : 1)
#define NU (N_INPUTS > 0 ? N_INPUTS : 1)
#define NY (N_OUTPUTS > 0 ? N_OUTPUTS : 1)

/* ----------------------------------------------------------------- variables --- */
typedef struct {
    const char *name;
    int causality, index, type, variability;
    double start;
    int has_min;
    double min;
    int min_exclusive, has_max;
    double max;
    const char *unit;
} Var;

static const Var VARS[N_VARIABLES] = {
#define X(vr, name, causality, index, type, variability, start, has_min, min, min_exclusive, \
          has_max, max, unit)                                                                 \
    [vr] = {name, causality, index, type, variability, start, has_min, min, min_exclusive,  \
            has_max, max, unit},
    MODEL_VARIABLES(X)
#undef X
};

/* The `steps` output's index in y[] (the layer's counter), or -1. */
static int steps_index(void) {
    for (int j = 0; j < N_VARIABLES; ++j)
        if (VARS[j].causality == CAUSALITY_OUTPUT && strcmp(VARS[j].name, "steps") == 0)
            return VARS[j].index;
    return -1;
}

/* ------------------------------------------------------------------ instance --- */
/* What slave._get_fmu_state keeps (besides the model): copied as a whole. */
typedef struct {
    double p[NP];       /* _params, in declared order */
    double u[NU];       /* _u */
    double time;        /* _time */
    int64_t steps;      /* _steps */
    int32_t initialized;
    int32_t has_model;  /* _model is not None */
    int32_t failed;     /* _failed is not None ... */
    char failed_msg[MSG_SIZE]; /* ... and its text */
} Core;

typedef struct State {
    uint64_t magic;
    struct State *next; /* the instance's live states */
    Core core;
    double model[];     /* MODEL_SIZE bytes (doubles: aligned for the model's data) */
} State;

typedef struct {
    fmi2CallbackFunctions cb;
    fmi2CallbackAllocateMemory allocate;
    fmi2CallbackFreeMemory release;
    char *name;
    Core core;
    Model *model;      /* MODEL_SIZE bytes, meaningful while core.has_model */
    int has_y;         /* _y is not None */
    double y[NY];
    double last_time;  /* fmi2LastSuccessfulTime */
    int errors;        /* errors logged during the current call */
    int steps_k;
    State *states;
} Instance;

/* The serialized state: this header, then the Core, then the model. */
typedef struct {
    uint64_t magic;
    char guid[64];
    uint64_t core_size, model_size;
} Header;

/* ------------------------------------------------------------------- logging --- */
static void vlog(Instance *c, fmi2Status status, const char *category, const char *fmt,
                 va_list ap) {
    char msg[MSG_SIZE + 1024];
    vsnprintf(msg, sizeof msg, fmt, ap);
    if (status >= fmi2Error) c->errors++;
    if (c->cb.logger != NULL)
        c->cb.logger(c->cb.componentEnvironment, c->name, status, category, "%s", msg);
}

static void log_error(Instance *c, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vlog(c, fmi2Error, LOG_ERROR, fmt, ap);
    va_end(ap);
}

static void log_discard(Instance *c, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vlog(c, fmi2Discard, LOG_DISCARD, fmt, ap);
    va_end(ap);
}

/* slave._fail: the first error is kept; every one is logged. */
static void fail(Instance *c, const char *fmt, ...) {
    char msg[MSG_SIZE];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    if (!c->core.failed) { /* (zero-filled: the state's bytes hold nothing stale) */
        c->core.failed = 1;
        memset(c->core.failed_msg, 0, sizeof c->core.failed_msg);
        memcpy(c->core.failed_msg, msg, strlen(msg));
    }
    log_error(c, "%s", msg);
}

/* The status of a call: fmi2Error if it logged an error (as the shim counts them). */
static fmi2Status done(Instance *c) { return c->errors ? fmi2Error : fmi2OK; }

#define BEGIN(comp) Instance *c = (Instance *)(comp); if (c == NULL) return fmi2Error; \
    c->errors = 0

/* A value as Python's repr prints it: Integer variables hold Python ints. */
static const char *repr(const Var *v, double x, char buf[32]) {
    if (v->type == TYPE_INTEGER && isfinite(x) && fabs(x) < 1e18) {
        snprintf(buf, 32, "%lld", (long long)x);
        return buf;
    }
    return py_repr(x, buf);
}

static fmi2Integer to_int(double x) { /* int(x) if x == x else 0, within fmi2Integer */
    if (x != x) return 0;
    if (x >= 2147483647.0) return 2147483647;
    if (x <= -2147483648.0) return -2147483647 - 1;
    return (fmi2Integer)x;
}

/* Variable.check: why `x` is not acceptable (into why), or 0. */
static int check(const Var *v, double x, char *why, size_t n) {
    char a[32], b[32];
    const char *sp = v->unit[0] ? " " : "";
    if (!isfinite(x)) return snprintf(why, n, "= %s is not finite", repr(v, x, a)), 1;
    if (v->type == TYPE_INTEGER && x != trunc(x))
        return snprintf(why, n, "= %s is not a whole number", repr(v, x, a)), 1;
    if (v->has_min && v->min_exclusive && !(x > v->min))
        return snprintf(why, n, "= %s must be > %s%s%s", repr(v, x, a), repr(v, v->min, b), sp,
                        v->unit), 1;
    if (v->has_min && !v->min_exclusive && x < v->min)
        return snprintf(why, n, "= %s must be >= %s%s%s", repr(v, x, a), repr(v, v->min, b),
                        sp, v->unit), 1;
    if (v->has_max && x > v->max)
        return snprintf(why, n, "= %s must be <= %s%s%s", repr(v, x, a), repr(v, v->max, b),
                        sp, v->unit), 1;
    return 0;
}

/* ------------------------------------------------------------------- the model --- */
static void reset_in_place(Instance *c) { /* slave._reset_in_place */
    memset(&c->core, 0, sizeof c->core);
    for (int j = 0; j < N_VARIABLES; ++j) {
        const Var *v = &VARS[j];
        if (v->causality == CAUSALITY_PARAMETER) c->core.p[v->index] = v->start;
        else if (v->causality == CAUSALITY_INPUT) c->core.u[v->index] = v->start;
    }
    c->has_y = 0;
}

static int restart(Instance *c) { /* slave._restart; 0 or logged */
    char why[WHY_SIZE];
    why[0] = '\0';
    c->has_y = 0;
    if (model_restart(c->model, c->core.u, c->core.time, why, sizeof why) != 0) {
        fail(c, "%s", why);
        return 1;
    }
    return 0;
}

static int ensure_model(Instance *c) { /* slave._ensure_model: non-zero if there is one */
    if (!c->core.has_model && !c->core.failed) {
        char why[WHY_SIZE];
        why[0] = '\0';
        if (model_init(c->model, c->core.p, c->core.u, why, sizeof why) != 0) {
            fail(c, "%s", why);
            return 0;
        }
        if (restart(c) != 0) return 0;
        c->core.has_model = 1;
    }
    return c->core.has_model;
}

static double output(Instance *c, int k) { /* slave._output */
    if (c->has_y && k != c->steps_k) return c->y[k];
    char why[WHY_SIZE], a[32];
    why[0] = '\0';
    if (k == c->steps_k) return (double)c->core.steps;
    if (!c->has_y) {
        double y[NY];
        if (!ensure_model(c)) {
            fail(c, "%s: no outputs after the error: %s", MODEL_NAME, c->core.failed_msg);
            return NAN;
        }
        if (!c->core.initialized && restart(c) != 0) return NAN;
        for (int o = 0; o < NY; ++o) y[o] = 0.0;
        if (model_outputs(c->model, c->core.u, y, why, sizeof why) != 0) {
            fail(c, "%s", why);
            return NAN;
        }
        int finite = 1;
        for (int o = 0; o < NY; ++o) finite &= o == c->steps_k || isfinite(y[o]);
        for (int j = 0; !finite && j < N_VARIABLES; ++j) { /* the first declared, as Python */
            const Var *v = &VARS[j];
            if (v->causality == CAUSALITY_OUTPUT && v->index != c->steps_k &&
                !isfinite(y[v->index])) {
                fail(c, "%s: output %s = %s is not finite", MODEL_NAME, v->name,
                     py_repr(y[v->index], a));
                return NAN;
            }
        }
        memcpy(c->y, y, sizeof y);
        c->has_y = 1;
    }
    return c->y[k];
}

static void set_parameter(Instance *c, const Var *v, double x) { /* slave._set_parameter */
    char why[WHY_SIZE], a[32];
    why[0] = '\0';
    if (c->core.initialized) {
        if (v->variability != VARIABILITY_TUNABLE) {
            fail(c, "%s: %s = %s is a fixed parameter: it cannot change during a run",
                 MODEL_NAME, v->name, repr(v, x, a));
            return;
        }
        /* the Python model's set_parameter checks it like the start values */
        if (check(v, x, why, sizeof why)) {
            fail(c, "%s: %s %s", MODEL_NAME, v->name, why);
            return;
        }
        if (!c->core.has_model) { /* Python: no model to tell (an internal error there) */
            fail(c, "%s: %s cannot change after the error: %s", MODEL_NAME, v->name,
                 c->core.failed_msg);
            return;
        }
        if (model_set_parameter(c->model, v->index, x, why, sizeof why) != 0) {
            fail(c, "%s", why);
            return;
        }
    } else {
        if (check(v, x, why, sizeof why)) {
            fail(c, "%s: %s %s", MODEL_NAME, v->name, why);
            return;
        }
        c->core.has_model = 0; /* rebuilt with the new value when next needed */
    }
    c->core.p[v->index] = x;
    c->has_y = 0;
}

/* ------------------------------------------------------------ get/set values --- */
static const Var *lookup(Instance *c, fmi2ValueReference vr, int type, const char *tname) {
    if (vr >= (fmi2ValueReference)N_VARIABLES || VARS[vr].type != type) {
        fail(c, "%s: value reference %u is not a %s variable", MODEL_NAME, (unsigned)vr,
             tname);
        return NULL;
    }
    return &VARS[vr];
}

static double get_value(Instance *c, const Var *v) {
    if (v->causality == CAUSALITY_OUTPUT) return c->has_y && v->index != c->steps_k ?
        c->y[v->index] : output(c, v->index);
    if (v->causality == CAUSALITY_INPUT) return c->core.u[v->index];
    return c->core.p[v->index];
}

static void set_value(Instance *c, const Var *v, double x) { /* slave._set, one value */
    char a[32];
    if (v->causality == CAUSALITY_INPUT) {
        if (!isfinite(x)) { /* refused, and the old value stays */
            fail(c, "%s: input %s = %s is not finite", MODEL_NAME, v->name, repr(v, x, a));
            return;
        }
        c->core.u[v->index] = x;
        c->has_y = 0;
    } else if (v->causality == CAUSALITY_PARAMETER) {
        set_parameter(c, v, x);
    } else {
        fail(c, "%s: %s is an output and cannot be set (value %s)", MODEL_NAME, v->name,
             repr(v, x, a));
    }
}

static int arrays_ok(Instance *c, const char *fn, size_t nvr, const void *vr,
                     const void *value) {
    if (nvr > 0 && (vr == NULL || value == NULL)) {
        log_error(c, "%s: %s: NULL array with nvr = %zu", MODEL_NAME, fn, nvr);
        return 0;
    }
    return 1;
}

fmi2Status fmi2GetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[]) {
    BEGIN(comp);
    if (!arrays_ok(c, "fmi2GetReal", nvr, vr, value)) return fmi2Error;
    for (size_t i = 0; i < nvr; ++i) {
        if (vr[i] == TIME_VR) { /* the communication time (slave._get) */
            value[i] = c->core.time;
            continue;
        }
        const Var *v = lookup(c, vr[i], TYPE_REAL, "Real");
        value[i] = v ? get_value(c, v) : NAN;
    }
    return done(c);
}

fmi2Status fmi2GetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[]) {
    BEGIN(comp);
    if (!arrays_ok(c, "fmi2GetInteger", nvr, vr, value)) return fmi2Error;
    for (size_t i = 0; i < nvr; ++i) {
        const Var *v = lookup(c, vr[i], TYPE_INTEGER, "Integer");
        value[i] = v ? to_int(get_value(c, v)) : 0;
    }
    return done(c);
}

fmi2Status fmi2SetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[]) {
    BEGIN(comp);
    if (!arrays_ok(c, "fmi2SetReal", nvr, vr, value)) return fmi2Error;
    for (size_t i = 0; i < nvr; ++i) {
        if (vr[i] == TIME_VR) {
            char a[32];
            fail(c, "%s: time is the independent variable and cannot be set (value %s)",
                 MODEL_NAME, py_repr(value[i], a));
            continue;
        }
        const Var *v = lookup(c, vr[i], TYPE_REAL, "Real");
        if (v) set_value(c, v, value[i]);
    }
    return done(c);
}

fmi2Status fmi2SetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[]) {
    BEGIN(comp);
    if (!arrays_ok(c, "fmi2SetInteger", nvr, vr, value)) return fmi2Error;
    for (size_t i = 0; i < nvr; ++i) {
        const Var *v = lookup(c, vr[i], TYPE_INTEGER, "Integer");
        if (v) set_value(c, v, (double)value[i]);
    }
    return done(c);
}

/* There are no Boolean or String variables: every value reference is an error. */
static fmi2Status no_such(fmi2Component comp, const char *fn, const fmi2ValueReference vr[],
                          size_t nvr, const void *value, const char *tname) {
    BEGIN(comp);
    if (!arrays_ok(c, fn, nvr, vr, value)) return fmi2Error;
    for (size_t i = 0; i < nvr; ++i)
        fail(c, "%s: value reference %u is not a %s variable", MODEL_NAME, (unsigned)vr[i],
             tname);
    return done(c);
}

fmi2Status fmi2GetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[]) {
    fmi2Status st = no_such(comp, "fmi2GetBoolean", vr, nvr, value, "Boolean");
    if (value != NULL && vr != NULL)
        for (size_t i = 0; i < nvr; ++i) value[i] = fmi2False;
    return st;
}

fmi2Status fmi2GetString(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[]) {
    fmi2Status st = no_such(comp, "fmi2GetString", vr, nvr, value, "String");
    if (value != NULL && vr != NULL)
        for (size_t i = 0; i < nvr; ++i) value[i] = "";
    return st;
}

fmi2Status fmi2SetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[]) {
    return no_such(comp, "fmi2SetBoolean", vr, nvr, value, "Boolean");
}

fmi2Status fmi2SetString(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[]) {
    return no_such(comp, "fmi2SetString", vr, nvr, value, "String");
}

/* ----------------------------------------------------------------- lifecycle --- */
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn) {
    const char *name = instanceName ? instanceName : "";
    fmi2CallbackAllocateMemory allocate = calloc;
    fmi2CallbackFreeMemory release = free;
    Instance probe; /* for a message before there is an instance */
    (void)fmuResourceLocation; /* no resources */
    (void)visible;
    (void)loggingOn; /* errors always reach the host; there is nothing else to log */
    memset(&probe, 0, sizeof probe);
    if (functions != NULL) probe.cb = *functions;
    probe.name = (char *)name;
    if (functions != NULL && functions->allocateMemory != NULL) {
        if (functions->freeMemory == NULL) {
            log_error(&probe, "%s: fmi2Instantiate: allocateMemory without freeMemory",
                      MODEL_NAME);
            return NULL;
        }
        allocate = functions->allocateMemory;
        release = functions->freeMemory;
    }
    if (fmuType != fmi2CoSimulation) {
        log_error(&probe, "%s: fmi2Instantiate: this FMU is for co-simulation only",
                  MODEL_NAME);
        return NULL;
    }
    if (fmuGUID == NULL || strcmp(fmuGUID, MODEL_GUID) != 0) {
        log_error(&probe, "%s: fmi2Instantiate: GUID %s is not this FMU's (%s)", MODEL_NAME,
                  fmuGUID ? fmuGUID : "(null)", MODEL_GUID);
        return NULL;
    }
    Instance *c = allocate(1, sizeof *c);
    if (c == NULL) return NULL;
    memset(c, 0, sizeof *c); /* (allocateMemory zeroes; a host's may not) */
    c->name = allocate(strlen(name) + 1, 1);
    c->model = allocate(1, MODEL_SIZE);
    if (c->name == NULL || c->model == NULL) {
        if (c->name) release(c->name);
        if (c->model) release(c->model);
        release(c);
        return NULL;
    }
    memcpy(c->name, name, strlen(name) + 1);
    memset(c->model, 0, MODEL_SIZE);
    if (functions != NULL) c->cb = *functions;
    c->allocate = allocate;
    c->release = release;
    c->steps_k = steps_index();
    reset_in_place(c);
    return c;
}

void fmi2FreeInstance(fmi2Component comp) {
    Instance *c = (Instance *)comp;
    if (c == NULL) return;
    while (c->states != NULL) { /* states the host did not free */
        State *s = c->states;
        c->states = s->next;
        s->magic = 0;
        c->release(s);
    }
    c->release(c->model);
    c->release(c->name);
    c->release(c);
}

fmi2Status fmi2SetDebugLogging(fmi2Component comp, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    BEGIN(comp);
    (void)loggingOn; /* only errors and discards are logged, always (as the shim does) */
    (void)nCategories;
    (void)categories;
    return fmi2OK;
}

fmi2Status fmi2SetupExperiment(fmi2Component comp, fmi2Boolean toleranceDefined,
                               fmi2Real tolerance, fmi2Real startTime,
                               fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    BEGIN(comp);
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime;
    c->core.time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component comp) {
    BEGIN(comp);
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component comp) {
    BEGIN(comp);
    if (ensure_model(c)) restart(c);
    c->core.initialized = 1;
    return done(c);
}

fmi2Status fmi2Terminate(fmi2Component comp) {
    BEGIN(comp);
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component comp) {
    BEGIN(comp);
    reset_in_place(c);
    c->last_time = 0.0;
    return fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component comp, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    const double t = currentCommunicationPoint, dt = communicationStepSize;
    char why[WHY_SIZE], a[32], b[32];
    why[0] = '\0';
    BEGIN(comp);
    (void)noSetFMUStatePriorToCurrentPoint;
    if (c->core.failed) {
        log_error(c, "%s: not stepping after an error: %s", MODEL_NAME, c->core.failed_msg);
        return fmi2Error;
    }
    if (!c->core.initialized) {
        fail(c, "%s: doStep before fmi2ExitInitializationMode", MODEL_NAME);
        return fmi2Error;
    }
    const double now = c->core.time;
    /* abs(t - time) > tol * max(1.0, abs(time)), NaN comparisons as in Python */
    if (fabs(t - now) > TIME_TOL * (fabs(now) > 1.0 ? fabs(now) : 1.0)) {
        fail(c, "%s: doStep at t = %s s, but the FMU is at t = %s s", MODEL_NAME,
             py_repr(t, a), py_repr(now, b));
        return fmi2Error;
    }
    if (!ensure_model(c)) return fmi2Error;
    if (model_step(c->model, c->core.u, t, dt, why, sizeof why) != 0) {
        fail(c, "%s", why);
        return fmi2Error;
    }
    c->core.time = t + dt;
    c->core.steps++;
    c->has_y = 0;
    c->last_time = t + dt;
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component comp) {
    BEGIN(comp);
    log_error(c, "fmi2CancelStep: steps are not asynchronous");
    return fmi2Error;
}

/* ---------------------------------------------------------------- FMU state --- */
static size_t state_bytes(void) { return sizeof(State) + MODEL_SIZE; }

static State *own_state(Instance *c, fmi2FMUstate p, const char *fn) {
    for (State *s = c->states; s != NULL; s = s->next)
        if ((void *)s == p && s->magic == STATE_MAGIC) return s;
    log_error(c, "%s: %s: not an FMU state of this instance", MODEL_NAME, fn);
    return NULL;
}

static State *new_state(Instance *c) {
    State *s = c->allocate(1, state_bytes());
    if (s == NULL) {
        log_error(c, "%s: out of memory for an FMU state", MODEL_NAME);
        return NULL;
    }
    memset(s, 0, state_bytes());
    s->magic = STATE_MAGIC;
    s->next = c->states;
    c->states = s;
    return s;
}

fmi2Status fmi2GetFMUstate(fmi2Component comp, fmi2FMUstate *FMUstate) {
    BEGIN(comp);
    if (FMUstate == NULL) {
        log_error(c, "%s: fmi2GetFMUstate: NULL state pointer", MODEL_NAME);
        return fmi2Error;
    }
    ensure_model(c); /* as slave._get_fmu_state does (it may fail, and say so) */
    State *s = *FMUstate == NULL ? new_state(c) : own_state(c, *FMUstate, "fmi2GetFMUstate");
    if (s == NULL) return fmi2Error;
    s->core = c->core;
    memcpy(s->model, c->model, MODEL_SIZE);
    *FMUstate = s;
    return done(c);
}

fmi2Status fmi2SetFMUstate(fmi2Component comp, fmi2FMUstate FMUstate) {
    BEGIN(comp);
    State *s = own_state(c, FMUstate, "fmi2SetFMUstate");
    if (s == NULL) return fmi2Error;
    c->core = s->core; /* an error after the state was taken is undone */
    memcpy(c->model, s->model, MODEL_SIZE);
    c->has_y = 0;
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component comp, fmi2FMUstate *FMUstate) {
    BEGIN(comp);
    if (FMUstate == NULL || *FMUstate == NULL) return fmi2OK;
    for (State **p = &c->states; *p != NULL; p = &(*p)->next) {
        if ((void *)*p == *FMUstate) {
            State *s = *p;
            *p = s->next;
            s->magic = 0;
            c->release(s);
            *FMUstate = NULL;
            return fmi2OK;
        }
    }
    log_error(c, "%s: fmi2FreeFMUstate: not an FMU state of this instance", MODEL_NAME);
    return fmi2Error;
}

static size_t serialized_size(void) { return sizeof(Header) + sizeof(Core) + MODEL_SIZE; }

static void header(Header *h) {
    memset(h, 0, sizeof *h);
    h->magic = STATE_MAGIC;
    snprintf(h->guid, sizeof h->guid, "%s", MODEL_GUID);
    h->core_size = sizeof(Core);
    h->model_size = MODEL_SIZE;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component comp, fmi2FMUstate FMUstate,
                                      size_t *size) {
    BEGIN(comp);
    if (own_state(c, FMUstate, "fmi2SerializedFMUstateSize") == NULL) return fmi2Error;
    if (size == NULL) {
        log_error(c, "%s: fmi2SerializedFMUstateSize: NULL size pointer", MODEL_NAME);
        return fmi2Error;
    }
    *size = serialized_size();
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component comp, fmi2FMUstate FMUstate,
                                 fmi2Byte serializedState[], size_t size) {
    Header h;
    BEGIN(comp);
    State *s = own_state(c, FMUstate, "fmi2SerializeFMUstate");
    if (s == NULL) return fmi2Error;
    if (serializedState == NULL || size < serialized_size()) {
        log_error(c, "%s: fmi2SerializeFMUstate: %zu bytes given, %zu needed", MODEL_NAME,
                  serializedState ? size : (size_t)0, serialized_size());
        return fmi2Error;
    }
    header(&h);
    memcpy(serializedState, &h, sizeof h);
    memcpy(serializedState + sizeof h, &s->core, sizeof s->core);
    memcpy(serializedState + sizeof h + sizeof s->core, s->model, MODEL_SIZE);
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component comp, const fmi2Byte serializedState[],
                                   size_t size, fmi2FMUstate *FMUstate) {
    Header want, got;
    Core core;
    BEGIN(comp);
    if (FMUstate == NULL) {
        log_error(c, "%s: fmi2DeSerializeFMUstate: NULL state pointer", MODEL_NAME);
        return fmi2Error;
    }
    header(&want);
    if (serializedState == NULL || size != serialized_size()) {
        log_error(c, "%s: fmi2DeSerializeFMUstate: %zu bytes are not a serialized state of "
                  "this FMU (%zu bytes)", MODEL_NAME, serializedState ? size : (size_t)0,
                  serialized_size());
        return fmi2Error;
    }
    memcpy(&got, serializedState, sizeof got);
    memcpy(&core, serializedState + sizeof got, sizeof core);
    if (memcmp(&got, &want, sizeof got) != 0) {
        log_error(c, "%s: fmi2DeSerializeFMUstate: the bytes are not a serialized state of "
                  "this FMU (GUID %s)", MODEL_NAME, MODEL_GUID);
        return fmi2Error;
    }
    if ((core.initialized | core.has_model | core.failed) & ~1) {
        log_error(c, "%s: fmi2DeSerializeFMUstate: the serialized state is corrupt",
                  MODEL_NAME);
        return fmi2Error;
    }
    core.failed_msg[MSG_SIZE - 1] = '\0';
    State *s = new_state(c); /* always a new one (*FMUstate is an output here) */
    if (s == NULL) return fmi2Error;
    s->core = core;
    memcpy(s->model, serializedState + sizeof got + sizeof core, MODEL_SIZE);
    *FMUstate = s;
    return fmi2OK;
}

/* -------------------------------------------------- not provided (flags false) --- */
fmi2Status fmi2GetDirectionalDerivative(fmi2Component comp, const fmi2ValueReference z[],
                                        size_t nz, const fmi2ValueReference v[], size_t nv,
                                        const fmi2Real dv[], fmi2Real dz[]) {
    BEGIN(comp);
    (void)z, (void)nz, (void)v, (void)nv, (void)dv, (void)dz;
    log_error(c, "directional derivatives are not provided");
    return fmi2Error;
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component comp, const fmi2ValueReference vr[],
                                       size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[]) {
    BEGIN(comp);
    (void)vr, (void)nvr, (void)order, (void)value;
    log_error(c, "input derivatives are not supported (canInterpolateInputs is false)");
    return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component comp, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[],
                                        fmi2Real value[]) {
    BEGIN(comp);
    (void)vr, (void)nvr, (void)order, (void)value;
    log_error(c, "output derivatives are not provided (maxOutputDerivativeOrder is 0)");
    return fmi2Error;
}

/* ------------------------------------------------------------------- status --- */
/* As the Python FMU answers: the last successful time; no asynchronous status. */
fmi2Status fmi2GetStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Status *value) {
    BEGIN(comp);
    (void)s, (void)value;
    log_error(c, "FMI function not supported: fmi2GetStatus");
    return fmi2Error;
}

fmi2Status fmi2GetRealStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Real *value) {
    BEGIN(comp);
    if (s == fmi2LastSuccessfulTime && value != NULL) {
        *value = c->last_time;
        return fmi2OK;
    }
    log_discard(c, "Invalid status inquiry for fmi2GetRealStatus");
    return fmi2Discard;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component comp, const fmi2StatusKind s,
                                fmi2Integer *value) {
    BEGIN(comp);
    (void)s, (void)value;
    log_discard(c, "FMI function not supported: fmi2GetIntegerStatus");
    return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component comp, const fmi2StatusKind s,
                                fmi2Boolean *value) {
    BEGIN(comp);
    (void)s, (void)value;
    log_discard(c, "FMI function not supported: fmi2GetBooleanStatus");
    return fmi2Discard;
}

fmi2Status fmi2GetStringStatus(fmi2Component comp, const fmi2StatusKind s,
                               fmi2String *value) {
    BEGIN(comp);
    (void)s, (void)value;
    log_discard(c, "FMI function not supported: fmi2GetStringStatus");
    return fmi2Discard;
}
