/* The jerk filter's bound families at one path position (header only).
 *
 * trajscale.pathlimits.PyLocalBounds' cell, interpolation and two loops,
 * shared by local.c
 * (LocalBoundsCore) and trajscale/_jerk_c/ (the compiled step): each row
 * is one joint's |coef u + drift| <= limit, the interval of u over all
 * rows their intersection, (inf, -inf) where a row with coef 0 has its
 * drift alone beyond its limit.
 */
#ifndef TRAJSCALE_ROWS_H
#define TRAJSCALE_ROWS_H

#include <math.h>

#include "pyfloat.h"

/* PyLocalBounds' grid cell of x: x clamped to [0, x_final], cell i (at most
 * last - 1) and weight w of the cell's far end. 0, or -1 where the scaled x
 * is not finite (int() would raise: the caller says how). */
static inline int
rows_cell(double x, double x_final, double inv_dx, Py_ssize_t last, Py_ssize_t *i,
          double *w)
{
    double f = py_min(py_max(x, 0.0), x_final) * inv_dx;
    if (!isfinite(f))
        return -1;
    Py_ssize_t c = (Py_ssize_t)f;
    if (last - 1 < c)
        c = last - 1;
    *i = c;
    *w = f - (double)c;
    return 0;
}

/* A table's m numbers at a cell's weight w: out = p + w (p[m:] - p), with p
 * the cell's row and p[m:] the next one's. */
static inline void
rows_lerp(const double *p, Py_ssize_t m, double w, double *out)
{
    const double *q = p + m;
    for (Py_ssize_t k = 0; k < m; k++)
        out[k] = p[k] + w * (q[k] - p[k]);
}

/* One row into [lo, hi]; 1 if it empties the interval outright. */
static inline int
rows_fold(double c, double lim, double d, double *lo, double *hi)
{
    if (c == 0.0) {
        if (fabs(d) > lim) {
            *lo = INFINITY;
            *hi = -INFINITY;
            return 1;
        }
        return 0;
    }
    double u1 = (-lim - d) / c, u2 = (lim - d) / c;
    if (c < 0.0) {
        double t = u1;
        u1 = u2;
        u2 = t;
    }
    if (u1 > *lo)
        *lo = u1;
    if (u2 < *hi)
        *hi = u2;
    return 0;
}

/* [U-, U+] at v from rows (c, lim, b, g, f): |c a + b v^2 + g + f v| <= lim. */
static inline void
rows_acceleration(const double *rows, Py_ssize_t n, double v, double *lo,
                  double *hi)
{
    double s = v * v;
    *lo = -INFINITY;
    *hi = INFINITY;
    for (Py_ssize_t k = 0; k < n; k++) {
        const double *r = rows + 5 * k;
        if (rows_fold(r[0], r[1], r[2] * s + r[3] + r[4] * v, lo, hi))
            return;
    }
}

/* [J-, J+] at (v, a) from rows (c, lim, pa, pf, p3, p2, p1):
 * |c j + (pa v + pf) a + p3 v^3 + p2 v^2 + p1 v| <= lim. */
static inline void
rows_jerk(const double *rows, Py_ssize_t n, double v, double a, double *lo,
          double *hi)
{
    *lo = -INFINITY;
    *hi = INFINITY;
    for (Py_ssize_t k = 0; k < n; k++) {
        const double *r = rows + 7 * k;
        double d = (r[2] * v + r[3]) * a + ((r[4] * v + r[5]) * v + r[6]) * v;
        if (rows_fold(r[0], r[1], d, lo, hi))
            return;
    }
}

#endif
