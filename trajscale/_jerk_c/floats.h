/* Python's float semantics the step reproduces beyond py_min and py_max
 * (math.sqrt, float.__pow__, int()'s errors; header only). */
#ifndef TRAJSCALE_JERK_FLOATS_H
#define TRAJSCALE_JERK_FLOATS_H

#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>

/* math.sqrt: a ValueError below 0 (-1 returned, *out untouched). */
static inline int
py_sqrt(double x, double *out)
{
    if (x < 0.0) {
        PyErr_SetString(PyExc_ValueError, "math domain error");
        return -1;
    }
    *out = sqrt(x);
    return 0;
}

/* x ** y for floats x >= 0 or y an integer, as float.__pow__ computes it
 * (the platform's pow, an OverflowError where it overflows). */
static inline int
py_pow(double x, double y, double *out)
{
    if (x < 0.0 && y != floor(y)) {
        PyErr_SetString(PyExc_ValueError, "trajscale._jerk: complex power");
        return -1;
    }
    /* A negative base to an integer power: that of |x|, negated if odd. */
    int negate = x < 0.0 && fmod(y, 2.0) != 0.0;
    double r = x < 0.0 ? pow(-x, y) : pow(x, y);
    if (negate)
        r = -r;
    if (isinf(r) && isfinite(x) && isfinite(y)) {
        PyErr_SetString(PyExc_OverflowError, "(34, 'Numerical result out of range')");
        return -1;
    }
    *out = r;
    return 0;
}

/* int(f) for a float f >= 0 compared with an index bound: the errors of int(). */
static inline int
int_error(double f)
{
    if (isnan(f))
        PyErr_SetString(PyExc_ValueError, "cannot convert float NaN to integer");
    else
        PyErr_SetString(PyExc_OverflowError, "cannot convert float infinity to integer");
    return -1;
}

#endif
