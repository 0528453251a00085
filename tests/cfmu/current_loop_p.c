/*
 * The proportional current loop of the swap-test FMUs CurrentLoopMinimal and
 * CurrentLoopMilliAmps (build_swap.py): per coil n = 1..4
 *
 *     v[n] = clip(Kp (i_ref[n] - i[n]), -V_max, V_max)
 *
 * computed at the start of each fmi2DoStep from the inputs held and visible after it,
 * whatever the step size (no sample period of its own).  The code is unit-agnostic:
 * CurrentLoopMinimal has the currents in A and Kp in V/A, CurrentLoopMilliAmps the
 * currents in mA and Kp in V/mA; the voltages are in V in both.
 *
 * Unlike the Python CurrentLoop it does not clip i_ref to [0, I_max] (it has no I_max):
 * for references in [0, 20 A] the two give the same voltages.
 */

#include <math.h>
#include <stdio.h>

#include "swap_model.h"

static const int I_REF[4] = {V_i_ref_1, V_i_ref_2, V_i_ref_3, V_i_ref_4};
static const int I_MEAS[4] = {V_i_1, V_i_2, V_i_3, V_i_4};
static const int V_OUT[4] = {V_v_1, V_v_2, V_v_3, V_v_4};

typedef struct {
    int unused; /* stateless: the law is static */
} Stateless;

const size_t MODEL_STATE_SIZE = sizeof(Stateless);

int model_configure(void *state, const double x[], char *why, size_t n) {
    (void)state; /* nothing to derive; the bounds are checked when the parameters are set */
    (void)x;
    (void)why;
    (void)n;
    return 0;
}

void model_reset(void *state) { (void)state; }

int model_step(void *state, double x[], char *why, size_t n) {
    const double kp = x[V_Kp], v_max = x[V_V_max];
    double v[4];
    int k;

    (void)state;
    for (k = 0; k < 4; k++) {
        const double raw = kp * (x[I_REF[k]] - x[I_MEAS[k]]);
        v[k] = raw < -v_max ? -v_max : raw > v_max ? v_max : raw;
        if (!isfinite(v[k])) {
            snprintf(why, n, "output v[%d] = %g is not finite (Kp = %g, i_ref = %g, i = %g)",
                     k + 1, v[k], kp, x[I_REF[k]], x[I_MEAS[k]]);
            return 1;
        }
    }
    for (k = 0; k < 4; k++) x[V_OUT[k]] = v[k];
    return 0;
}
