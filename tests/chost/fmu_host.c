/*
 * fmu_host - a minimal FMI 2.0 co-simulation host in C, for the tests.
 *
 *   fmu_host <unzipped FMU dir> <modelIdentifier> <guid> <script>
 *
 * The FMU's library is loaded with dlopen(RTLD_NOW | RTLD_LOCAL), as C hosts do, and
 * nothing about Python is known here.  The script has one command per line:
 *
 *   N <n>               the number of instances (default 1; all get every command)
 *   P <vr> <value>      set a Real before initialization (parameter or input start)
 *   I                   setupExperiment(0) + enter/exit initialization mode
 *   R <vr> <value>      set a Real (an input)
 *   O <vr> <vr> ...     the Real outputs to print after each step
 *   S <t> <dt>          doStep(t, dt), then print "<instance> <t+dt> <outputs...>"
 *   X                   reset every instance (fmi2Reset), then they need P and I again
 *
 * Statuses other than fmi2OK are printed as "status <call> <n>"; log messages as
 * "log <status> <message>".  Exit code 0 when every call returned fmi2OK.
 */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#define MAXI 8
#define MAXO 64

static int failures = 0;

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                   fmi2String category, fmi2String message, ...)
{
    char buf[4096];
    va_list ap;
    (void)env; (void)name; (void)category;
    va_start(ap, message);
    vsnprintf(buf, sizeof buf, message, ap);
    va_end(ap);
    printf("log %d %s\n", (int)status, buf);
}

#define CHECK(call, what)                                   \
    do {                                                    \
        fmi2Status st_ = (call);                            \
        if (st_ != fmi2OK) {                                \
            printf("status %s %d\n", what, (int)st_);      \
            failures++;                                     \
        }                                                   \
    } while (0)

int main(int argc, char **argv)
{
    char lib[4096], uri[4096], line[4096];
    void *h;
    FILE *script;
    fmi2Component inst[MAXI];
    fmi2ValueReference outs[MAXO];
    fmi2Real vals[MAXO];
    size_t n_out = 0;
    int n = 1, k;
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2InstantiateTYPE *instantiate;
    fmi2SetupExperimentTYPE *setup;
    fmi2EnterInitializationModeTYPE *enter;
    fmi2ExitInitializationModeTYPE *exit_init;
    fmi2SetRealTYPE *set_real;
    fmi2SetIntegerTYPE *set_integer;
    fmi2GetRealTYPE *get_real;
    fmi2DoStepTYPE *do_step;
    fmi2ResetTYPE *reset;
    fmi2TerminateTYPE *terminate;
    fmi2FreeInstanceTYPE *free_instance;

    if (argc != 5) {
        fprintf(stderr, "usage: fmu_host <dir> <modelIdentifier> <guid> <script>\n");
        return 2;
    }
    snprintf(lib, sizeof lib, "%s/binaries/linux64/%s.so", argv[1], argv[2]);
    snprintf(uri, sizeof uri, "file://%s/resources", argv[1]);
    h = dlopen(lib, RTLD_NOW | RTLD_LOCAL);
    if (h == NULL) {
        printf("dlopen failed: %s\n", dlerror());
        return 3;
    }
#define SYM(v, name) if ((*(void **)&v = dlsym(h, name)) == NULL) { printf("no %s\n", name); return 3; }
    SYM(instantiate, "fmi2Instantiate") SYM(setup, "fmi2SetupExperiment")
    SYM(enter, "fmi2EnterInitializationMode") SYM(exit_init, "fmi2ExitInitializationMode")
    SYM(set_real, "fmi2SetReal") SYM(get_real, "fmi2GetReal") SYM(do_step, "fmi2DoStep")
    SYM(set_integer, "fmi2SetInteger")
    SYM(reset, "fmi2Reset") SYM(terminate, "fmi2Terminate")
    SYM(free_instance, "fmi2FreeInstance")

    script = fopen(argv[4], "r");
    if (script == NULL) return 2;
    for (k = 0; k < MAXI; k++) inst[k] = NULL;
    while (fgets(line, sizeof line, script)) {
        char cmd = line[0];
        char *p = line + 1;
        if (cmd == 'N') {
            n = atoi(p);
            if (n < 1 || n > MAXI) return 2;
            continue;
        }
        if (inst[0] == NULL) {
            for (k = 0; k < n; k++) {
                char name[32];
                snprintf(name, sizeof name, "i%d", k);
                inst[k] = instantiate(name, fmi2CoSimulation, argv[3], uri, &cb, fmi2False,
                                      fmi2False);
                if (inst[k] == NULL) {
                    printf("instantiate failed\n");
                    return 4;
                }
            }
        }
        if (cmd == 'P' || cmd == 'R') {
            fmi2ValueReference vr = (fmi2ValueReference)strtoul(p, &p, 10);
            fmi2Real v = strtod(p, &p);
            for (k = 0; k < n; k++) CHECK(set_real(inst[k], &vr, 1, &v), "setReal");
        } else if (cmd == 'Q') {  /* an Integer parameter */
            fmi2ValueReference vr = (fmi2ValueReference)strtoul(p, &p, 10);
            fmi2Integer v = (fmi2Integer)strtol(p, &p, 10);
            for (k = 0; k < n; k++) CHECK(set_integer(inst[k], &vr, 1, &v), "setInteger");
        } else if (cmd == 'I') {
            for (k = 0; k < n; k++) {
                CHECK(setup(inst[k], fmi2False, 0.0, 0.0, fmi2False, 0.0), "setup");
                CHECK(enter(inst[k]), "enter");
                CHECK(exit_init(inst[k]), "exit");
            }
        } else if (cmd == 'O') {
            char *end;
            n_out = 0;
            for (;;) {
                unsigned long vr = strtoul(p, &end, 10);
                if (end == p || n_out == MAXO) break;
                outs[n_out++] = (fmi2ValueReference)vr;
                p = end;
            }
        } else if (cmd == 'S') {
            fmi2Real t = strtod(p, &p);
            fmi2Real dt = strtod(p, &p);
            size_t j;
            for (k = 0; k < n; k++) {
                CHECK(do_step(inst[k], t, dt, fmi2True), "doStep");
                CHECK(get_real(inst[k], outs, n_out, vals), "getReal");
                printf("%d %.17g", k, t + dt);
                for (j = 0; j < n_out; j++) printf(" %.17g", vals[j]);
                printf("\n");
            }
        } else if (cmd == 'X') {
            for (k = 0; k < n; k++) CHECK(reset(inst[k]), "reset");
        }
    }
    fclose(script);
    for (k = 0; k < n; k++) {
        CHECK(terminate(inst[k]), "terminate");
        free_instance(inst[k]);
    }
    printf("done %d\n", failures);
    return failures ? 1 : 0;
}
