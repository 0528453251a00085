/*
 * fmu_shim.c - the FMI 2.0 co-simulation entry points of a maglev-cosim FMU.
 *
 * build_fmus.py compiles this into binaries/linux64/<modelIdentifier>.so and puts
 * PythonFMU 0.7.0's own library beside it as pythonfmu-export.so.  Every fmi2 call
 * is forwarded to PythonFMU; the shim adds what PythonFMU lacks:
 *
 *  - Hosts that are not Python processes: PythonFMU's library does not link
 *    libpython.  The shim loads libpython with RTLD_GLOBAL (so the interpreter's
 *    own extension modules, such as math, find its symbols even when the host
 *    loaded this library with RTLD_LOCAL), and starts the interpreter with its
 *    home set to the prefix of the libpython actually loaded (not to whatever
 *    python3 is on PATH).  In a Python host it uses that host's interpreter.
 *  - Error status: PythonFMU turns a Python exception into fmi2Fatal and then
 *    reuses freed objects, so the Python wrappers never raise; they log an
 *    error instead.  The shim counts the error messages logged during a call
 *    and returns fmi2Error for that call.
 *  - Memory: PythonFMU leaks about a kilobyte and a half at every fmi2Instantiate
 *    (it compiles the entry module again and keeps strings) and some at every
 *    fmi2Reset.  A freed instance is reset in place by the Python wrapper (an
 *    fmi2SetInteger on the reserved RESET_VR) and kept in a pool for the next
 *    fmi2Instantiate of the same resources; fmi2Reset does the same.
 *  - The PythonFMU library is never unloaded: its interpreter worker thread
 *    would outlive its code.
 *
 * Compile-time definitions: SHIM_LIBPYTHON (absolute path of the build's
 * libpython), SHIM_LIBPYTHON_SONAME, SHIM_PYTHON_DIR (e.g. "python3.11").
 */
#define _GNU_SOURCE
#include <Python.h>
#include <dlfcn.h>
#include <limits.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "fmi2Functions.h"

#ifndef SHIM_LIBPYTHON
#define SHIM_LIBPYTHON ""
#endif
#ifndef SHIM_LIBPYTHON_SONAME
#define SHIM_LIBPYTHON_SONAME "libpython3.so"
#endif
#ifndef SHIM_PYTHON_DIR
#define SHIM_PYTHON_DIR "python3"
#endif
#define INNER_NAME "pythonfmu-export.so"
/* fmi2SetInteger on this value reference resets the Python object in place (see
   fmi_slave.py, RESET_VR): PythonFMU's own fmi2Reset leaks memory every time */
#define RESET_VR ((fmi2ValueReference)0x7FFFFFFF)

/* ------------------------------------------------------------ PythonFMU's API */
typedef struct {
    fmi2InstantiateTYPE *Instantiate;
    fmi2FreeInstanceTYPE *FreeInstance;
    fmi2SetDebugLoggingTYPE *SetDebugLogging;
    fmi2SetupExperimentTYPE *SetupExperiment;
    fmi2EnterInitializationModeTYPE *EnterInitializationMode;
    fmi2ExitInitializationModeTYPE *ExitInitializationMode;
    fmi2TerminateTYPE *Terminate;
    fmi2ResetTYPE *Reset;
    fmi2GetRealTYPE *GetReal;
    fmi2GetIntegerTYPE *GetInteger;
    fmi2GetBooleanTYPE *GetBoolean;
    fmi2GetStringTYPE *GetString;
    fmi2SetRealTYPE *SetReal;
    fmi2SetIntegerTYPE *SetInteger;
    fmi2SetBooleanTYPE *SetBoolean;
    fmi2SetStringTYPE *SetString;
    fmi2GetFMUstateTYPE *GetFMUstate;
    fmi2SetFMUstateTYPE *SetFMUstate;
    fmi2FreeFMUstateTYPE *FreeFMUstate;
    fmi2SerializedFMUstateSizeTYPE *SerializedFMUstateSize;
    fmi2SerializeFMUstateTYPE *SerializeFMUstate;
    fmi2DeSerializeFMUstateTYPE *DeSerializeFMUstate;
    fmi2DoStepTYPE *DoStep;
    fmi2CancelStepTYPE *CancelStep;
    fmi2GetStatusTYPE *GetStatus;
    fmi2GetRealStatusTYPE *GetRealStatus;
    fmi2GetIntegerStatusTYPE *GetIntegerStatus;
    fmi2GetBooleanStatusTYPE *GetBooleanStatus;
    fmi2GetStringStatusTYPE *GetStringStatus;
} Inner;

static Inner inner;
static int inner_loaded = 0;
static pthread_mutex_t lock = PTHREAD_MUTEX_INITIALIZER;

/* ------------------------------------------------------------------ instances */
typedef struct Shim {
    fmi2Component inner;
    char *name;
    char *resources;
    char *guid;
    fmi2Real last_time;          /* end of the last successful doStep, for fmi2GetRealStatus */
    fmi2CallbackFunctions host;  /* the host's callbacks */
    fmi2CallbackFunctions mine;  /* ours, given to PythonFMU: logger with env = this */
    int errors;                  /* error messages the Python side logged so far */
    int fatal;                   /* PythonFMU failed hard: never call it again */
    int logging_on;
    int n_categories;
    char **categories;
    struct Shim *next;           /* in the pool */
} Shim;

static Shim *pool = NULL;

static void host_log(Shim *s, fmi2Status status, const char *category, const char *fmt, ...)
{
    char buf[2048];
    va_list ap;
    if (s == NULL || s->host.logger == NULL) return;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    s->host.logger(s->host.componentEnvironment, s->name ? s->name : "", status, category,
                   "%s", buf);
}

static int category_enabled(const Shim *s, const char *category)
{
    int k;
    if (s->n_categories == 0) return 1;
    for (k = 0; k < s->n_categories; k++)
        if (category && strcmp(s->categories[k], category) == 0) return 1;
    return 0;
}

/* PythonFMU's messages come here: count the errors, pass them on to the host.
   Errors and warnings always reach the host; the rest when it asked for logging. */
static void shim_logger(fmi2ComponentEnvironment env, fmi2String instanceName,
                        fmi2Status status, fmi2String category, fmi2String message, ...)
{
    Shim *s = (Shim *)env;
    char buf[4096];
    (void)instanceName;
    if (s == NULL) return;
    /* PythonFMU passes its text as the format, with no arguments: take it as text, so
       a '%' in a message (its exception texts are not escaped) cannot read varargs */
    snprintf(buf, sizeof buf, "%s", message ? message : "");
    if (status >= fmi2Error) s->errors++;
    if (status >= fmi2Warning || (s->logging_on && category_enabled(s, category)))
        host_log(s, status, category ? category : "logAll", "%s", buf);
}

/* ------------------------------------------------------------- interpreter */
static int exists(const char *path)
{
    return access(path, F_OK) == 0;
}

/* The prefix of the libpython loaded: the directory above the one holding
   lib/<pythonX.Y>/os.py, searched upwards from the library's own directory. */
static int python_prefix(void *symbol, char *out, size_t n)
{
    Dl_info info;
    char dir[PATH_MAX], probe[PATH_MAX + 64];
    int up;
    if (!dladdr(symbol, &info) || info.dli_fname == NULL) return 0;
    if (realpath(info.dli_fname, dir) == NULL) snprintf(dir, sizeof dir, "%s", info.dli_fname);
    for (up = 0; up < 4; up++) {
        char *slash = strrchr(dir, '/');
        if (slash == NULL) return 0;
        *slash = '\0';
        snprintf(probe, sizeof probe, "%s/lib/%s/os.py", dir[0] ? dir : "", SHIM_PYTHON_DIR);
        if (exists(probe)) {
            snprintf(out, n, "%s", dir[0] ? dir : "/");
            return 1;
        }
    }
    return 0;
}

typedef int (*IsInitialized_t)(void);

static int ensure_python(Shim *s)
{
    IsInitialized_t is_init = (IsInitialized_t)dlsym(RTLD_DEFAULT, "Py_IsInitialized");
    void *lib = NULL;
    char prefix[PATH_MAX];
    if (is_init == NULL) {
        /* no Python in this process yet: load one, globally */
        if (SHIM_LIBPYTHON[0] && exists(SHIM_LIBPYTHON))
            lib = dlopen(SHIM_LIBPYTHON, RTLD_NOW | RTLD_GLOBAL);
        if (lib == NULL) lib = dlopen(SHIM_LIBPYTHON_SONAME, RTLD_NOW | RTLD_GLOBAL);
        if (lib == NULL) {
            host_log(s, fmi2Error, "logStatusError",
                     "cannot load the Python library (%s or %s): %s; this FMU needs a "
                     "Python %s shared library", SHIM_LIBPYTHON, SHIM_LIBPYTHON_SONAME,
                     dlerror(), SHIM_PYTHON_DIR + 6);
            return 0;
        }
        is_init = (IsInitialized_t)dlsym(lib, "Py_IsInitialized");
    }
    if (is_init == NULL) return 0;
    if (!is_init()) {
        void (*init_config)(PyConfig *) = dlsym(RTLD_DEFAULT, "PyConfig_InitIsolatedConfig");
        PyStatus (*set_string)(PyConfig *, wchar_t **, const char *) =
            dlsym(RTLD_DEFAULT, "PyConfig_SetBytesString");
        PyStatus (*init_from)(const PyConfig *) = dlsym(RTLD_DEFAULT, "Py_InitializeFromConfig");
        int (*is_error)(PyStatus) = dlsym(RTLD_DEFAULT, "PyStatus_Exception");
        void (*clear)(PyConfig *) = dlsym(RTLD_DEFAULT, "PyConfig_Clear");
        PyThreadState *(*save_thread)(void) = dlsym(RTLD_DEFAULT, "PyEval_SaveThread");
        PyConfig config;
        PyStatus st;
        if (!init_config || !set_string || !init_from || !is_error || !clear || !save_thread) {
            host_log(s, fmi2Error, "logStatusError", "the Python library lacks the "
                     "PyConfig API (Python >= 3.8 is needed)");
            return 0;
        }
        init_config(&config);
        config.install_signal_handlers = 0; /* the host's signals stay the host's */
        if (python_prefix((void *)is_init, prefix, sizeof prefix)) {
            st = set_string(&config, &config.home, prefix);
            if (is_error(st)) {
                clear(&config);
                return 0;
            }
        }
        st = init_from(&config);
        clear(&config);
        if (is_error(st)) {
            host_log(s, fmi2Error, "logStatusError", "starting Python failed: %s",
                     st.err_msg ? st.err_msg : "(no message)");
            return 0;
        }
        save_thread(); /* PythonFMU takes the GIL itself in every call */
    }
    return 1;
}

static int load_inner(Shim *s)
{
    Dl_info info;
    char path[PATH_MAX];
    void *h;
    char *slash;
    if (inner_loaded) return 1;
    if (!dladdr((void *)&load_inner, &info) || info.dli_fname == NULL) return 0;
    snprintf(path, sizeof path, "%s", info.dli_fname);
    slash = strrchr(path, '/');
    if (slash == NULL) return 0;
    snprintf(slash + 1, sizeof path - (size_t)(slash + 1 - path), "%s", INNER_NAME);
    /* never closed: its interpreter worker thread must not outlive its code */
    h = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (h == NULL) {
        host_log(s, fmi2Error, "logStatusError", "cannot load %s: %s", path, dlerror());
        return 0;
    }
#define LOAD(f)                                                                  \
    if ((*(void **)&inner.f = dlsym(h, "fmi2" #f)) == NULL) {                    \
        host_log(s, fmi2Error, "logStatusError", "%s lacks fmi2" #f, path);       \
        return 0;                                                                \
    }
    LOAD(Instantiate) LOAD(FreeInstance) LOAD(SetDebugLogging) LOAD(SetupExperiment)
    LOAD(EnterInitializationMode) LOAD(ExitInitializationMode) LOAD(Terminate) LOAD(Reset)
    LOAD(GetReal) LOAD(GetInteger) LOAD(GetBoolean) LOAD(GetString)
    LOAD(SetReal) LOAD(SetInteger) LOAD(SetBoolean) LOAD(SetString)
    LOAD(GetFMUstate) LOAD(SetFMUstate) LOAD(FreeFMUstate) LOAD(SerializedFMUstateSize)
    LOAD(SerializeFMUstate) LOAD(DeSerializeFMUstate) LOAD(DoStep) LOAD(CancelStep)
    LOAD(GetStatus) LOAD(GetRealStatus) LOAD(GetIntegerStatus) LOAD(GetBooleanStatus)
    LOAD(GetStringStatus)
#undef LOAD
    inner_loaded = 1;
    return 1;
}

/* ------------------------------------------------------------------ helpers */
static char *copy(const char *s)
{
    char *c = malloc(strlen(s ? s : "") + 1);
    if (c) strcpy(c, s ? s : "");
    return c;
}

static void free_categories(Shim *s)
{
    int k;
    for (k = 0; k < s->n_categories; k++) free(s->categories[k]);
    free(s->categories);
    s->categories = NULL;
    s->n_categories = 0;
}

/* The status of a forwarded call: fmi2Error if the Python side logged an error. */
static fmi2Status result(Shim *s, int errors_before, fmi2Status st)
{
    if (st == fmi2Fatal) s->fatal = 1;
    if (s->errors != errors_before && st < fmi2Error) return fmi2Error;
    return st;
}

static fmi2Status reset_in_place(Shim *s)
{
    const fmi2ValueReference vr = RESET_VR;
    const fmi2Integer one = 1;
    return inner.SetInteger(s->inner, &vr, 1, &one);
}

#define SHIM(c) Shim *s = (Shim *)(c); int before_; fmi2Status st_;                 \
    if (s == NULL) return fmi2Error;                                             \
    if (s->fatal) return fmi2Fatal;                                               \
    before_ = s->errors;
#define FORWARD(call) st_ = (call); return result(s, before_, st_);

/* ----------------------------------------------------------------- FMI API */
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType,
                              fmi2String fmuGUID, fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn)
{
    Shim *s = NULL, **p;
    if (functions == NULL || fmuType != fmi2CoSimulation) return NULL;
    pthread_mutex_lock(&lock);
    for (p = &pool; *p; p = &(*p)->next) {  /* a pooled instance of the same FMU */
        if (strcmp((*p)->resources, fmuResourceLocation ? fmuResourceLocation : "") == 0
            && strcmp((*p)->guid, fmuGUID ? fmuGUID : "") == 0) {
            s = *p;
            *p = s->next;
            break;
        }
    }
    if (s == NULL) {
        s = calloc(1, sizeof *s);
        if (s == NULL) goto fail;
        s->resources = copy(fmuResourceLocation);
        s->guid = copy(fmuGUID);
    }
    s->last_time = 0.0;
    free(s->name);
    s->name = copy(instanceName);
    s->host = *functions;
    s->mine = *functions;
    s->mine.logger = shim_logger;
    s->mine.componentEnvironment = s;
    s->errors = 0;
    s->logging_on = loggingOn;
    s->next = NULL;
    if (s->inner == NULL) {
        if (!ensure_python(s) || !load_inner(s)) goto fail;
        /* PythonFMU logs only with debug logging on: the shim filters instead */
        s->inner = inner.Instantiate(instanceName, fmuType, fmuGUID, fmuResourceLocation,
                                     &s->mine, visible, fmi2True);
        if (s->inner == NULL) {
            host_log(s, fmi2Error, "logStatusError", "PythonFMU could not instantiate %s",
                     instanceName ? instanceName : "");
            goto fail;
        }
    }
    pthread_mutex_unlock(&lock);
    return s;
fail:
    if (s) {
        free(s->name);
        free(s->resources);
        free(s->guid);
        free(s);
    }
    pthread_mutex_unlock(&lock);
    return NULL;
}

void fmi2FreeInstance(fmi2Component c)
{
    Shim *s = (Shim *)c;
    if (s == NULL) return;
    free_categories(s);
    if (s->fatal || s->inner == NULL) {
        /* PythonFMU may hold freed objects after a fatal error: leak, do not touch */
        free(s->name);
        free(s->resources);
        free(s->guid);
        free(s);
        return;
    }
    /* a fresh Python object for the next user, without PythonFMU's instantiation leak */
    s->host.logger = NULL;  /* the host's logger may be gone after this call */
    if (reset_in_place(s) > fmi2Warning) {
        s->fatal = 1;
        return;
    }
    pthread_mutex_lock(&lock);
    s->next = pool;
    pool = s;
    pthread_mutex_unlock(&lock);
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[])
{
    Shim *s = (Shim *)c;
    size_t k;
    if (s == NULL) return fmi2Error;
    free_categories(s);
    s->logging_on = loggingOn;
    if (nCategories > 0 && categories != NULL) {
        s->categories = calloc(nCategories, sizeof(char *));
        if (s->categories == NULL) return fmi2Error;
        for (k = 0; k < nCategories; k++) s->categories[k] = copy(categories[k]);
        s->n_categories = (int)nCategories;
    }
    return fmi2OK;
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined,
                               fmi2Real tolerance, fmi2Real startTime,
                               fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    SHIM(c)
    FORWARD(inner.SetupExperiment(s->inner, toleranceDefined, tolerance, startTime,
                                  stopTimeDefined, stopTime))
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    SHIM(c)
    FORWARD(inner.EnterInitializationMode(s->inner))
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    SHIM(c)
    FORWARD(inner.ExitInitializationMode(s->inner))
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    SHIM(c)
    FORWARD(inner.Terminate(s->inner))
}

fmi2Status fmi2Reset(fmi2Component c)
{
    SHIM(c)
    st_ = reset_in_place(s);
    s->errors = 0;  /* the earlier errors are gone with the old state */
    s->last_time = 0.0;
    before_ = 0;
    return result(s, before_, st_);
}

#define GETSET(Name, T)                                                              \
    fmi2Status fmi2Get##Name(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, \
                             T value[])                                              \
    {                                                                                \
        SHIM(c)                                                                      \
        FORWARD(inner.Get##Name(s->inner, vr, nvr, value))                           \
    }                                                                                \
    fmi2Status fmi2Set##Name(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, \
                             const T value[])                                        \
    {                                                                                \
        SHIM(c)                                                                      \
        FORWARD(inner.Set##Name(s->inner, vr, nvr, value))                           \
    }
GETSET(Real, fmi2Real)
GETSET(Integer, fmi2Integer)
GETSET(Boolean, fmi2Boolean)
GETSET(String, fmi2String)

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state)
{
    SHIM(c)
    FORWARD(inner.GetFMUstate(s->inner, state))
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state)
{
    SHIM(c)
    FORWARD(inner.SetFMUstate(s->inner, state))
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state)
{
    SHIM(c)
    if (state == NULL || *state == NULL) return fmi2OK;
    st_ = inner.FreeFMUstate(s->inner, state);
    if (st_ <= fmi2Warning) *state = NULL;  /* as FMI 2.0 requires; PythonFMU does not */
    return result(s, before_, st_);
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size)
{
    SHIM(c)
    FORWARD(inner.SerializedFMUstateSize(s->inner, state, size))
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[],
                                 size_t size)
{
    SHIM(c)
    FORWARD(inner.SerializeFMUstate(s->inner, state, bytes, size))
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size,
                                   fmi2FMUstate *state)
{
    SHIM(c)
    FORWARD(inner.DeSerializeFMUstate(s->inner, bytes, size, state))
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[],
                                        size_t nu, const fmi2ValueReference z[], size_t nz,
                                        const fmi2Real du[], fmi2Real dz[])
{
    Shim *s = (Shim *)c;
    (void)u; (void)nu; (void)z; (void)nz; (void)du; (void)dz;
    host_log(s, fmi2Error, "logStatusError", "directional derivatives are not provided");
    return fmi2Error;
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                       size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[])
{
    Shim *s = (Shim *)c;
    (void)vr; (void)nvr; (void)order; (void)value;
    host_log(s, fmi2Error, "logStatusError", "input derivatives are not supported "
             "(canInterpolateInputs is false)");
    return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[],
                                        fmi2Real value[])
{
    Shim *s = (Shim *)c;
    (void)vr; (void)nvr; (void)order; (void)value;
    host_log(s, fmi2Error, "logStatusError", "output derivatives are not provided "
             "(maxOutputDerivativeOrder is 0)");
    return fmi2Error;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    SHIM(c)
    st_ = inner.DoStep(s->inner, currentCommunicationPoint, communicationStepSize,
                       noSetFMUStatePriorToCurrentPoint);
    st_ = result(s, before_, st_);
    if (st_ <= fmi2Warning) s->last_time = currentCommunicationPoint + communicationStepSize;
    return st_;
}

fmi2Status fmi2CancelStep(fmi2Component c)
{
    Shim *s = (Shim *)c;
    host_log(s, fmi2Error, "logStatusError", "fmi2CancelStep: steps are not asynchronous");
    return fmi2Error;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status *value)
{
    SHIM(c)
    FORWARD(inner.GetStatus(s->inner, k, value))
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *value)
{
    SHIM(c)
    if (k == fmi2LastSuccessfulTime && value != NULL) {  /* PythonFMU's survives pooling */
        *value = s->last_time;
        return fmi2OK;
    }
    FORWARD(inner.GetRealStatus(s->inner, k, value))
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k, fmi2Integer *value)
{
    SHIM(c)
    FORWARD(inner.GetIntegerStatus(s->inner, k, value))
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean *value)
{
    SHIM(c)
    FORWARD(inner.GetBooleanStatus(s->inner, k, value))
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k, fmi2String *value)
{
    SHIM(c)
    FORWARD(inner.GetStringStatus(s->inner, k, value))
}
