/* Python's float semantics the kernels reproduce (header only). */
#ifndef TRAJSCALE_PYFLOAT_H
#define TRAJSCALE_PYFLOAT_H

/* Python's min(a, b) and max(a, b) for floats: the first unless the second
 * is strictly smaller (larger). */
static inline double
py_min(double a, double b)
{
    return b < a ? b : a;
}

static inline double
py_max(double a, double b)
{
    return b > a ? b : a;
}

#endif
