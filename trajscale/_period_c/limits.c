/* Position-limit proximity, compiled: trajscale.monitor.LimitMonitor.tripped. */
#include "common.h"

/* limit_tripped(q, q_dot, low, high) -> the first joint beyond its trip
 * level and not moving back, or -1 (four float64 vectors of one size). */
PyObject *
limit_tripped(PyObject *mod, PyObject *const *args, Py_ssize_t nargs)
{
    if (nargs != 4) {
        PyErr_SetString(PyExc_TypeError, "limit_tripped(q, q_dot, low, high)");
        return NULL;
    }
    Py_ssize_t n = PyObject_Length(args[2]);
    if (n < 0)
        return NULL;
    double stackbuf[64];
    double *buf = n <= 16 ? stackbuf : PyMem_Malloc(4 * (size_t)n * sizeof(double));
    if (buf == NULL)
        return PyErr_NoMemory();
    double *q = buf, *v = buf + n, *lo = buf + 2 * n, *hi = buf + 3 * n;
    PyObject *result = NULL;
    if (vec_need(args[0], q, n, "q") < 0 || vec_need(args[1], v, n, "q_dot") < 0 ||
        vec_need(args[2], lo, n, "low") < 0 || vec_need(args[3], hi, n, "high") < 0)
        goto done;
    long joint = -1;
    for (Py_ssize_t i = 0; i < n; i++)
        if ((q[i] < lo[i] && v[i] <= 0.0) || (q[i] > hi[i] && v[i] >= 0.0)) {
            joint = (long)i;
            break;
        }
    result = PyLong_FromLong(joint);
done:
    if (buf != stackbuf)
        PyMem_Free(buf);
    return result;
}

/* all_within(a, b, tol) -> whether |a_i - b_i| <= tol_i for every i (|a_i|
 * where b is None); NaN is not within. Vectors of one size. */
PyObject *
all_within(PyObject *mod, PyObject *const *args, Py_ssize_t nargs)
{
    if (nargs != 3) {
        PyErr_SetString(PyExc_TypeError, "all_within(a, b, tol)");
        return NULL;
    }
    Py_ssize_t n = PyObject_Length(args[2]);
    if (n < 0)
        return NULL;
    double stackbuf[48];
    double *buf = n <= 16 ? stackbuf : PyMem_Malloc(3 * (size_t)n * sizeof(double));
    if (buf == NULL)
        return PyErr_NoMemory();
    double *a = buf, *b = buf + n, *tol = buf + 2 * n;
    PyObject *result = NULL;
    int have_b = args[1] != Py_None;
    if (vec_need(args[0], a, n, "a") < 0 ||
        (have_b && vec_need(args[1], b, n, "b") < 0) ||
        vec_need(args[2], tol, n, "tol") < 0)
        goto done;
    int ok = 1;
    for (Py_ssize_t i = 0; i < n && ok; i++)
        ok = fabs(have_b ? a[i] - b[i] : a[i]) <= tol[i];
    result = PyBool_FromLong(ok);
done:
    if (buf != stackbuf)
        PyMem_Free(buf);
    return result;
}
