/* Shared by the compiled online period (trajscale._period): NumPy, vectors.
 *
 * Each file here transcribes one pure-Python reference, operation for
 * operation (setup.py builds without floating-point contraction):
 *   screen.c    trajscale.screen.PyMeasurementScreen (and NoiseScale)
 *   residual.c  trajscale.monitor.PyTorqueResidual
 *   estimator.c trajscale.bounds.BoundsEstimator's per-period arithmetic
 *   path.c      trajscale.path.Spline.evaluate and Ellipse.evaluate
 *   limits.c    trajscale.monitor.LimitMonitor.tripped and all_within
 *   local.c     trajscale.pathlimits.PyLocalBounds
 *   follow.c    trajscale.follow (FollowSetup) and OnlineScaler's common period
 *   module.c    the module.
 * Each kernel's constants arrive by one keyword call (_setup(name=...),
 * the names the reference's; FollowCore: one trajscale.follow.FollowSetup)
 * and no kernel writes into a Python object it does not own.
 * Where the reference uses NumPy's matrix product the sums here run in
 * index order: equal to it within rounding, not always bit for bit.
 */
#ifndef TRAJSCALE_PERIOD_COMMON_H
#define TRAJSCALE_PERIOD_COMMON_H

#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <structmember.h>
#include <math.h>

#define NPY_NO_DEPRECATED_API NPY_1_7_API_VERSION
#define PY_ARRAY_UNIQUE_SYMBOL trajscale_period_ARRAY_API
#ifndef PERIOD_MODULE_MAIN
#define NO_IMPORT_ARRAY
#endif
#include <numpy/arrayobject.h>

#include "pyfloat.h"

/* A new float64 array of n entries copied from v (NULL on error). */
static inline PyObject *
vec_new(const double *v, Py_ssize_t n)
{
    npy_intp dim = n;
    PyObject *a = PyArray_SimpleNew(1, &dim, NPY_DOUBLE);
    if (a != NULL && n > 0)
        memcpy(PyArray_DATA((PyArrayObject *)a), v, (size_t)n * sizeof(double));
    return a;
}

/* A new float64 array of n zeros. */
static inline PyObject *
vec_zeros(Py_ssize_t n)
{
    npy_intp dim = n;
    return PyArray_ZEROS(1, &dim, NPY_DOUBLE, 0);
}

/* obj as n doubles into out, as np.asarray(obj, dtype=float) with shape
 * (n,) would give them. Returns 1 when read, 0 when obj is not such a
 * vector (a TypeError or ValueError of the conversion is cleared, as the
 * reference's try/except does), -1 on any other error. */
static inline int
vec_read(PyObject *obj, double *out, Py_ssize_t n)
{
    PyArrayObject *a;
    if (PyArray_Check(obj) && PyArray_TYPE((PyArrayObject *)obj) == NPY_DOUBLE) {
        a = (PyArrayObject *)obj;
        Py_INCREF(a);
    }
    else {
        a = (PyArrayObject *)PyArray_FROMANY(obj, NPY_DOUBLE, 0, 0, 0);
        if (a == NULL) {
            if (PyErr_ExceptionMatches(PyExc_TypeError) ||
                PyErr_ExceptionMatches(PyExc_ValueError)) {
                PyErr_Clear();
                return 0;
            }
            return -1;
        }
    }
    if (PyArray_NDIM(a) != 1 || PyArray_DIM(a, 0) != n) {
        Py_DECREF(a);
        return 0;
    }
    const char *p = PyArray_BYTES(a);
    npy_intp s = PyArray_STRIDE(a, 0);
    for (Py_ssize_t i = 0; i < n; i++)
        out[i] = *(const double *)(p + i * s);
    Py_DECREF(a);
    return 1;
}

/* Like vec_read, but anything not a vector of n is a ValueError naming what. */
static inline int
vec_need(PyObject *obj, double *out, Py_ssize_t n, const char *what)
{
    int ok = vec_read(obj, out, n);
    if (ok == 0)
        PyErr_Format(PyExc_ValueError, "%s: expected %zd numbers", what, n);
    return ok == 1 ? 0 : -1;
}

/* obj unpacked as Python's "a, b, c = obj" would: a fast sequence of its 3
 * items (a new reference; the items borrowed from it), or NULL with the
 * error (what names the value). */
static inline PyObject *
seq3(PyObject *obj, const char *what)
{
    PyObject *seq = PySequence_Fast(obj, what);
    if (seq != NULL && PySequence_Fast_GET_SIZE(seq) != 3) {
        PyErr_Format(PyExc_ValueError, "%s: expected 3 values, got %zd", what,
                     PySequence_Fast_GET_SIZE(seq));
        Py_CLEAR(seq);
    }
    return seq;
}

/* A list of n Python floats. */
static inline PyObject *
list_new(const double *v, Py_ssize_t n)
{
    PyObject *l = PyList_New(n);
    if (l == NULL)
        return NULL;
    for (Py_ssize_t i = 0; i < n; i++) {
        PyObject *f = PyFloat_FromDouble(v[i]);
        if (f == NULL) {
            Py_DECREF(l);
            return NULL;
        }
        PyList_SET_ITEM(l, i, f);
    }
    return l;
}


/* Robust running mean of |d| (trajscale.screen.NoiseScale). */
typedef struct {
    double *mean;
    double *floor;
    long long count;
    long long window;
    double clip;
} Noise;

static inline void
noise_update(Noise *s, const double *d, Py_ssize_t n)
{
    s->count += 1;
    double w = 1.0 / (double)(s->count < s->window ? s->count : s->window);
    double c = s->clip;
    for (Py_ssize_t i = 0; i < n; i++) {
        double m = s->mean[i], f = s->floor[i];
        double lim = c * (m > f ? m : f);
        double x = fabs(d[i]);
        s->mean[i] = m + w * (py_min(x, lim) - m);
    }
}

extern PyTypeObject ScreenType;
extern PyTypeObject ResidualType;
extern PyTypeObject EstimatorType;
extern PyTypeObject LocalType;
PyObject *spline_evaluate(PyObject *mod, PyObject *const *args, Py_ssize_t nargs);
PyObject *ellipse_evaluate(PyObject *mod, PyObject *const *args, Py_ssize_t nargs);
PyObject *limit_tripped(PyObject *mod, PyObject *const *args, Py_ssize_t nargs);
PyObject *all_within(PyObject *mod, PyObject *const *args, Py_ssize_t nargs);

#endif
