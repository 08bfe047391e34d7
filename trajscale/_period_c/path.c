/* Path evaluation, compiled: trajscale.path.Spline.evaluate and
 * trajscale.path.Ellipse.evaluate, each (Gamma, Gamma', Gamma'') at x as
 * three new arrays. */
#include "common.h"

/* Three new float64 arrays of n and their data; -1 (none kept) on error. */
static int
new3(Py_ssize_t n, PyObject **a, PyObject **b, PyObject **c, double **pa,
     double **pb, double **pc)
{
    *a = vec_zeros(n);
    *b = vec_zeros(n);
    *c = vec_zeros(n);
    if (*a == NULL || *b == NULL || *c == NULL) {
        Py_XDECREF(*a);
        Py_XDECREF(*b);
        Py_XDECREF(*c);
        return -1;
    }
    *pa = PyArray_DATA((PyArrayObject *)*a);
    *pb = PyArray_DATA((PyArrayObject *)*b);
    *pc = PyArray_DATA((PyArrayObject *)*c);
    return 0;
}

/* (a, b, c), the references stolen (NULL, and all three released, on error). */
static PyObject *
triple(PyObject *a, PyObject *b, PyObject *c)
{
    PyObject *t = PyTuple_New(3);
    if (t == NULL) {
        Py_DECREF(a);
        Py_DECREF(b);
        Py_DECREF(c);
        return NULL;
    }
    PyTuple_SET_ITEM(t, 0, a);
    PyTuple_SET_ITEM(t, 1, b);
    PyTuple_SET_ITEM(t, 2, c);
    return t;
}

/* spline_evaluate(coef, knots, x): coef (segments, 4, n) C-contiguous
 * float64, the power coefficients of each segment in t = x - knots[i];
 * knots (segments + 1,) float64. The segment is the reference's: the last
 * knot <= x, clamped to the first and last segments. */
PyObject *
spline_evaluate(PyObject *mod, PyObject *const *args, Py_ssize_t nargs)
{
    if (nargs != 3) {
        PyErr_SetString(PyExc_TypeError, "spline_evaluate(coef, knots, x)");
        return NULL;
    }
    PyArrayObject *coef = (PyArrayObject *)args[0], *knots = (PyArrayObject *)args[1];
    if (!PyArray_Check(args[0]) || !PyArray_Check(args[1]) ||
        PyArray_TYPE(coef) != NPY_DOUBLE || PyArray_TYPE(knots) != NPY_DOUBLE ||
        PyArray_NDIM(coef) != 3 || PyArray_NDIM(knots) != 1 ||
        !PyArray_IS_C_CONTIGUOUS(coef) || !PyArray_IS_C_CONTIGUOUS(knots) ||
        PyArray_DIM(coef, 1) != 4 || PyArray_DIM(knots, 0) != PyArray_DIM(coef, 0) + 1 ||
        PyArray_DIM(coef, 0) < 1) {
        PyErr_SetString(PyExc_TypeError,
                        "spline_evaluate: coef (m, 4, n) and knots (m + 1,) float64");
        return NULL;
    }
    double x = PyFloat_AsDouble(args[2]);
    if (x == -1.0 && PyErr_Occurred())
        return NULL;
    Py_ssize_t m = PyArray_DIM(coef, 0), n = PyArray_DIM(coef, 2);
    const double *k = PyArray_DATA(knots);
    /* bisect_right(knots, x) - 1, clamped to [0, m - 1] */
    Py_ssize_t lo = 0, hi = m + 1;
    while (lo < hi) {
        Py_ssize_t mid = (lo + hi) / 2;
        if (x < k[mid])
            hi = mid;
        else
            lo = mid + 1;
    }
    Py_ssize_t i = lo - 1;
    if (i < 0)
        i = 0;
    if (i > m - 1)
        i = m - 1;
    double t = x - k[i], t2 = t * t, t3 = t2 * t;
    const double *c = (const double *)PyArray_DATA(coef) + (size_t)i * 4 * n;
    const double *c0 = c, *c1 = c + n, *c2 = c + 2 * n, *c3 = c + 3 * n;
    PyObject *g, *dg, *ddg;
    double *pg, *pd, *pdd;
    if (new3(n, &g, &dg, &ddg, &pg, &pd, &pdd) < 0)
        return NULL;
    double a1 = 2.0 * t, a2 = 3.0 * t2, b3 = 6.0 * t;
    for (Py_ssize_t j = 0; j < n; j++) {
        pg[j] = c0[j] + t * c1[j] + t2 * c2[j] + t3 * c3[j];
        pd[j] = c1[j] + a1 * c2[j] + a2 * c3[j];
        pdd[j] = 2.0 * c2[j] + b3 * c3[j];
    }
    return triple(g, dg, ddg);
}

/* ellipse_evaluate(center, axis_a, axis_b, x): center + a cos x + b sin x
 * and its two derivatives (float64 arrays of one size). */
PyObject *
ellipse_evaluate(PyObject *mod, PyObject *const *args, Py_ssize_t nargs)
{
    if (nargs != 4) {
        PyErr_SetString(PyExc_TypeError, "ellipse_evaluate(center, axis_a, axis_b, x)");
        return NULL;
    }
    for (int i = 0; i < 3; i++)
        if (!PyArray_Check(args[i]) ||
            PyArray_TYPE((PyArrayObject *)args[i]) != NPY_DOUBLE ||
            PyArray_NDIM((PyArrayObject *)args[i]) != 1 ||
            !PyArray_IS_C_CONTIGUOUS((PyArrayObject *)args[i]) ||
            PyArray_DIM((PyArrayObject *)args[i], 0) !=
                PyArray_DIM((PyArrayObject *)args[0], 0)) {
            PyErr_SetString(PyExc_TypeError,
                            "ellipse_evaluate: three float64 vectors of one size");
            return NULL;
        }
    double x = PyFloat_AsDouble(args[3]);
    if (x == -1.0 && PyErr_Occurred())
        return NULL;
    Py_ssize_t n = PyArray_DIM((PyArrayObject *)args[0], 0);
    const double *o = PyArray_DATA((PyArrayObject *)args[0]);
    const double *a = PyArray_DATA((PyArrayObject *)args[1]);
    const double *b = PyArray_DATA((PyArrayObject *)args[2]);
    double c = cos(x), s = sin(x);
    PyObject *g, *dg, *ddg;
    double *pg, *pd, *pdd;
    if (new3(n, &g, &dg, &ddg, &pg, &pd, &pdd) < 0)
        return NULL;
    for (Py_ssize_t j = 0; j < n; j++) {
        pg[j] = o[j] + (a[j] * c + b[j] * s);
        pd[j] = b[j] * c - a[j] * s;
        pdd[j] = -(a[j] * c + b[j] * s);
    }
    return triple(g, dg, ddg);
}
