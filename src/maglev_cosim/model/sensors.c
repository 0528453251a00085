/*
 * sensors.c - the C twin of sensors.py (see sensors.h).  The generator follows CPython
 * 3.11's Modules/_randommodule.c (init_genrand, init_by_array, genrand_uint32,
 * random_random, random_seed for an int) and Lib/random.py's gauss, so that the noise
 * is Python's, value for value.
 */
#include <math.h>
#include <stddef.h>
#include <stdio.h>

#include "sensors.h"

#define MT_M 397
#define MT_MATRIX_A 0x9908b0dfU
#define MT_UPPER_MASK 0x80000000U
#define MT_LOWER_MASK 0x7fffffffU

static void init_genrand(PyRandom *r, uint32_t s) {
    uint32_t *mt = r->mt;
    mt[0] = s;
    for (int i = 1; i < PYRANDOM_N; i++)
        mt[i] = 1812433253U * (mt[i - 1] ^ (mt[i - 1] >> 30)) + (uint32_t)i;
    r->index = PYRANDOM_N;
}

static void init_by_array(PyRandom *r, const uint32_t key[], size_t key_length) {
    uint32_t *mt = r->mt;
    init_genrand(r, 19650218U);
    size_t i = 1, j = 0;
    size_t k = PYRANDOM_N > key_length ? PYRANDOM_N : key_length;
    for (; k; k--) {
        mt[i] = (mt[i] ^ ((mt[i - 1] ^ (mt[i - 1] >> 30)) * 1664525U)) + key[j] + (uint32_t)j;
        i++;
        j++;
        if (i >= PYRANDOM_N) {
            mt[0] = mt[PYRANDOM_N - 1];
            i = 1;
        }
        if (j >= key_length) j = 0;
    }
    for (k = PYRANDOM_N - 1; k; k--) {
        mt[i] = (mt[i] ^ ((mt[i - 1] ^ (mt[i - 1] >> 30)) * 1566083941U)) - (uint32_t)i;
        i++;
        if (i >= PYRANDOM_N) {
            mt[0] = mt[PYRANDOM_N - 1];
            i = 1;
        }
    }
    mt[0] = 0x80000000U; /* MSB is 1; assuring non-zero initial array */
}

void pyrandom_seed(PyRandom *r, uint64_t seed) {
    /* random_seed: the integer's little-endian 32-bit words, at least one */
    uint32_t key[2] = {(uint32_t)(seed & 0xffffffffU), (uint32_t)(seed >> 32)};
    init_by_array(r, key, key[1] ? 2 : 1);
    r->has_gauss_next = 0; /* Random.seed: gauss_next = None */
    r->gauss_next = 0.0;
}

uint32_t pyrandom_getrandbits32(PyRandom *r) {
    static const uint32_t mag01[2] = {0x0U, MT_MATRIX_A};
    uint32_t *mt = r->mt, y;
    if (r->index >= PYRANDOM_N) {
        int kk;
        for (kk = 0; kk < PYRANDOM_N - MT_M; kk++) {
            y = (mt[kk] & MT_UPPER_MASK) | (mt[kk + 1] & MT_LOWER_MASK);
            mt[kk] = mt[kk + MT_M] ^ (y >> 1) ^ mag01[y & 0x1U];
        }
        for (; kk < PYRANDOM_N - 1; kk++) {
            y = (mt[kk] & MT_UPPER_MASK) | (mt[kk + 1] & MT_LOWER_MASK);
            mt[kk] = mt[kk + (MT_M - PYRANDOM_N)] ^ (y >> 1) ^ mag01[y & 0x1U];
        }
        y = (mt[PYRANDOM_N - 1] & MT_UPPER_MASK) | (mt[0] & MT_LOWER_MASK);
        mt[PYRANDOM_N - 1] = mt[MT_M - 1] ^ (y >> 1) ^ mag01[y & 0x1U];
        r->index = 0;
    }
    y = mt[r->index++];
    y ^= (y >> 11);
    y ^= (y << 7) & 0x9d2c5680U;
    y ^= (y << 15) & 0xefc60000U;
    y ^= (y >> 18);
    return y;
}

double pyrandom_random(PyRandom *r) {
    uint32_t a = pyrandom_getrandbits32(r) >> 5, b = pyrandom_getrandbits32(r) >> 6;
    return (a * 67108864.0 + b) * (1.0 / 9007199254740992.0);
}

double pyrandom_gauss(PyRandom *r, double mu, double sigma) {
    static const double twopi = 6.283185307179586; /* math.tau */
    double z = r->gauss_next;
    int cached = r->has_gauss_next;
    r->has_gauss_next = 0;
    if (!cached) {
        double x2pi = pyrandom_random(r) * twopi;
        double g2rad = sqrt(-2.0 * log(1.0 - pyrandom_random(r)));
        z = cos(x2pi) * g2rad;
        r->gauss_next = sin(x2pi) * g2rad;
        r->has_gauss_next = 1;
    }
    return mu + z * sigma;
}

void sensor_bank_init(SensorBank *b, int n, double noise, double lag, double ts,
                      uint64_t seed, int stream) {
    b->n = n;
    b->noise = noise;
    b->ts = ts;
    b->ideal = noise == 0.0 && lag == 0.0;
    b->a = lag > 0.0 ? exp(-ts / lag) : 0.0;
    b->seed = 2 * seed + (uint64_t)stream;
    sensor_bank_reset(b, 0.0, NULL, 0);
}

int sensor_bank_reset(SensorBank *b, double t0, char *why, size_t n) {
    double c = t0 / b->ts - 1e-9;
    if (!isfinite(c)) { /* math.ceil's OverflowError / ValueError */
        if (why != NULL)
            snprintf(why, n, "cannot convert float %s to integer",
                     isnan(c) ? "NaN" : "infinity");
        return 1;
    }
    c = ceil(c);
    b->k0 = c > 0.0 ? c : 0.0; /* max(0, k): the int 0, never -0.0 */
    b->dk = 0;
    b->has_y = 0;
    pyrandom_seed(&b->rng, b->seed);
    return 0;
}

double sensor_bank_next_time(const SensorBank *b) {
    return (b->k0 + (double)b->dk) * b->ts;
}

void sensor_bank_sample(SensorBank *b, const double x[]) {
    double w[SENSORS_MAX];
    for (int j = 0; j < b->n; j++) w[j] = pyrandom_gauss(&b->rng, 0.0, 1.0);
    double s = b->noise;
    if (!b->has_y) {
        for (int j = 0; j < b->n; j++) b->y[j] = x[j] + s * w[j];
        b->has_y = 1;
    } else {
        double a = b->a;
        for (int j = 0; j < b->n; j++) b->y[j] = a * b->y[j] + (1.0 - a) * (x[j] + s * w[j]);
    }
    b->dk += 1;
}

void sensor_bank_read(const SensorBank *b, const double x[], double out[]) {
    const double *src = (b->ideal || !b->has_y) ? x : b->y;
    for (int j = 0; j < b->n; j++) out[j] = src[j];
}
