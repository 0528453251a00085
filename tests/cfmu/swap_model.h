/*
 * The interface between the generic FMI 2.0 co-simulation layer (swap_fmi2.c) and the
 * model of one of the swap-test FMUs (simulink_controller.c, current_loop_p.c).
 *
 * model_vars.h is generated per FMU by tests/cfmu/build_swap.py from the same variable
 * table that writes its modelDescription.xml.  It defines
 *
 *   MODEL_NAME, MODEL_GUID           the model's identifier and GUID
 *   VR_BASE                          the value reference of the first variable
 *   FIXED_STEP (optional)            the only communication step size accepted [s]
 *   ONE_INSTANCE_PER_PROCESS         1: a second live instance is refused
 *   LOG_CAT_ERROR, LOG_CAT_CALLS     the log categories of errors and of call tracing
 *   LOG_CATEGORIES_DECLARED          1: the model description declares those two
 *   enum { V_<name>, ..., N_VARS }   every variable's index in the value array x[]
 *                                    (its value reference is VR_BASE + index)
 *   MODEL_VARIABLES(X)               X(index, name, causality, start, has_min, min,
 *                                    min_open) for each variable
 *
 * Every parameter is tunable.  The model sees all variables as the array x[] (by the
 * V_* indices): parameters and inputs as the host set them, outputs as it wrote them.
 */
#ifndef SWAP_MODEL_H
#define SWAP_MODEL_H

#include <stddef.h>

#define CAUSALITY_PARAMETER 0
#define CAUSALITY_INPUT 1
#define CAUSALITY_OUTPUT 2

#include "model_vars.h"

/* Size in bytes of the model's own data (derived constants and dynamic state), which
 * the FMI layer allocates zeroed per instance and passes as `state`. */
extern const size_t MODEL_STATE_SIZE;

/* Derive the constants from the parameters in x[].  Called when initialization ends and
 * before the first step after any parameter changed.  Returns 0, or non-zero with the
 * reason written to why[0..n). */
int model_configure(void *state, const double x[], char *why, size_t n);

/* Reset the dynamic state to what it is before the first sample. */
void model_reset(void *state);

/* One sample: read the parameters and inputs in x[], update the state, write the outputs
 * into x[] (visible after the step).  Returns 0, or non-zero with the reason in why and
 * the state and x[] unchanged. */
int model_step(void *state, double x[], char *why, size_t n);

#endif /* SWAP_MODEL_H */
