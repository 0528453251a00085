/*
 * sensors.h - the C twin of sensors.py: CPython's random.Random (MT19937 seeded with an
 * integer, random(), gauss()) and the SensorBank built on it, bit for bit.
 * Plain values only (the plant's struct Model holds them and is copied bytewise).
 */
#ifndef MAGLEV_SENSORS_H
#define MAGLEV_SENSORS_H

#include <stddef.h>
#include <stdint.h>

#define PYRANDOM_N 624
#define SENSORS_MAX 4

/* random.Random: the Mersenne Twister's words and position, and gauss()'s cached
 * second value (Lib/random.py's gauss_next). */
typedef struct {
    uint32_t mt[PYRANDOM_N];
    int index;
    int has_gauss_next;
    double gauss_next;
} PyRandom;

void pyrandom_seed(PyRandom *r, uint64_t seed);    /* random.Random(seed), seed >= 0 */
uint32_t pyrandom_getrandbits32(PyRandom *r);       /* genrand_uint32 */
double pyrandom_random(PyRandom *r);                /* random() */
double pyrandom_gauss(PyRandom *r, double mu, double sigma);

typedef struct {
    int n;
    double noise, ts, a;
    int ideal;
    uint64_t seed;  /* 2 seed + stream, as sensors.py keys its generator */
    /* Python's next sample index k (an int), as the double the ceil gave at the reset
     * plus the samples since: float(k) is k0 + (double)dk exactly while dk < 2^53 */
    double k0;
    int64_t dk;
    int has_y;
    double y[SENSORS_MAX];
    PyRandom rng;
} SensorBank;

void sensor_bank_init(SensorBank *b, int n, double noise, double lag, double ts,
                      uint64_t seed, int stream);
/* reset(t0); non-zero (with why) where Python's math.ceil fails (t0 / ts not finite) */
int sensor_bank_reset(SensorBank *b, double t0, char *why, size_t n);
double sensor_bank_next_time(const SensorBank *b);
void sensor_bank_sample(SensorBank *b, const double x[]);
void sensor_bank_read(const SensorBank *b, const double x[], double out[]);

#endif /* MAGLEV_SENSORS_H */
