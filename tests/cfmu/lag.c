/*
 * Lag: FMI 2.0 co-simulation test FMU, a first-order lag
 *
 *     y' = (K*u - y) / T,   y(start) = y0
 *
 * integrated exactly over each communication step with u held:
 *
 *     y <- K*u + (y - K*u) * exp(-h/T)
 *
 * plus an Integer output `steps` counting successful fmi2DoStep calls.
 *
 * The value references (VR_*), start values (START_*), GUID and log categories come
 * from lag_vars.h, which tests/cfmu/build_lag.py generates from the same table it
 * writes modelDescription.xml from.  Build with build_lag.build_lag_fmu().
 *
 * Every instance is allocated separately (the host's allocateMemory/freeMemory, or
 * calloc/free if the host gives none), so any number of instances can coexist.
 */

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "lag_vars.h"

/* ---------------------------------------------------------------- instance --- */

/* FMI 2.0 co-simulation states, as bit flags so that a call can list where it is legal */
typedef enum {
    ST_INSTANTIATED = 1u << 0,
    ST_INIT = 1u << 1,       /* initialization mode */
    ST_STEP = 1u << 2,       /* slave initialized: stepComplete */
    ST_TERMINATED = 1u << 3,
    ST_ERROR = 1u << 4
} LagState;

#define ST_ANY (ST_INSTANTIATED | ST_INIT | ST_STEP | ST_TERMINATED | ST_ERROR)
#define ST_GETTABLE (ST_INIT | ST_STEP | ST_TERMINATED | ST_ERROR)
#define ST_SETTABLE (ST_INSTANTIATED | ST_INIT | ST_STEP)

static const char *const LOG_CATEGORIES[] = {LOG_CAT_ALL};
#define N_LOG_CATEGORIES (sizeof LOG_CATEGORIES / sizeof LOG_CATEGORIES[0])

typedef struct {
    /* host */
    char *instanceName;
    fmi2CallbackLogger logger;
    fmi2CallbackFreeMemory freeMemory;
    fmi2ComponentEnvironment env;
    int logCategory[N_LOG_CATEGORIES]; /* per category: forward to the logger? */
    int debugLogging;                  /* loggingOn from fmi2Instantiate */

    /* model */
    LagState state;
    fmi2Real time;
    fmi2Real u, y, K, T, y0;
    fmi2Integer steps;
} Lag;

static void set_defaults(Lag *c) {
    c->state = ST_INSTANTIATED;
    c->time = 0.0;
    c->u = START_U;
    c->K = START_K;
    c->T = START_T;
    c->y0 = START_Y0;
    c->y = c->y0;
    c->steps = 0;
}

/* ----------------------------------------------------------------- logging --- */

static int category_index(const char *category) {
    size_t i;
    for (i = 0; i < N_LOG_CATEGORIES; i++) {
        if (strcmp(LOG_CATEGORIES[i], category) == 0) return (int)i;
    }
    return -1;
}

/* Format the message here and double every '%' so that a host which treats the message
 * as a printf format (the FMI logger is variadic) prints it verbatim. */
static void log_msg(const Lag *c, fmi2Status status, const char *category,
                    const char *fmt, ...) {
    char raw[512], escaped[1024];
    size_t i, j;
    int k = category_index(category);
    va_list ap;

    if (c == NULL || c->logger == NULL || k < 0 || !c->logCategory[k]) return;
    va_start(ap, fmt);
    vsnprintf(raw, sizeof raw, fmt, ap);
    va_end(ap);
    for (i = 0, j = 0; raw[i] != '\0' && j + 2 < sizeof escaped; i++) {
        if (raw[i] == '%') escaped[j++] = '%';
        escaped[j++] = raw[i];
    }
    escaped[j] = '\0';
    c->logger(c->env, c->instanceName, status, category, escaped);
}

#define LOG_CALL(c, fn) log_msg((c), fmi2OK, LOG_CAT_CALLS, "%s", (fn))

/* Log an error, put the instance into the error state, and return fmi2Error. */
static fmi2Status fail(Lag *c, const char *fmt, ...) {
    char msg[512];
    va_list ap;

    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    log_msg(c, fmi2Error, LOG_CAT_ERROR, "%s", msg);
    c->state = ST_ERROR;
    return fmi2Error;
}

static const char *state_name(LagState s) {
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
static int check_call(Lag *c, const char *fn, unsigned allowed) {
    if (c == NULL) return 0;
    LOG_CALL(c, fn);
    if (!(c->state & allowed)) {
        fail(c, "%s: illegal call in state '%s'", fn, state_name(c->state));
        return 0;
    }
    return 1;
}

/* The vr/value arrays may only be NULL when nvr is 0. */
static int check_arrays(Lag *c, const char *fn, size_t nvr, const void *vr, const void *value) {
    if (nvr > 0 && (vr == NULL || value == NULL)) {
        fail(c, "%s: NULL array argument with nvr = %zu", fn, nvr);
        return 0;
    }
    return 1;
}

/* Not supported by this FMU (the capability flag is false): reported as fmi2Error, but
 * the instance stays usable since a conforming host should never make these calls. */
static fmi2Status unsupported(fmi2Component comp, const char *fn) {
    Lag *c = (Lag *)comp;
    if (c == NULL) return fmi2Error;
    LOG_CALL(c, fn);
    log_msg(c, fmi2Error, LOG_CAT_ERROR, "%s: not supported by this FMU", fn);
    return fmi2Error;
}

/* ------------------------------------------------------ common functions --- */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component comp, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    Lag *c = (Lag *)comp;
    size_t i;

    if (!check_call(c, "fmi2SetDebugLogging", ST_ANY)) return fmi2Error;
    if (nCategories == 0) {
        for (i = 0; i < N_LOG_CATEGORIES; i++) c->logCategory[i] = loggingOn ? 1 : 0;
        return fmi2OK;
    }
    if (categories == NULL) return fail(c, "fmi2SetDebugLogging: categories is NULL");
    for (i = 0; i < nCategories; i++) {
        int k = categories[i] ? category_index(categories[i]) : -1;
        if (k < 0) {
            return fail(c, "fmi2SetDebugLogging: unknown log category '%s'",
                        categories[i] ? categories[i] : "(null)");
        }
        c->logCategory[k] = loggingOn ? 1 : 0;
    }
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn) {
    fmi2CallbackAllocateMemory allocate = calloc;
    fmi2CallbackFreeMemory release = free;
    fmi2CallbackLogger logger = functions ? functions->logger : NULL;
    const char *name = (instanceName && instanceName[0]) ? instanceName : "Lag";
    Lag *c;
    size_t i;

    (void)fmuResourceLocation; /* no resources */
    (void)visible;             /* no GUI */

    if (functions != NULL && functions->allocateMemory != NULL) {
        if (functions->freeMemory == NULL) {
            if (logger) logger(functions->componentEnvironment, name, fmi2Error, LOG_CAT_ERROR,
                               "fmi2Instantiate: allocateMemory given without freeMemory");
            return NULL;
        }
        allocate = functions->allocateMemory;
        release = functions->freeMemory;
    }
    if (fmuType != fmi2CoSimulation) {
        if (logger) logger(functions->componentEnvironment, name, fmi2Error, LOG_CAT_ERROR,
                           "fmi2Instantiate: Lag supports co-simulation only");
        return NULL;
    }
    if (fmuGUID == NULL || strcmp(fmuGUID, LAG_GUID) != 0) {
        if (logger) logger(functions->componentEnvironment, name, fmi2Error, LOG_CAT_ERROR,
                           "fmi2Instantiate: GUID does not match the binary");
        return NULL;
    }

    c = (Lag *)allocate(1, sizeof(Lag));
    if (c == NULL) return NULL;
    c->instanceName = (char *)allocate(strlen(name) + 1, 1);
    if (c->instanceName == NULL) {
        release(c);
        return NULL;
    }
    strcpy(c->instanceName, name);
    c->logger = logger;
    c->freeMemory = release;
    c->env = functions ? functions->componentEnvironment : NULL;
    c->debugLogging = loggingOn ? 1 : 0;
    for (i = 0; i < N_LOG_CATEGORIES; i++) {
        /* errors and warnings are reported by default; call tracing only with loggingOn */
        c->logCategory[i] = strcmp(LOG_CATEGORIES[i], LOG_CAT_CALLS) == 0 ? c->debugLogging : 1;
    }
    set_defaults(c);
    LOG_CALL(c, "fmi2Instantiate");
    return (fmi2Component)c;
}

void fmi2FreeInstance(fmi2Component comp) {
    Lag *c = (Lag *)comp;
    fmi2CallbackFreeMemory release;

    if (c == NULL) return;
    LOG_CALL(c, "fmi2FreeInstance");
    release = c->freeMemory;
    release(c->instanceName);
    release(c);
}

fmi2Status fmi2SetupExperiment(fmi2Component comp, fmi2Boolean toleranceDefined,
                               fmi2Real tolerance, fmi2Real startTime,
                               fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    Lag *c = (Lag *)comp;

    (void)toleranceDefined; /* exact integration: no tolerance to honour */
    (void)tolerance;
    if (!check_call(c, "fmi2SetupExperiment", ST_INSTANTIATED)) return fmi2Error;
    if (!isfinite(startTime)) return fail(c, "fmi2SetupExperiment: startTime is not finite");
    if (stopTimeDefined && !(stopTime >= startTime)) {
        return fail(c, "fmi2SetupExperiment: stopTime %g < startTime %g", stopTime, startTime);
    }
    c->time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component comp) {
    Lag *c = (Lag *)comp;
    if (!check_call(c, "fmi2EnterInitializationMode", ST_INSTANTIATED)) return fmi2Error;
    c->state = ST_INIT;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component comp) {
    Lag *c = (Lag *)comp;
    if (!check_call(c, "fmi2ExitInitializationMode", ST_INIT)) return fmi2Error;
    c->y = c->y0;
    c->steps = 0;
    c->state = ST_STEP;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component comp) {
    Lag *c = (Lag *)comp;
    if (!check_call(c, "fmi2Terminate", ST_STEP)) return fmi2Error;
    c->state = ST_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component comp) {
    Lag *c = (Lag *)comp;
    if (!check_call(c, "fmi2Reset", ST_ANY)) return fmi2Error;
    set_defaults(c);
    return fmi2OK;
}

/* --------------------------------------------------------- get/set values --- */

fmi2Status fmi2GetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[]) {
    Lag *c = (Lag *)comp;
    size_t i;

    if (!check_call(c, "fmi2GetReal", ST_GETTABLE)) return fmi2Error;
    if (!check_arrays(c, "fmi2GetReal", nvr, vr, value)) return fmi2Error;
    for (i = 0; i < nvr; i++) {
        switch (vr[i]) {
        case VR_U: value[i] = c->u; break;
        /* in initialization mode y is calculated from the current y0 */
        case VR_Y: value[i] = c->state == ST_INIT ? c->y0 : c->y; break;
        case VR_K: value[i] = c->K; break;
        case VR_T: value[i] = c->T; break;
        case VR_Y0: value[i] = c->y0; break;
        default: return fail(c, "fmi2GetReal: no Real variable with value reference %u", vr[i]);
        }
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[]) {
    Lag *c = (Lag *)comp;
    size_t i;

    if (!check_call(c, "fmi2GetInteger", ST_GETTABLE)) return fmi2Error;
    if (!check_arrays(c, "fmi2GetInteger", nvr, vr, value)) return fmi2Error;
    for (i = 0; i < nvr; i++) {
        switch (vr[i]) {
        case VR_STEPS: value[i] = c->steps; break;
        default:
            return fail(c, "fmi2GetInteger: no Integer variable with value reference %u", vr[i]);
        }
    }
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[]) {
    Lag *c = (Lag *)comp;
    if (!check_call(c, "fmi2GetBoolean", ST_GETTABLE)) return fmi2Error;
    if (!check_arrays(c, "fmi2GetBoolean", nvr, vr, value)) return fmi2Error;
    if (nvr > 0) return fail(c, "fmi2GetBoolean: no Boolean variable with value reference %u",
                             vr[0]);
    return fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[]) {
    Lag *c = (Lag *)comp;
    if (!check_call(c, "fmi2GetString", ST_GETTABLE)) return fmi2Error;
    if (!check_arrays(c, "fmi2GetString", nvr, vr, value)) return fmi2Error;
    if (nvr > 0) return fail(c, "fmi2GetString: no String variable with value reference %u",
                             vr[0]);
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[]) {
    Lag *c = (Lag *)comp;
    size_t i;

    if (!check_call(c, "fmi2SetReal", ST_SETTABLE)) return fmi2Error;
    if (!check_arrays(c, "fmi2SetReal", nvr, vr, value)) return fmi2Error;
    for (i = 0; i < nvr; i++) {
        switch (vr[i]) {
        case VR_U: c->u = value[i]; break;  /* input */
        case VR_K: c->K = value[i]; break;  /* tunable parameter */
        case VR_T:                           /* fixed parameters: until initialization ends */
        case VR_Y0:
            if (c->state == ST_STEP) {
                return fail(c, "fmi2SetReal: %s is a fixed parameter and cannot be set after "
                            "initialization", vr[i] == VR_T ? "T" : "y0");
            }
            if (vr[i] == VR_T) c->T = value[i]; else c->y0 = value[i];
            break;
        case VR_Y: return fail(c, "fmi2SetReal: y is a calculated output and cannot be set");
        default: return fail(c, "fmi2SetReal: no Real variable with value reference %u", vr[i]);
        }
    }
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[]) {
    Lag *c = (Lag *)comp;
    if (!check_call(c, "fmi2SetInteger", ST_SETTABLE)) return fmi2Error;
    if (!check_arrays(c, "fmi2SetInteger", nvr, vr, value)) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    if (vr[0] == VR_STEPS) {
        return fail(c, "fmi2SetInteger: steps is a calculated output and cannot be set");
    }
    return fail(c, "fmi2SetInteger: no Integer variable with value reference %u", vr[0]);
}

fmi2Status fmi2SetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[]) {
    Lag *c = (Lag *)comp;
    if (!check_call(c, "fmi2SetBoolean", ST_SETTABLE)) return fmi2Error;
    if (!check_arrays(c, "fmi2SetBoolean", nvr, vr, value)) return fmi2Error;
    if (nvr > 0) return fail(c, "fmi2SetBoolean: no Boolean variable with value reference %u",
                             vr[0]);
    return fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[]) {
    Lag *c = (Lag *)comp;
    if (!check_call(c, "fmi2SetString", ST_SETTABLE)) return fmi2Error;
    if (!check_arrays(c, "fmi2SetString", nvr, vr, value)) return fmi2Error;
    if (nvr > 0) return fail(c, "fmi2SetString: no String variable with value reference %u",
                             vr[0]);
    return fmi2OK;
}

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

/* -------------------------- derivatives (providesDirectionalDerivative=false) --- */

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

/* canInterpolateInputs is false: u is held constant over each step. */
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                       size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[]) {
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    return unsupported(c, "fmi2SetRealInputDerivatives");
}

/* d^n y/dt^n at the current communication point with u held:
 * y' = (K*u - y)/T and y^(n) = (-1/T)^(n-1) * y'. */
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component comp, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[],
                                        fmi2Real value[]) {
    Lag *c = (Lag *)comp;
    size_t i;

    if (!check_call(c, "fmi2GetRealOutputDerivatives", ST_STEP | ST_TERMINATED | ST_ERROR)) {
        return fmi2Error;
    }
    if (!check_arrays(c, "fmi2GetRealOutputDerivatives", nvr, vr, value)) return fmi2Error;
    if (nvr > 0 && order == NULL) return fail(c, "fmi2GetRealOutputDerivatives: order is NULL");
    if (!(c->T > 0.0)) return fail(c, "fmi2GetRealOutputDerivatives: T = %g is not > 0", c->T);
    for (i = 0; i < nvr; i++) {
        fmi2Real d;
        fmi2Integer n;
        if (vr[i] != VR_Y) {
            return fail(c, "fmi2GetRealOutputDerivatives: value reference %u is not a Real "
                        "output", vr[i]);
        }
        if (order[i] < 1) {
            return fail(c, "fmi2GetRealOutputDerivatives: order %d < 1", (int)order[i]);
        }
        d = (c->K * c->u - c->y) / c->T;
        for (n = 1; n < order[i]; n++) d *= -1.0 / c->T;
        value[i] = d;
    }
    return fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component comp, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    Lag *c = (Lag *)comp;
    const fmi2Real t = currentCommunicationPoint, h = communicationStepSize;
    fmi2Real target, y;

    (void)noSetFMUStatePriorToCurrentPoint; /* no FMU state to discard */
    if (!check_call(c, "fmi2DoStep", ST_STEP)) return fmi2Error;
    if (!isfinite(t)) return fail(c, "fmi2DoStep: currentCommunicationPoint is not finite");
    if (!isfinite(h) || !(h > 0.0)) {
        return fail(c, "fmi2DoStep: communicationStepSize %g must be finite and > 0", h);
    }
    if (!isfinite(c->T) || !(c->T > 0.0)) {
        return fail(c, "fmi2DoStep: time constant T = %g must be finite and > 0", c->T);
    }
    if (!isfinite(c->K)) return fail(c, "fmi2DoStep: gain K = %g is not finite", c->K);
    if (!isfinite(c->u)) return fail(c, "fmi2DoStep: input u = %g is not finite", c->u);
    if (!isfinite(c->y)) return fail(c, "fmi2DoStep: state y = %g is not finite", c->y);

    target = c->K * c->u;
    y = target + (c->y - target) * exp(-h / c->T);
    if (!isfinite(y)) return fail(c, "fmi2DoStep: y overflowed (K*u = %g)", target);
    c->y = y;
    c->time = t + h;
    c->steps++;
    return fmi2OK;
}

/* fmi2DoStep never returns fmi2Pending, so there is never a step to cancel. */
fmi2Status fmi2CancelStep(fmi2Component c) { return unsupported(c, "fmi2CancelStep"); }

/* ------------------------------------------------------------- slave status --- */

/* fmi2DoStepStatus and fmi2PendingStatus only have meaning after fmi2Pending, which
 * this FMU never returns: they are answered with fmi2Discard (status not available). */
static fmi2Status status_unavailable(Lag *c, const char *fn, fmi2StatusKind s) {
    log_msg(c, fmi2Discard, LOG_CAT_WARNING, "%s: status kind %d not available", fn, (int)s);
    return fmi2Discard;
}

#define ST_STATUS (ST_STEP | ST_TERMINATED | ST_ERROR)

fmi2Status fmi2GetStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Status *value) {
    Lag *c = (Lag *)comp;
    if (!check_call(c, "fmi2GetStatus", ST_STATUS)) return fmi2Error;
    (void)value;
    return status_unavailable(c, "fmi2GetStatus", s);
}

fmi2Status fmi2GetRealStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Real *value) {
    Lag *c = (Lag *)comp;
    if (!check_call(c, "fmi2GetRealStatus", ST_STATUS)) return fmi2Error;
    if (s == fmi2LastSuccessfulTime && value != NULL) {
        *value = c->time;
        return fmi2OK;
    }
    return status_unavailable(c, "fmi2GetRealStatus", s);
}

fmi2Status fmi2GetIntegerStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Integer *value) {
    Lag *c = (Lag *)comp;
    if (!check_call(c, "fmi2GetIntegerStatus", ST_STATUS)) return fmi2Error;
    (void)value;
    return status_unavailable(c, "fmi2GetIntegerStatus", s);
}

fmi2Status fmi2GetBooleanStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Boolean *value) {
    Lag *c = (Lag *)comp;
    if (!check_call(c, "fmi2GetBooleanStatus", ST_STATUS)) return fmi2Error;
    if (s == fmi2Terminated && value != NULL) {
        *value = fmi2False; /* the slave never asks to end the simulation */
        return fmi2OK;
    }
    return status_unavailable(c, "fmi2GetBooleanStatus", s);
}

fmi2Status fmi2GetStringStatus(fmi2Component comp, const fmi2StatusKind s, fmi2String *value) {
    Lag *c = (Lag *)comp;
    if (!check_call(c, "fmi2GetStringStatus", ST_STATUS)) return fmi2Error;
    (void)value;
    return status_unavailable(c, "fmi2GetStringStatus", s);
}
