/* The torque residual, compiled: trajscale.monitor.PyTorqueResidual.
 *
 * ResidualCore holds the state; trajscale.monitor.TorqueResidual derives
 * from it and calls _setup() with the constants of the reference's
 * __init__. update() follows the reference's line for line.
 */
#include "kernels.h"


static void
residual_dealloc(Residual *r)
{
    PyMem_Free(r->block);
    Py_TYPE(r)->tp_free((PyObject *)r);
}

/* _setup(limit, alpha, persist, noise_gain, tolerance, floor). */
static PyObject *
residual_setup(Residual *r, PyObject *args, PyObject *kwds)
{
    static char *kwlist[] = {"limit", "alpha", "persist", "noise_gain", "tolerance",
                             "floor", NULL};
    PyObject *limit;
    double alpha, gain, tol, floor;
    long long persist;
    if (!PyArg_ParseTupleAndKeywords(args, kwds, "OdLddd:_setup", kwlist, &limit, &alpha,
                                     &persist, &gain, &tol, &floor))
        return NULL;
    Py_ssize_t n = PyObject_Length(limit);
    if (n <= 0) {
        if (!PyErr_Occurred())
            PyErr_SetString(PyExc_ValueError, "the residual needs a torque limit");
        return NULL;
    }
    PyMem_Free(r->block);
    r->block = PyMem_Calloc((size_t)(10 * n), sizeof(double));
    if (r->block == NULL)
        return PyErr_NoMemory();
    double *p = r->block;
    double **slots[] = {&r->limit, &r->floor, &r->value, &r->model, &r->last,
                        &r->before, &r->noise.mean, &r->noise.floor, &r->work};
    for (size_t i = 0; i < sizeof(slots) / sizeof(slots[0]); i++) {
        *slots[i] = p;
        p += n;
    }
    r->n = n;
    if (vec_need(limit, r->limit, n, "torque_limit") < 0)
        return NULL;
    for (Py_ssize_t i = 0; i < n; i++) {
        r->floor[i] = floor * r->limit[i];
        r->noise.floor[i] = 1e-3 * r->limit[i];
    }
    r->noise.window = 200;
    r->noise.clip = 6.0;
    r->noise.count = 0;
    r->alpha = alpha;
    r->persist = persist;
    r->noise_gain = gain;
    r->tolerance = tol;
    r->level = 0.0;
    r->above = 0;
    r->have_last = r->have_before = 0;
    Py_RETURN_NONE;
}

static int
ready(Residual *r)
{
    if (r->block == NULL) {
        PyErr_SetString(PyExc_RuntimeError, "ResidualCore: _setup() not called");
        return 0;
    }
    return 1;
}

static PyObject *
residual_reset(Residual *r, PyObject *unused)
{
    if (!ready(r))
        return NULL;
    size_t nb = (size_t)r->n * sizeof(double);
    memset(r->value, 0, nb);
    memset(r->model, 0, nb);
    r->have_last = r->have_before = 0;
    r->above = 0;
    Py_RETURN_NONE;
}

/* update(correction, model_torque) -> bool (a mismatch). */
static PyObject *
residual_update(Residual *r, PyObject *const *args, Py_ssize_t nargs)
{
    if (nargs != 2) {
        PyErr_SetString(PyExc_TypeError,
                        "update() takes 2 arguments (correction, model_torque)");
        return NULL;
    }
    if (!ready(r))
        return NULL;
    Py_ssize_t n = r->n;
    double stackbuf[32];
    double *c = n <= 16 ? stackbuf : PyMem_Malloc(2 * (size_t)n * sizeof(double));
    if (c == NULL)
        return PyErr_NoMemory();
    double *f = c + n;
    PyObject *result = NULL;
    if (vec_need(args[0], c, n, "correction") < 0 ||
        vec_need(args[1], f, n, "model_torque") < 0)
        goto done;
    result = PyBool_FromLong(residual_run(r, c, f));
done:
    if (c != stackbuf)
        PyMem_Free(c);
    return result;
}

int
residual_run(Residual *r, const double *c, const double *f)
{
    Py_ssize_t n = r->n;
    if (r->have_before) {
        for (Py_ssize_t i = 0; i < n; i++)
            r->work[i] = c[i] - 2.0 * r->last[i] + r->before[i];
        noise_update(&r->noise, r->work, n);
    }
    /* _last, _before = c, last */
    r->have_before = r->have_last;
    memcpy(r->before, r->last, (size_t)n * sizeof(double));
    memcpy(r->last, c, (size_t)n * sizeof(double));
    r->have_last = 1;
    double a = r->alpha, g = r->noise_gain, tol = r->tolerance, level = 0.0;
    int above = 0;
    for (Py_ssize_t i = 0; i < n; i++) {
        double v = r->value[i], ff = r->model[i], m = r->limit[i];
        v += a * (c[i] - v);
        ff += a * (fabs(f[i]) - ff);
        r->value[i] = v;
        r->model[i] = ff;
        double x = fabs(v);
        if (x > level * m)
            level = x / m;
        if (x > tol * ff + r->floor[i] && x > g * r->noise.mean[i])
            above = 1;
    }
    r->level = level;
    r->above = above ? r->above + 1 : 0;
    return r->above >= r->persist;
}

static PyObject *
get_value(Residual *r, void *unused)
{
    if (!ready(r))
        return NULL;
    return list_new(r->value, r->n);
}

static PyObject *
get_persists(Residual *r, void *unused)
{
    return PyBool_FromLong(r->above >= r->persist);
}

static PyGetSetDef residual_getset[] = {
    {"value", (getter)get_value, NULL,
     "The low-passed correction per joint [N or N m].", NULL},
    {"persists", (getter)get_persists, NULL,
     "Whether the residual has been above its tolerance long enough.", NULL},
    {NULL},
};

static PyMemberDef residual_members[] = {
    {"level", T_DOUBLE, offsetof(Residual, level), READONLY,
     "max_i |value_i| / torque_limit_i of the last period."},
    {"tolerance", T_DOUBLE, offsetof(Residual, tolerance), 0,
     "Fraction of the model's torque that counts as a mismatch."},
    {NULL},
};

static PyMethodDef residual_methods[] = {
    {"_setup", (PyCFunction)(void (*)(void))residual_setup, METH_VARARGS | METH_KEYWORDS,
     "The constants."},
    {"update", (PyCFunction)(void (*)(void))residual_update, METH_FASTCALL,
     "update(correction, model_torque) -> whether the residual is a mismatch."},
    {"reset", (PyCFunction)residual_reset, METH_NOARGS, "Forget the residual."},
    {NULL},
};

PyTypeObject ResidualType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "trajscale._period.ResidualCore",
    .tp_basicsize = sizeof(Residual),
    .tp_flags = Py_TPFLAGS_DEFAULT | Py_TPFLAGS_BASETYPE,
    .tp_doc = "The torque residual's state and update (see trajscale.monitor).",
    .tp_new = PyType_GenericNew,
    .tp_dealloc = (destructor)residual_dealloc,
    .tp_methods = residual_methods,
    .tp_members = residual_members,
    .tp_getset = residual_getset,
};
