/* The jerk filter's bounds at one path position, compiled:
 * trajscale.pathlimits.PyLocalBounds (its interpolation and its two loops,
 * operation for operation: bit for bit). */
#include "common.h"
#include "rows.h"

typedef struct {
    PyObject_HEAD
    double velocity_bound, velocity_slope;
    Py_ssize_t n_acc, n_jerk;
    double *acc;  /* rows of (c, lim, b, g, f) */
    double *jerk; /* rows of (c, lim, pa, pf, p3, p2, p1) */
} Local;

static void
local_dealloc(Local *l)
{
    PyMem_Free(l->acc);
    Py_TYPE(l)->tp_free((PyObject *)l);
}

/* The family (grid + 1, rows, width) interpolated at i + w, into out. */
static int
interpolate(PyObject *obj, Py_ssize_t i, double w, Py_ssize_t width, double *out,
            Py_ssize_t *rows)
{
    PyArrayObject *a = (PyArrayObject *)obj;
    if (!PyArray_Check(obj) || PyArray_TYPE(a) != NPY_DOUBLE || PyArray_NDIM(a) != 3 ||
        !PyArray_IS_C_CONTIGUOUS(a) || PyArray_DIM(a, 2) != width ||
        PyArray_DIM(a, 0) < i + 2) {
        PyErr_SetString(PyExc_TypeError, "LocalBoundsCore: a family table "
                                         "(grid + 1, rows, width) of float64");
        return -1;
    }
    Py_ssize_t m = PyArray_DIM(a, 1) * width;
    *rows = PyArray_DIM(a, 1);
    if (out == NULL)
        return 0;
    rows_lerp((const double *)PyArray_DATA(a) + (size_t)i * m, m, w, out);
    return 0;
}

/* LocalBoundsCore(cap, acc, jerk, inv_dx, x_final, last, x). */
static PyObject *
local_new(PyTypeObject *type, PyObject *args, PyObject *kw)
{
    PyObject *cap_o, *acc_o, *jerk_o;
    double inv_dx, x_final, x;
    Py_ssize_t last;
    if (!PyArg_ParseTuple(args, "OOOddnd", &cap_o, &acc_o, &jerk_o, &inv_dx,
                          &x_final, &last, &x))
        return NULL;
    PyArrayObject *cap = (PyArrayObject *)cap_o;
    if (!PyArray_Check(cap_o) || PyArray_TYPE(cap) != NPY_DOUBLE ||
        PyArray_NDIM(cap) != 1 || PyArray_DIM(cap, 0) < last + 1 || last < 1) {
        PyErr_SetString(PyExc_TypeError, "LocalBoundsCore: cap (last + 1,) float64");
        return NULL;
    }
    Py_ssize_t i;
    double w;
    if (rows_cell(x, x_final, inv_dx, last, &i, &w) < 0) {
        PyErr_SetString(PyExc_ValueError, "cannot convert float NaN to integer");
        return NULL;
    }
    Py_ssize_t ra, rj;
    if (interpolate(acc_o, i, w, 5, NULL, &ra) < 0 ||
        interpolate(jerk_o, i, w, 7, NULL, &rj) < 0)
        return NULL;
    Local *l = (Local *)type->tp_alloc(type, 0);
    if (l == NULL)
        return NULL;
    l->acc = PyMem_Malloc((size_t)(5 * ra + 7 * rj + 1) * sizeof(double));
    if (l->acc == NULL) {
        Py_DECREF(l);
        return PyErr_NoMemory();
    }
    l->jerk = l->acc + 5 * ra;
    l->n_acc = ra;
    l->n_jerk = rj;
    interpolate(acc_o, i, w, 5, l->acc, &ra);
    interpolate(jerk_o, i, w, 7, l->jerk, &rj);
    const char *pc = PyArray_BYTES(cap);
    npy_intp s = PyArray_STRIDE(cap, 0);
    double c0 = *(const double *)(pc + i * s), c1 = *(const double *)(pc + (i + 1) * s);
    l->velocity_bound = c0 + w * (c1 - c0);
    l->velocity_slope = (c1 - c0) * inv_dx;
    return (PyObject *)l;
}

static PyObject *
pair(double lo, double hi)
{
    return Py_BuildValue("(dd)", lo, hi);
}

/* acceleration_bounds(v) -> (U-, U+) [path units/s^2]. */
static PyObject *
local_acceleration_bounds(Local *l, PyObject *arg)
{
    double v = PyFloat_AsDouble(arg);
    if (v == -1.0 && PyErr_Occurred())
        return NULL;
    double lo, hi;
    rows_acceleration(l->acc, l->n_acc, v, &lo, &hi);
    return pair(lo, hi);
}

/* jerk_bounds(v, a) -> (J-, J+) [path units/s^3]. */
static PyObject *
local_jerk_bounds(Local *l, PyObject *const *args, Py_ssize_t nargs)
{
    if (nargs != 2) {
        PyErr_SetString(PyExc_TypeError, "jerk_bounds(v, a)");
        return NULL;
    }
    double v = PyFloat_AsDouble(args[0]);
    if (v == -1.0 && PyErr_Occurred())
        return NULL;
    double a = PyFloat_AsDouble(args[1]);
    if (a == -1.0 && PyErr_Occurred())
        return NULL;
    double lo, hi;
    rows_jerk(l->jerk, l->n_jerk, v, a, &lo, &hi);
    return pair(lo, hi);
}

static PyMemberDef local_members[] = {
    {"velocity_bound", T_DOUBLE, offsetof(Local, velocity_bound), READONLY,
     "xdot+ at x [path units/s]."},
    {"velocity_slope", T_DOUBLE, offsetof(Local, velocity_slope), READONLY,
     "d xdot+ / dx at x [1/s]."},
    {NULL},
};

static PyMethodDef local_methods[] = {
    {"acceleration_bounds", (PyCFunction)local_acceleration_bounds, METH_O,
     "acceleration_bounds(v) -> (U-, U+) [path units/s^2] at path velocity v."},
    {"jerk_bounds", (PyCFunction)(void (*)(void))local_jerk_bounds, METH_FASTCALL,
     "jerk_bounds(v, a) -> (J-, J+) [path units/s^3] at (v, a)."},
    {NULL},
};

PyTypeObject LocalType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "trajscale._period.LocalBoundsCore",
    .tp_basicsize = sizeof(Local),
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_doc = "The jerk filter's bounds at one path position "
              "(see trajscale.pathlimits.PyLocalBounds).",
    .tp_new = local_new,
    .tp_dealloc = (destructor)local_dealloc,
    .tp_methods = local_methods,
    .tp_members = local_members,
};
