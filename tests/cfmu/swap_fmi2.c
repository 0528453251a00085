/*
 * Generic FMI 2.0 co-simulation layer of the swap-test FMUs (tests/cfmu/build_swap.py).
 *
 * It knows no model: the variables come from the generated model_vars.h, the equations
 * from the model file it is compiled with (see swap_model.h).  Each fmi2DoStep is one
 * sample of the model: the outputs computed from the inputs held at the start of the
 * step are visible after it (a one-step computation delay).
 *
 * Checks: the call sequence (the FMI 2.0 co-simulation states), value references,
 * parameter values (finite, and above their lower bound), the communication point (it
 * must be where the last step ended), the step size (> 0; with FIXED_STEP defined,
 * that step and no other) and inputs (finite).  Every failure is logged naming the
 * function, the variable and the value, and puts the instance into the error state.
 *
 * With ONE_INSTANCE_PER_PROCESS, fmi2Instantiate returns NULL (and logs why) while
 * another instance of this library is alive; after fmi2FreeInstance a new one may be
 * made, as with a Simulink Coder model whose data are static.
 */

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "swap_model.h"

/* ---------------------------------------------------------------- variables --- */

typedef struct {
    const char *name;
    int causality;
    double start; /* parameters and inputs: the start value; outputs: before the first step */
    int has_min;
    double min;
    int min_open; /* the bound itself is excluded */
} VarInfo;

static const VarInfo VARS[N_VARS] = {
#define X(index, name, causality, start, has_min, min, min_open) \
    [index] = {name, causality, start, has_min, min, min_open},
    MODEL_VARIABLES(X)
#undef X
};

/* ---------------------------------------------------------------- instance --- */

typedef enum {
    ST_INSTANTIATED = 1u << 0,
    ST_INIT = 1u << 1, /* initialization mode */
    ST_STEP = 1u << 2, /* slave initialized: stepComplete */
    ST_TERMINATED = 1u << 3,
    ST_ERROR = 1u << 4
} SlaveState;

#define ST_ANY (ST_INSTANTIATED | ST_INIT | ST_STEP | ST_TERMINATED | ST_ERROR)
#define ST_GETTABLE (ST_INIT | ST_STEP | ST_TERMINATED | ST_ERROR)
#define ST_SETTABLE (ST_INSTANTIATED | ST_INIT | ST_STEP)
#define ST_STATUS (ST_STEP | ST_TERMINATED | ST_ERROR)

typedef struct {
    /* host */
    char *instanceName;
    fmi2CallbackLogger logger;
    fmi2CallbackFreeMemory freeMemory;
    fmi2ComponentEnvironment env;
    int logErrors, logCalls;

    /* slave */
    SlaveState state;
    fmi2Real startTime, time; /* time: where the last step ended */
    unsigned long long steps; /* successful steps since initialization */
    int dirty;                /* parameters changed since model_configure */
    double x[N_VARS];
    void *model; /* MODEL_STATE_SIZE bytes */
} Instance;

#if ONE_INSTANCE_PER_PROCESS
static Instance *live_instance = NULL;
#endif

static void set_defaults(Instance *c) {
    size_t i;
    c->state = ST_INSTANTIATED;
    c->startTime = 0.0;
    c->time = 0.0;
    c->steps = 0;
    c->dirty = 1;
    for (i = 0; i < N_VARS; i++) c->x[i] = VARS[i].start;
    model_reset(c->model);
}

/* ----------------------------------------------------------------- logging --- */

/* Format the message here and double every '%', so that a host which treats it as a
 * printf format (the FMI logger is variadic) prints it verbatim. */
static void vlog_to(fmi2CallbackLogger logger, fmi2ComponentEnvironment env, const char *name,
                    fmi2Status status, const char *category, const char *fmt, va_list ap) {
    char raw[512], escaped[1024];
    size_t i, j;

    if (logger == NULL) return;
    vsnprintf(raw, sizeof raw, fmt, ap);
    for (i = 0, j = 0; raw[i] != '\0' && j + 2 < sizeof escaped; i++) {
        if (raw[i] == '%') escaped[j++] = '%';
        escaped[j++] = raw[i];
    }
    escaped[j] = '\0';
    logger(env, name, status, category, escaped);
}

static void host_log(const fmi2CallbackFunctions *functions, const char *name,
                     const char *fmt, ...) {
    va_list ap;
    if (functions == NULL) return;
    va_start(ap, fmt);
    vlog_to(functions->logger, functions->componentEnvironment, name, fmi2Error,
            LOG_CAT_ERROR, fmt, ap);
    va_end(ap);
}

static void log_call(const Instance *c, const char *fn) {
    if (c->logCalls && c->logger != NULL) {
        c->logger(c->env, c->instanceName, fmi2OK, LOG_CAT_CALLS, fn);
    }
}

/* Log an error, put the instance into the error state, and return fmi2Error. */
static fmi2Status fail(Instance *c, const char *fmt, ...) {
    va_list ap;
    if (c->logErrors) {
        va_start(ap, fmt);
        vlog_to(c->logger, c->env, c->instanceName, fmi2Error, LOG_CAT_ERROR, fmt, ap);
        va_end(ap);
    }
    c->state = ST_ERROR;
    return fmi2Error;
}

static const char *state_name(SlaveState s) {
    switch (s) {
    case ST_INSTANTIATED: return "instantiated";
    case ST_INIT: return "initialization mode";
    case ST_STEP: return "step complete";
    case ST_TERMINATED: return "terminated";
    case ST_ERROR: return "error";
    }
    return "?";
}

/* Non-zero if `c` is usable and in one of the `allowed` states; otherwise logs why. */
static int check_call(Instance *c, const char *fn, unsigned allowed) {
    if (c == NULL) return 0;
    log_call(c, fn);
    if (!(c->state & allowed)) {
        fail(c, "%s: illegal call in state '%s'", fn, state_name(c->state));
        return 0;
    }
    return 1;
}

static int check_arrays(Instance *c, const char *fn, size_t nvr, const void *vr,
                        const void *value) {
    if (nvr > 0 && (vr == NULL || value == NULL)) {
        fail(c, "%s: NULL array argument with nvr = %zu", fn, nvr);
        return 0;
    }
    return 1;
}

/* The index of value reference `vr`, or -1. */
static long index_of(fmi2ValueReference vr) {
    /* unsigned: a value reference below VR_BASE wraps around to a large number */
    const fmi2ValueReference k = vr - (fmi2ValueReference)VR_BASE;
    return k < (fmi2ValueReference)N_VARS ? (long)k : -1;
}

/* Not supported (the capability flag is false): fmi2Error, the instance stays usable. */
static fmi2Status unsupported(fmi2Component comp, const char *fn) {
    Instance *c = (Instance *)comp;
    if (c == NULL) return fmi2Error;
    log_call(c, fn);
    if (c->logErrors && c->logger != NULL) {
        char msg[256];
        snprintf(msg, sizeof msg, "%s: not supported by " MODEL_NAME, fn);
        c->logger(c->env, c->instanceName, fmi2Error, LOG_CAT_ERROR, msg);
    }
    return fmi2Error;
}

/* ------------------------------------------------------ common functions --- */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component comp, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    Instance *c = (Instance *)comp;
    size_t i;

    if (!check_call(c, "fmi2SetDebugLogging", ST_ANY)) return fmi2Error;
    if (nCategories == 0) {
        c->logErrors = c->logCalls = loggingOn ? 1 : 0;
        return fmi2OK;
    }
    if (categories == NULL) return fail(c, "fmi2SetDebugLogging: categories is NULL");
    for (i = 0; i < nCategories; i++) {
        const char *cat = categories[i] ? categories[i] : "(null)";
        if (LOG_CATEGORIES_DECLARED && strcmp(cat, LOG_CAT_ERROR) == 0) {
            c->logErrors = loggingOn ? 1 : 0;
        } else if (LOG_CATEGORIES_DECLARED && strcmp(cat, LOG_CAT_CALLS) == 0) {
            c->logCalls = loggingOn ? 1 : 0;
        } else {
            return fail(c, "fmi2SetDebugLogging: unknown log category '%s'", cat);
        }
    }
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn) {
    fmi2CallbackAllocateMemory allocate = calloc;
    fmi2CallbackFreeMemory release = free;
    const char *name = (instanceName && instanceName[0]) ? instanceName : MODEL_NAME;
    Instance *c;

    (void)fmuResourceLocation; /* no resources */
    (void)visible;             /* no GUI */

    if (functions != NULL && functions->allocateMemory != NULL) {
        if (functions->freeMemory == NULL) {
            host_log(functions, name, "fmi2Instantiate: allocateMemory given without "
                     "freeMemory");
            return NULL;
        }
        allocate = functions->allocateMemory;
        release = functions->freeMemory;
    }
    if (fmuType != fmi2CoSimulation) {
        host_log(functions, name, "fmi2Instantiate: " MODEL_NAME " supports co-simulation "
                 "only");
        return NULL;
    }
    if (fmuGUID == NULL || strcmp(fmuGUID, MODEL_GUID) != 0) {
        host_log(functions, name, "fmi2Instantiate: GUID %s does not match the binary's %s",
                 fmuGUID ? fmuGUID : "(null)", MODEL_GUID);
        return NULL;
    }
#if ONE_INSTANCE_PER_PROCESS
    if (live_instance != NULL) {
        host_log(functions, name, "fmi2Instantiate: " MODEL_NAME " can be instantiated only "
                 "once per process (canBeInstantiatedOnlyOncePerProcess=\"true\") and "
                 "instance '%s' is alive: free it first, or run this one in another process",
                 live_instance->instanceName);
        return NULL;
    }
#endif

    c = (Instance *)allocate(1, sizeof(Instance));
    if (c == NULL) return NULL;
    c->instanceName = (char *)allocate(strlen(name) + 1, 1);
    c->model = allocate(1, MODEL_STATE_SIZE);
    if (c->instanceName == NULL || c->model == NULL) {
        if (c->instanceName) release(c->instanceName);
        if (c->model) release(c->model);
        release(c);
        return NULL;
    }
    strcpy(c->instanceName, name);
    c->logger = functions ? functions->logger : NULL;
    c->freeMemory = release;
    c->env = functions ? functions->componentEnvironment : NULL;
    c->logErrors = 1;               /* errors are reported by default ... */
    c->logCalls = loggingOn ? 1 : 0; /* ... call tracing only with loggingOn */
    set_defaults(c);
#if ONE_INSTANCE_PER_PROCESS
    live_instance = c;
#endif
    log_call(c, "fmi2Instantiate");
    return (fmi2Component)c;
}

void fmi2FreeInstance(fmi2Component comp) {
    Instance *c = (Instance *)comp;
    fmi2CallbackFreeMemory release;

    if (c == NULL) return;
    log_call(c, "fmi2FreeInstance");
#if ONE_INSTANCE_PER_PROCESS
    if (live_instance == c) live_instance = NULL;
#endif
    release = c->freeMemory;
    release(c->model);
    release(c->instanceName);
    release(c);
}

fmi2Status fmi2SetupExperiment(fmi2Component comp, fmi2Boolean toleranceDefined,
                               fmi2Real tolerance, fmi2Real startTime,
                               fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    Instance *c = (Instance *)comp;

    (void)toleranceDefined; /* discrete: no tolerance to honour */
    (void)tolerance;
    if (!check_call(c, "fmi2SetupExperiment", ST_INSTANTIATED)) return fmi2Error;
    if (!isfinite(startTime)) return fail(c, "fmi2SetupExperiment: startTime is not finite");
    if (stopTimeDefined && !(stopTime >= startTime)) {
        return fail(c, "fmi2SetupExperiment: stopTime %g < startTime %g", stopTime, startTime);
    }
    c->startTime = c->time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component comp) {
    Instance *c = (Instance *)comp;
    if (!check_call(c, "fmi2EnterInitializationMode", ST_INSTANTIATED)) return fmi2Error;
    c->state = ST_INIT;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component comp) {
    Instance *c = (Instance *)comp;
    char why[256];
    size_t i;

    if (!check_call(c, "fmi2ExitInitializationMode", ST_INIT)) return fmi2Error;
    if (model_configure(c->model, c->x, why, sizeof why) != 0) {
        return fail(c, "fmi2ExitInitializationMode: %s", why);
    }
    c->dirty = 0;
    model_reset(c->model);
    for (i = 0; i < N_VARS; i++) {
        if (VARS[i].causality == CAUSALITY_OUTPUT) c->x[i] = VARS[i].start;
    }
    c->steps = 0;
    c->time = c->startTime;
    c->state = ST_STEP;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component comp) {
    Instance *c = (Instance *)comp;
    if (!check_call(c, "fmi2Terminate", ST_STEP)) return fmi2Error;
    c->state = ST_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component comp) {
    Instance *c = (Instance *)comp;
    if (!check_call(c, "fmi2Reset", ST_ANY)) return fmi2Error;
    set_defaults(c);
    return fmi2OK;
}

/* --------------------------------------------------------- get/set values --- */

fmi2Status fmi2GetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[]) {
    Instance *c = (Instance *)comp;
    size_t i;

    if (!check_call(c, "fmi2GetReal", ST_GETTABLE)) return fmi2Error;
    if (!check_arrays(c, "fmi2GetReal", nvr, vr, value)) return fmi2Error;
    for (i = 0; i < nvr; i++) {
        long k = index_of(vr[i]);
        if (k < 0) return fail(c, "fmi2GetReal: no Real variable with value reference %u",
                               vr[i]);
        value[i] = c->x[k];
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[]) {
    Instance *c = (Instance *)comp;
    size_t i;

    if (!check_call(c, "fmi2SetReal", ST_SETTABLE)) return fmi2Error;
    if (!check_arrays(c, "fmi2SetReal", nvr, vr, value)) return fmi2Error;
    for (i = 0; i < nvr; i++) {
        long k = index_of(vr[i]);
        const VarInfo *v;
        if (k < 0) return fail(c, "fmi2SetReal: no Real variable with value reference %u",
                               vr[i]);
        v = &VARS[k];
        switch (v->causality) {
        case CAUSALITY_OUTPUT:
            return fail(c, "fmi2SetReal: %s is an output and cannot be set", v->name);
        case CAUSALITY_PARAMETER:
            if (!isfinite(value[i])) {
                return fail(c, "fmi2SetReal: parameter %s = %g is not finite", v->name,
                            value[i]);
            }
            if (v->has_min && (v->min_open ? !(value[i] > v->min) : !(value[i] >= v->min))) {
                return fail(c, "fmi2SetReal: parameter %s = %.17g must be %s %.17g", v->name,
                            value[i], v->min_open ? ">" : ">=", v->min);
            }
            c->dirty = 1;
            break;
        default: /* inputs: checked when a step uses them */
            break;
        }
        c->x[k] = value[i];
    }
    return fmi2OK;
}

/* Only Real variables: any other type's value reference is refused. */
#define NO_VARIABLES_OF_TYPE(fn, states, type, ctype, constness)                            \
    fmi2Status fn(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,            \
                  constness ctype value[]) {                                                \
        Instance *c = (Instance *)comp;                                                     \
        if (!check_call(c, #fn, states)) return fmi2Error;                                  \
        if (!check_arrays(c, #fn, nvr, vr, value)) return fmi2Error;                        \
        if (nvr > 0) {                                                                      \
            return fail(c, #fn ": no " type " variable with value reference %u", vr[0]);    \
        }                                                                                   \
        return fmi2OK;                                                                      \
    }

NO_VARIABLES_OF_TYPE(fmi2GetInteger, ST_GETTABLE, "Integer", fmi2Integer, )
NO_VARIABLES_OF_TYPE(fmi2GetBoolean, ST_GETTABLE, "Boolean", fmi2Boolean, )
NO_VARIABLES_OF_TYPE(fmi2GetString, ST_GETTABLE, "String", fmi2String, )
NO_VARIABLES_OF_TYPE(fmi2SetInteger, ST_SETTABLE, "Integer", fmi2Integer, const)
NO_VARIABLES_OF_TYPE(fmi2SetBoolean, ST_SETTABLE, "Boolean", fmi2Boolean, const)
NO_VARIABLES_OF_TYPE(fmi2SetString, ST_SETTABLE, "String", fmi2String, const)

/* ------------------------------------- FMU state (canGetAndSetFMUstate=false) --- */

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    (void)FMUstate;
    return unsupported(c, "fmi2GetFMUstate");
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    (void)FMUstate;
    return unsupported(c, "fmi2SetFMUstate");
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    (void)FMUstate;
    return unsupported(c, "fmi2FreeFMUstate");
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    (void)FMUstate;
    (void)size;
    return unsupported(c, "fmi2SerializedFMUstateSize");
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate,
                                 fmi2Byte serializedState[], size_t size) {
    (void)FMUstate;
    (void)serializedState;
    (void)size;
    return unsupported(c, "fmi2SerializeFMUstate");
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[],
                                   size_t size, fmi2FMUstate *FMUstate) {
    (void)serializedState;
    (void)size;
    (void)FMUstate;
    return unsupported(c, "fmi2DeSerializeFMUstate");
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[]) {
    (void)vUnknown_ref;
    (void)nUnknown;
    (void)vKnown_ref;
    (void)nKnown;
    (void)dvKnown;
    (void)dvUnknown;
    return unsupported(c, "fmi2GetDirectionalDerivative");
}

/* ------------------------------------------------------------ co-simulation --- */

/* canInterpolateInputs is false and maxOutputDerivativeOrder 0. */
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                       size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[]) {
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    return unsupported(c, "fmi2SetRealInputDerivatives");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[],
                                        fmi2Real value[]) {
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    return unsupported(c, "fmi2GetRealOutputDerivatives");
}

fmi2Status fmi2DoStep(fmi2Component comp, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    Instance *c = (Instance *)comp;
    const fmi2Real t = currentCommunicationPoint, h = communicationStepSize;
    char why[256];
    size_t i;

    (void)noSetFMUStatePriorToCurrentPoint; /* no FMU state to discard */
    if (!check_call(c, "fmi2DoStep", ST_STEP)) return fmi2Error;
    if (!isfinite(t)) return fail(c, "fmi2DoStep: currentCommunicationPoint is not finite");
    if (!isfinite(h) || !(h > 0.0)) {
        return fail(c, "fmi2DoStep: communicationStepSize %g s must be finite and > 0", h);
    }
#ifdef FIXED_STEP
    if (fabs(h - FIXED_STEP) > 1e-9 * FIXED_STEP) {
        return fail(c, "fmi2DoStep: communicationStepSize %.15g s is not " MODEL_NAME "'s "
                    "fixed step %.15g s (canHandleVariableCommunicationStepSize=\"false\")",
                    h, FIXED_STEP);
    }
#endif
    if (fabs(t - c->time) > 1e-9 * (1.0 + fabs(c->time))) {
        return fail(c, "fmi2DoStep: currentCommunicationPoint %.15g s is not where the last "
                    "step ended (%.15g s)", t, c->time);
    }
    if (c->dirty) {
        if (model_configure(c->model, c->x, why, sizeof why) != 0) {
            return fail(c, "fmi2DoStep at t = %g s: %s", t, why);
        }
        c->dirty = 0;
    }
    for (i = 0; i < N_VARS; i++) {
        if (VARS[i].causality == CAUSALITY_INPUT && !isfinite(c->x[i])) {
            return fail(c, "fmi2DoStep at t = %g s: input %s = %g is not finite", t,
                        VARS[i].name, c->x[i]);
        }
    }
    if (model_step(c->model, c->x, why, sizeof why) != 0) {
        return fail(c, "fmi2DoStep at t = %g s: %s", t, why);
    }
    c->steps++;
#ifdef FIXED_STEP
    c->time = c->startTime + (double)c->steps * FIXED_STEP; /* integer ticks */
#else
    c->time = t + h;
#endif
    return fmi2OK;
}

/* fmi2DoStep never returns fmi2Pending, so there is never a step to cancel. */
fmi2Status fmi2CancelStep(fmi2Component c) { return unsupported(c, "fmi2CancelStep"); }

/* ------------------------------------------------------------- slave status --- */

/* The status functions only have meaning after fmi2Pending, which never happens; they
 * answer fmi2Discard (status not available) except for the two that always have one. */
static fmi2Status status_unavailable(Instance *c, const char *fn, fmi2StatusKind s) {
    if (c->logErrors && c->logger != NULL) {
        char msg[128];
        snprintf(msg, sizeof msg, "%s: status kind %d not available", fn, (int)s);
        c->logger(c->env, c->instanceName, fmi2Discard, LOG_CAT_ERROR, msg);
    }
    return fmi2Discard;
}

fmi2Status fmi2GetStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Status *value) {
    Instance *c = (Instance *)comp;
    if (!check_call(c, "fmi2GetStatus", ST_STATUS)) return fmi2Error;
    (void)value;
    return status_unavailable(c, "fmi2GetStatus", s);
}

fmi2Status fmi2GetRealStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Real *value) {
    Instance *c = (Instance *)comp;
    if (!check_call(c, "fmi2GetRealStatus", ST_STATUS)) return fmi2Error;
    if (s == fmi2LastSuccessfulTime && value != NULL) {
        *value = c->time;
        return fmi2OK;
    }
    return status_unavailable(c, "fmi2GetRealStatus", s);
}

fmi2Status fmi2GetIntegerStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Integer *value) {
    Instance *c = (Instance *)comp;
    if (!check_call(c, "fmi2GetIntegerStatus", ST_STATUS)) return fmi2Error;
    (void)value;
    return status_unavailable(c, "fmi2GetIntegerStatus", s);
}

fmi2Status fmi2GetBooleanStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Boolean *value) {
    Instance *c = (Instance *)comp;
    if (!check_call(c, "fmi2GetBooleanStatus", ST_STATUS)) return fmi2Error;
    if (s == fmi2Terminated && value != NULL) {
        *value = fmi2False; /* the slave never asks to end the simulation */
        return fmi2OK;
    }
    return status_unavailable(c, "fmi2GetBooleanStatus", s);
}

fmi2Status fmi2GetStringStatus(fmi2Component comp, const fmi2StatusKind s, fmi2String *value) {
    Instance *c = (Instance *)comp;
    if (!check_call(c, "fmi2GetStringStatus", ST_STATUS)) return fmi2Error;
    (void)value;
    return status_unavailable(c, "fmi2GetStringStatus", s);
}
