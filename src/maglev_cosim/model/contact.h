/*
 * contact.h - the C twin of contact.py: the landing skids and the catcher as rigid,
 * one-sided, perfectly inelastic stops, bit for bit (same arithmetic in the same order,
 * sums from Python's int 0, max/min with Python's comparisons, itertools' order).
 * Plain values only (the plant's struct Model holds a Stops and is copied bytewise).
 */
#ifndef MAGLEV_CONTACT_H
#define MAGLEV_CONTACT_H

#include <stddef.h>

#define TOL_POS 1e-12 /* m: a stop point this close to its stop is on it */
#define TOL_VEL 1e-9  /* m/s: ... and not moving away faster than this is in contact */
#define TOL_LCP 1e-9  /* relative tolerance of the complementarity conditions */
#define FOLLOW 1e-6   /* m: a body held by a stop follows it when the rail moves it by less */

/* Return codes of the twins' functions (0: done).  CONTACT_GAP is the plant's
 * _GapError (a trial RK4 stage may raise it and have it caught); CONTACT_ZERO_DIV is
 * Python's ZeroDivisionError (an ArithmeticError); CONTACT_SINGULAR is the TypeError
 * contact.py's `constrain` would raise on a singular contact set (the LCP never gives
 * one); CONTACT_NO_POSE is the ModelError of `Stops._settle` when no pose fits between
 * the stops: stops_project leaves its text, which names the rail, to the caller. */
enum { CONTACT_OK = 0, CONTACT_ERROR = 1, CONTACT_GAP = 2, CONTACT_ZERO_DIV = 3,
       CONTACT_SINGULAR = 4, CONTACT_NO_POSE = 5 };

#define CONTACT_MAX 8 /* (point, side) pairs: four points, two sides */

typedef struct {
    int n, s; /* stop point 0..3, side +1 (skid) or -1 (catcher) */
} StopSide;

typedef struct { /* contact.py's Active: a tuple of (point, side) pairs */
    int len;
    StopSide j[CONTACT_MAX];
} Active;

typedef struct {
    double points[4][3]; /* (1, y_n, x_n) */
    double land, low;    /* lim[+1], lim[-1] */
    double a, b;
    double r[4];
    int nominal;
    double mg[4][3]; /* M^-1 G_n^T */
    double w[4][4];  /* G M^-1 G^T */
} Stops;

/* solve(a, b) for an n x n row-major a: 1 solved, 0 singular (None), CONTACT_ZERO_DIV */
int contact_solve(int n, const double *a, const double *b, double *x);

/* [mi[r][0] v[0] + mi[r][1] v[1] + mi[r][2] v[2]] (the plant's _mv) */
void contact_mv(const double mi[3][3], const double v[3], double out[3]);

void stops_init(Stops *st, const double points[4][3], double gap_land, double gap_min,
                const double minv[3][3], double a, double b, const double rail[4]);
double stops_gap(const Stops *st, const double q[3], int n);
double stops_phi(const Stops *st, const double q[3], int n, int s);
double stops_phid(const Stops *st, const double qd[3], int n, int s);
/* lcp(cand, b) with b[k] the value of cand.j[k] */
int stops_lcp(const Stops *st, const Active *cand, const double b[], Active *act, double x[],
              char *why, size_t nwhy);
void stops_candidates(const Stops *st, const double q[3], const double qd[3], Active *out);
int stops_constrain(const Stops *st, double acc[3], const Active *active, char *why,
                    size_t nwhy);
int stops_project(const Stops *st, double q[3], double qd[3], const Active *active,
                  char *why, size_t nwhy);
int stops_impact(const Stops *st, const double q[3], double qd[3], char *why, size_t nwhy);
void stops_penetrated(const Stops *st, const double q[3], Active *out);
double stops_max_penetration(const Stops *st, const double q[3], const Active *active);
void stops_contacts(const Stops *st, const double q[3], int out[4]);

/* tuple(sorted(set(a) | set(b))) */
void active_union_sorted(const Active *a, const Active *b, Active *out);

/* the text of a CONTACT_ZERO_DIV / CONTACT_SINGULAR failure */
void contact_error_text(int code, char *why, size_t nwhy);

#endif /* MAGLEV_CONTACT_H */
