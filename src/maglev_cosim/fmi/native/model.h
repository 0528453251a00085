/*
 * model.h - the contract between the shared FMI 2.0 co-simulation layer of the native
 * twins (fmi2_layer.c) and the C model of one block (model/plant.c, model/controller.c,
 * model/current_loop.c, each beside the Python module it mirrors).
 *
 * The layer does what maglev_cosim/fmi/slave.py does for the Python FMUs (value
 * references, type and range checks, fixed parameters, non-finite inputs and outputs,
 * the communication point, the `steps` counter, FMU state, reset, the logger); the model
 * does what the Python model class does (its constructor, reset/start, outputs, step,
 * set_parameter), with the same arithmetic in the same order, so that the two agree bit
 * for bit.
 *
 * <Block>_vars.h is generated from the block's declaration (maglev_cosim.model.*_interface)
 * by maglev_cosim/fmi/native_build.py, like its modelDescription.xml, so the two cannot
 * drift apart.  It defines
 *
 *   MODEL_NAME, MODEL_GUID                  "Plant", "{...}"
 *   N_PARAMETERS, N_INPUTS, N_OUTPUTS, N_VARIABLES
 *   TIME_VR                                 the value reference of the independent
 *                                           variable `time` (the layer's, after all
 *                                           declared variables)
 *   enum { P_<name>, ... }                  positions in p[] (declared parameter order)
 *   enum { U_<name>, ... }                  positions in u[] (declared input order)
 *   enum { Y_<name>, ... }                  positions in y[] (declared output order)
 *                                           (<name>: "dk[2]" -> dk_2)
 *   MODEL_VARIABLES(X)                      X(vr, name, causality, index, type,
 *                                             variability, start, has_min, min,
 *                                             min_exclusive, has_max, max, unit)
 *                                           for every variable in value-reference order
 *                                           (causality CAUSALITY_*, index its position
 *                                           in p[], u[] or y[], type TYPE_*,
 *                                           variability VARIABILITY_*)
 *
 * Every value is a double, Integer variables included (as the Python model sees them).
 * A model's functions return 0, or non-zero with the reason in why[0..n) (the text of
 * the Python model's exception, numbers as Python's repr prints them: py_repr below),
 * and leave the model as it was.
 */
#ifndef MAGLEV_MODEL_H
#define MAGLEV_MODEL_H

#include <math.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define CAUSALITY_PARAMETER 0
#define CAUSALITY_INPUT 1
#define CAUSALITY_OUTPUT 2
#define TYPE_REAL 0
#define TYPE_INTEGER 1
#define VARIABILITY_FIXED 0
#define VARIABILITY_TUNABLE 1
#define VARIABILITY_CONTINUOUS 2
#define VARIABILITY_DISCRETE 3

#include MODEL_VARS_HEADER /* -DMODEL_VARS_HEADER='"Plant_vars.h"' */

/* The model's data: plain values only, no pointers (the layer copies it bytewise as the
 * FMU state), defined by the model file. */
typedef struct Model Model;
extern const size_t MODEL_SIZE; /* sizeof(Model) */

/* The Python model's constructor followed by its reset(): take the parameters (p[] has
 * passed the declared range checks; the block's own checks are the model's), derive the
 * constants, reset the dynamic state.  u[] holds the inputs as they are now. */
int model_init(Model *m, const double p[], const double u[], char *why, size_t n);

/* The Python wrapper's _restart: reset(), then start(t0) where the Python model has one. */
int model_restart(Model *m, const double u[], double t0, char *why, size_t n);

/* outputs(): every output into y[] (y[Y_steps] is the layer's), from the state and the
 * inputs u[] as they are now. */
int model_outputs(Model *m, const double u[], double y[], char *why, size_t n);

/* step(t, dt) with the inputs u[] held over the step. */
int model_step(Model *m, const double u[], double t, double dt, char *why, size_t n);

/* set_parameter(name, value) of a tunable parameter during a run (value has passed the
 * declared range checks). */
int model_set_parameter(Model *m, int p_index, double value, char *why, size_t n);

/* A double as Python's repr() prints it (shortest round trip, "5.0", "1e-05", "inf",
 * "nan"), for messages that read like the Python model's. */
static inline const char *py_repr(double x, char buf[32]) {
    if (isnan(x)) return strcpy(buf, "nan");
    if (isinf(x)) return strcpy(buf, x > 0 ? "inf" : "-inf");
    int digits = 1;
    for (; digits < 17; ++digits) {
        snprintf(buf, 32, "%.*e", digits - 1, x);
        if (strtod(buf, NULL) == x) break;
    }
    snprintf(buf, 32, "%.*e", digits - 1, x);
    int exp10 = atoi(strchr(buf, 'e') + 1);
    if (exp10 < -4 || exp10 >= 16) return buf; /* Python: 1e-05, 1.5e+16 */
    int decimals = digits - 1 - exp10;
    snprintf(buf, 32, "%.*f", decimals > 0 ? decimals : 0, x);
    if (strchr(buf, '.') == NULL) strcat(buf, ".0");
    return buf;
}

#endif /* MAGLEV_MODEL_H */
