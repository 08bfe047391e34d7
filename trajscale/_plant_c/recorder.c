/* -------------------------------------------------------------- Recorder
 *
 * Recorder(scalars, vectors): simulate's per-period recording
 * (scaling.py), into its preallocated series: scalars steps x 12, vectors
 * 8 x steps x n (C-contiguous float64, held until the recorder goes);
 *   row(k, t, cmd, level, plant, q_meas, q_dot_meas) -> None
 * writes row k as the Python does: scalars[k] = (t, cmd.r, cmd.x,
 * cmd.x_dot, cmd.x_ddot, cmd.bounds.acc_min, .acc_max, .vel_max,
 * cmd.filter_status, cmd.status, level, cmd.x_dddot), vectors[:, k] =
 * (plant.q, plant.q_dot, cmd.q_d, cmd.q_dot_d, cmd.tau_cmd, cmd.tau,
 * q_meas, q_dot_meas). A field that is not a number, or not n float64
 * numbers, raises (the caller's Python then records the row).
 */

#include "common.h"

static PyObject *rec_names[17]; /* interned attribute names, see below */
enum {
    R_R, R_X, R_X_DOT, R_X_DDOT, R_BOUNDS, R_ACC_MIN, R_ACC_MAX, R_VEL_MAX,
    R_FILTER_STATUS, R_STATUS, R_X_DDDOT, R_Q, R_Q_DOT, R_Q_D, R_Q_DOT_D,
    R_TAU_CMD, R_TAU
};
static const char *rec_spelling[17] = {
    "r",       "x",       "x_dot",   "x_ddot",        "bounds", "acc_min",
    "acc_max", "vel_max", "filter_status", "status", "x_dddot", "q",
    "q_dot",   "q_d",     "q_dot_d", "tau_cmd",       "tau"};

typedef struct {
    PyObject_HEAD
    Py_buffer scalars, vectors;
    int held; /* how many of the two are held */
    Py_ssize_t steps, n;
} RecObject;

static void
rec_release(RecObject *self)
{
    if (self->held > 0)
        PyBuffer_Release(&self->scalars);
    if (self->held > 1)
        PyBuffer_Release(&self->vectors);
    self->held = 0;
}

static void
rec_dealloc(RecObject *self)
{
    rec_release(self);
    Py_TYPE(self)->tp_free((PyObject *)self);
}

static int
rec_init(RecObject *self, PyObject *args, PyObject *kwds)
{
    PyObject *scalars, *vectors;
    static char *kwlist[] = {"scalars", "vectors", NULL};
    if (!PyArg_ParseTupleAndKeywords(args, kwds, "OO", kwlist, &scalars,
                                     &vectors))
        return -1;
    rec_release(self);
    int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | PyBUF_WRITABLE |
                PyBUF_ND;
    if (PyObject_GetBuffer(scalars, &self->scalars, flags) < 0)
        return -1;
    self->held = 1;
    if (PyObject_GetBuffer(vectors, &self->vectors, flags) < 0) {
        rec_release(self);
        return -1;
    }
    self->held = 2;
    Py_buffer *a = &self->scalars, *b = &self->vectors;
    if (a->ndim != 2 || a->shape[1] != 12 || b->ndim != 3 || b->shape[0] != 8 ||
        b->shape[1] != a->shape[0] || a->itemsize != (Py_ssize_t)sizeof(double) ||
        b->itemsize != (Py_ssize_t)sizeof(double) ||
        (a->format != NULL && strcmp(a->format, "d") != 0) ||
        (b->format != NULL && strcmp(b->format, "d") != 0)) {
        rec_release(self);
        PyErr_SetString(PyExc_ValueError,
                        "Recorder: scalars must be steps x 12 and vectors 8 x "
                        "steps x n float64 numbers");
        return -1;
    }
    self->steps = a->shape[0];
    self->n = b->shape[2];
    return 0;
}

/* dst = float(getattr(obj, name)). */
static int
rec_number(PyObject *obj, int name, double *dst)
{
    PyObject *x = PyObject_GetAttr(obj, rec_names[name]);
    if (x == NULL)
        return -1;
    double d = PyFloat_AsDouble(x);
    Py_DECREF(x);
    if (d == -1.0 && PyErr_Occurred())
        return -1;
    *dst = d;
    return 0;
}

/* dst[:n] = the n float64 numbers of obj (or of getattr(obj, name)). */
static int
rec_vector(PyObject *obj, int name, double *dst, Py_ssize_t n)
{
    PyObject *x = name < 0 ? obj : PyObject_GetAttr(obj, rec_names[name]);
    if (x == NULL)
        return -1;
    Py_buffer view;
    int r = vec(x, &view, n, 0, name < 0 ? "a measurement" : rec_spelling[name]);
    if (r == 0) {
        memcpy(dst, view.buf, sizeof(double) * (size_t)n);
        PyBuffer_Release(&view);
    }
    if (name >= 0)
        Py_DECREF(x);
    return r;
}

static PyObject *
rec_row(RecObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    if (nargs != 7) {
        PyErr_SetString(PyExc_TypeError,
                        "row(k, t, cmd, level, plant, q_meas, q_dot_meas)");
        return NULL;
    }
    if (self->held != 2) {
        PyErr_SetString(PyExc_RuntimeError, "Recorder not initialised");
        return NULL;
    }
    Py_ssize_t k = PyLong_AsSsize_t(args[0]);
    if (k == -1 && PyErr_Occurred())
        return NULL;
    if (k < 0 || k >= self->steps) {
        PyErr_SetString(PyExc_IndexError, "Recorder.row: k out of range");
        return NULL;
    }
    PyObject *cmd = args[2], *plant = args[4];
    double row[12];
    row[0] = PyFloat_AsDouble(args[1]);
    row[10] = PyFloat_AsDouble(args[3]);
    if (PyErr_Occurred())
        return NULL;
    static const int first[4] = {R_R, R_X, R_X_DOT, R_X_DDOT};
    for (int i = 0; i < 4; i++)
        if (rec_number(cmd, first[i], &row[1 + i]) < 0)
            return NULL;
    PyObject *bounds = PyObject_GetAttr(cmd, rec_names[R_BOUNDS]);
    if (bounds == NULL)
        return NULL;
    int bad = rec_number(bounds, R_ACC_MIN, &row[5]) < 0 ||
              rec_number(bounds, R_ACC_MAX, &row[6]) < 0 ||
              rec_number(bounds, R_VEL_MAX, &row[7]) < 0;
    Py_DECREF(bounds);
    if (bad || rec_number(cmd, R_FILTER_STATUS, &row[8]) < 0 ||
        rec_number(cmd, R_STATUS, &row[9]) < 0 ||
        rec_number(cmd, R_X_DDDOT, &row[11]) < 0)
        return NULL;
    Py_ssize_t n = self->n, steps = self->steps;
    double *v = (double *)self->vectors.buf + k * n;
    Py_ssize_t stride = steps * n; /* from one series to the next */
    if (rec_vector(plant, R_Q, v, n) < 0 ||
        rec_vector(plant, R_Q_DOT, v + stride, n) < 0 ||
        rec_vector(cmd, R_Q_D, v + 2 * stride, n) < 0 ||
        rec_vector(cmd, R_Q_DOT_D, v + 3 * stride, n) < 0 ||
        rec_vector(cmd, R_TAU_CMD, v + 4 * stride, n) < 0 ||
        rec_vector(cmd, R_TAU, v + 5 * stride, n) < 0 ||
        rec_vector(args[5], -1, v + 6 * stride, n) < 0 ||
        rec_vector(args[6], -1, v + 7 * stride, n) < 0)
        return NULL;
    memcpy((double *)self->scalars.buf + k * 12, row, sizeof(row));
    Py_RETURN_NONE;
}

static PyMethodDef rec_methods[] = {
    {"row", (PyCFunction)(void (*)(void))rec_row, METH_FASTCALL,
     "row(k, t, cmd, level, plant, q_meas, q_dot_meas) -> None"},
    {NULL},
};

PyTypeObject RecType = {
    PyVarObject_HEAD_INIT(NULL, 0).tp_name = "trajscale._plant.Recorder",
    .tp_basicsize = sizeof(RecObject),
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_doc = "Recorder(scalars, vectors): simulate's per-period recording, "
              "compiled (trajscale.scaling).",
    .tp_methods = rec_methods,
    .tp_init = (initproc)rec_init,
    .tp_new = PyType_GenericNew,
    .tp_dealloc = (destructor)rec_dealloc,
};

int
rec_intern(void)
{
    for (int i = 0; i < 17; i++)
        if ((rec_names[i] = PyUnicode_InternFromString(rec_spelling[i])) ==
            NULL)
            return -1;
    return 0;
}
