/* LimitsCore: a jerk filter's limits compiled (trajscale.pathlimits.
 * PyLocalBounds, trajscale.viability.ViableSet.interval and .top, the end
 * zone's trajscale.jerklimits.ConstantJerkLimits and stop_distance). */
#include "jerk.h"

/* jerklimits.stop_distance(v, a, jd, ju, floor) into out. */
int
stop_distance(double v, double a, double jd, double ju, double floor_, double *out)
{
    if (a < 0.0 && a * a > 2.0 * ju * v * (1 + 1e-12) + 1e-300) {
        *out = INFINITY;
        return 0;
    }
    double s;
    if (py_sqrt(py_max(v + a * a / (2.0 * jd), 0.0) / (0.5 / jd + 0.5 / ju), &s) < 0)
        return -1;
    double a_min = -s, t1, t2, t3;
    if (a_min > a)
        a_min = a;
    if (a_min >= -floor_) {
        t1 = (a - a_min) / jd;
        t2 = 0.0;
        t3 = -a_min / ju;
    }
    else {
        a_min = -floor_;
        t1 = (a + floor_) / jd;
        t3 = floor_ / ju;
        t2 = (v + (a * a - floor_ * floor_) / (2.0 * jd) - floor_ * floor_ / (2.0 * ju)) /
             floor_;
        t2 = py_max(t2, 0.0);
    }
    double d = 0.0;
    const double durs[3] = {t1, t2, t3}, jerks[3] = {-jd, 0.0, ju};
    for (int k = 0; k < 3; k++) {
        double dur = durs[k], jerk = jerks[k], cube;
        if (py_pow(dur, 3.0, &cube) < 0)
            return -1;
        d += v * dur + 0.5 * a * dur * dur + jerk * cube / 6.0;
        v += a * dur + 0.5 * jerk * dur * dur;
        a += jerk * dur;
    }
    *out = d;
    return 0;
}

static inline int
const_stop_distance(const Const *c, double v, double a, double *out)
{
    return stop_distance(v, a, c->jd, c->ju, -c->acc_min, out);
}

static int
const_stoppable(const Const *c, double v, double room, int *out)
{
    double s, d;
    if (py_sqrt(2.0 * c->ju * v, &s) < 0)
        return -1;
    double lo = py_max(c->acc_min, -s);
    if (const_stop_distance(c, v, lo, &d) < 0)
        return -1;
    *out = d <= room;
    return 0;
}

/* ConstantJerkLimits.viable_velocity(x). */
int
const_top(const Const *c, double x, double *out)
{
    if (!isfinite(c->x_final)) {
        *out = c->vel_max;
        return 0;
    }
    double room = c->x_final - x;
    if (room <= 0.0) {
        *out = 0.0;
        return 0;
    }
    int ok;
    if (const_stoppable(c, c->vel_max, room, &ok) < 0)
        return -1;
    if (ok) {
        *out = c->vel_max;
        return 0;
    }
    double good = 0.0, bad = c->vel_max;
    for (int k = 0; k < 60; k++) {
        double mid = 0.5 * (good + bad);
        if (const_stoppable(c, mid, room, &ok) < 0)
            return -1;
        if (ok)
            good = mid;
        else
            bad = mid;
    }
    *out = good;
    return 0;
}

/* ConstantJerkLimits.viable(x, v) into lo, hi. */
int
const_viable(const Const *c, double x, double v, double *lo_out, double *hi_out)
{
    if (v < -1e-12 || v > c->vel_max * (1 + 1e-12)) {
        *lo_out = INFINITY;
        *hi_out = -INFINITY;
        return 0;
    }
    v = py_min(py_max(v, 0.0), c->vel_max);
    double s1, s2;
    if (py_sqrt(2.0 * c->jd * (c->vel_max - v), &s1) < 0 ||
        py_sqrt(2.0 * c->ju * v, &s2) < 0)
        return -1;
    double hi = py_min(c->acc_max, s1);
    double lo = py_max(c->acc_min, -s2);
    if (isfinite(c->x_final)) {
        double room = c->x_final - x, d;
        if (room < 0.0) {
            *lo_out = INFINITY;
            *hi_out = -INFINITY;
            return 0;
        }
        if (const_stop_distance(c, v, lo, &d) < 0)
            return -1;
        if (d > room * (1 + 1e-12) + 1e-15) {
            *lo_out = INFINITY;
            *hi_out = -INFINITY;
            return 0;
        }
        if (const_stop_distance(c, v, hi, &d) < 0)
            return -1;
        if (d > room) {
            double good = lo, bad = hi;
            for (int k = 0; k < 60; k++) {
                double mid = 0.5 * (good + bad);
                if (const_stop_distance(c, v, mid, &d) < 0)
                    return -1;
                if (d <= room)
                    good = mid;
                else
                    bad = mid;
            }
            hi = good;
        }
    }
    *lo_out = lo;
    *hi_out = hi;
    return 0;
}

/* (vt[i] + w (vt[i+1] - vt[i])) ** (2/3): ViableSet's interpolated top. */
static inline int
vt_top(const Limits *L, Py_ssize_t i, double w, double *out)
{
    const double *vt = L->vt;
    return py_pow(vt[i] + w * (vt[i + 1] - vt[i]), 2.0 / 3.0, out);
}

/* limits.viable(x, v): ViableSet.interval, or ConstantJerkLimits.viable. */
int
lim_viable(const Limits *L, double x, double v, double *lo_out, double *hi_out)
{
    if (L->kind == KIND_CONSTANT)
        return const_viable(&L->c, x, v, lo_out, hi_out);
    double f = x * L->inv_dx;
    if (!(0.0 <= f && f <= (double)L->last)) {
        if (f < 0.0)
            f = 0.0;
        else {
            if (v > 1e-12) {
                *lo_out = INFINITY;
                *hi_out = -INFINITY;
            }
            else
                *lo_out = *hi_out = 0.0;
            return 0;
        }
    }
    Py_ssize_t i = (Py_ssize_t)f;
    if (i >= L->zone) { /* _EndApproach.interval */
        if (!L->has_end) {
            if (v <= 1e-12)
                *lo_out = *hi_out = 0.0;
            else {
                *lo_out = INFINITY;
                *hi_out = -INFINITY;
            }
            return 0;
        }
        return const_viable(&L->end, x, v, lo_out, hi_out);
    }
    double w = f - (double)i, top;
    if (vt_top(L, i, w, &top) < 0)
        return -1;
    if (v > top * (1.0 + 1e-6) + 1e-300) {
        *lo_out = INFINITY;
        *hi_out = -INFINITY;
        return 0;
    }
    if (top <= 0.0) {
        *lo_out = *hi_out = 0.0;
        return 0;
    }
    double s;
    if (py_sqrt(py_max(1.0 - v / top, 0.0), &s) < 0)
        return -1;
    double r = (double)L->rows * (1.0 - s);
    if (!isfinite(r))
        return int_error(r);
    Py_ssize_t k = (Py_ssize_t)r;
    if (k >= L->rows)
        k = L->rows - 1;
    double u = r - (double)k;
    Py_ssize_t n = L->rows + 1;
    const double *a0 = L->lo + i * n, *a1 = a0 + n, *b0 = L->hi + i * n, *b1 = b0 + n;
    *lo_out = (1.0 - w) * (a0[k] + u * (a0[k + 1] - a0[k])) +
              w * (a1[k] + u * (a1[k + 1] - a1[k]));
    *hi_out = (1.0 - w) * (b0[k] + u * (b0[k + 1] - b0[k])) +
              w * (b1[k] + u * (b1[k + 1] - b1[k]));
    return 0;
}

/* limits.viable_velocity(x): ViableSet.top, or ConstantJerkLimits'. */
int
lim_top(const Limits *L, double x, double *out)
{
    if (L->kind == KIND_CONSTANT)
        return const_top(&L->c, x, out);
    double f = x * L->inv_dx;
    if (f <= 0.0)
        return py_pow(L->vt[0], 2.0 / 3.0, out);
    if (f >= (double)L->zone) { /* int(f) >= zone; _EndApproach.top */
        if (isinf(f))
            return int_error(f);
        if (!L->has_end) {
            *out = 0.0;
            return 0;
        }
        return const_top(&L->end, x, out);
    }
    if (isnan(f))
        return int_error(f);
    Py_ssize_t i = (Py_ssize_t)f;
    return vt_top(L, i, f - (double)i, out);
}

int
lim_local(const Limits *L, double x, Local *out)
{
    if (L->kind == KIND_CONSTANT) {
        out->c = &L->c;
        out->velocity_bound = L->c.vel_max;
        out->velocity_slope = 0.0;
        return 0;
    }
    out->c = NULL;
    Py_ssize_t i;
    double w;
    if (rows_cell(x, L->l_x_final, L->l_inv_dx, L->l_last, &i, &w) < 0)
        return int_error(py_min(py_max(x, 0.0), L->l_x_final) * L->l_inv_dx);
    double c0 = L->cap[i], c1 = L->cap[i + 1];
    out->velocity_bound = c0 + w * (c1 - c0);
    out->velocity_slope = (c1 - c0) * L->l_inv_dx;
    Py_ssize_t m = 5 * L->n_acc;
    rows_lerp(L->acc + i * m, m, w, out->acc);
    m = 7 * L->n_jerk;
    rows_lerp(L->jerk + i * m, m, w, out->jerk);
    out->n_acc = L->n_acc;
    out->n_jerk = L->n_jerk;
    return 0;
}

static void
limits_dealloc(Limits *L)
{
    PyMem_Free(L->block);
    Py_TYPE(L)->tp_free((PyObject *)L);
}

/* Count of float64 entries of a C-contiguous buffer of the given shape
 * (ndim entries; -1 takes any length), or -1 with a TypeError. */
static Py_ssize_t
read_table(PyObject *obj, int ndim, const Py_ssize_t *shape, Py_buffer *view,
           const char *what)
{
    if (PyObject_GetBuffer(obj, view, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) < 0)
        return -1;
    int ok = view->ndim == ndim && view->itemsize == 8 && view->format != NULL &&
             (strcmp(view->format, "d") == 0 || strcmp(view->format, "<d") == 0 ||
              strcmp(view->format, "=d") == 0);
    for (int k = 0; ok && k < ndim; k++)
        ok = shape[k] < 0 || view->shape[k] == shape[k];
    if (!ok) {
        PyBuffer_Release(view);
        PyErr_Format(PyExc_TypeError, "LimitsCore: %s: a C-contiguous float64 table "
                                      "of the expected shape", what);
        return -1;
    }
    return view->len / 8;
}

static int
parse_const(PyObject *t, Const *c)
{
    return PyArg_ParseTuple(t, "dddddddd;LimitsCore: constant bounds (vel_max, acc_min, "
                               "acc_max, jerk_min, jerk_max, x_final, jd, ju)",
                            &c->vel_max, &c->acc_min, &c->acc_max, &c->jerk_min,
                            &c->jerk_max, &c->x_final, &c->jd, &c->ju)
               ? 0
               : -1;
}

/* LimitsCore(constant, path, x_final, jerk_reserve): constant the tuple of
 * ConstantJerkLimits' numbers, path None; or constant None, path
 * (cap, acc, jerk, l_inv_dx, l_x_final, l_last, vt, lo, hi, rows, zone,
 * inv_dx, last, end) with end None or (zone_x, constant tuple). */
static PyObject *
limits_new(PyTypeObject *type, PyObject *args, PyObject *kw)
{
    PyObject *constant, *path;
    double x_final, reserve;
    if (!PyArg_ParseTuple(args, "OOdd", &constant, &path, &x_final, &reserve))
        return NULL;
    Limits *L = (Limits *)type->tp_alloc(type, 0);
    if (L == NULL)
        return NULL;
    L->x_final = x_final;
    L->jerk_reserve = reserve;
    if (constant != Py_None) {
        L->kind = KIND_CONSTANT;
        if (parse_const(constant, &L->c) < 0)
            goto fail;
        return (PyObject *)L;
    }
    L->kind = KIND_PATH;
    PyObject *cap, *acc, *jerk, *vt, *lo, *hi, *end;
    if (!PyArg_ParseTuple(path, "OOOddnOOOnndnO;LimitsCore: path tables", &cap, &acc,
                          &jerk, &L->l_inv_dx, &L->l_x_final, &L->l_last, &vt, &lo, &hi,
                          &L->rows, &L->zone, &L->inv_dx, &L->last, &end))
        goto fail;
    if (L->l_last < 1 || L->rows < 1 || L->last < 1 || L->zone < 1 ||
        L->zone > L->last) {
        PyErr_SetString(PyExc_ValueError, "LimitsCore: grid sizes");
        goto fail;
    }
    if (end != Py_None) {
        PyObject *ct;
        if (!PyArg_ParseTuple(end, "dO;LimitsCore: end (zone_x, constant)", &L->zone_x,
                              &ct) ||
            parse_const(ct, &L->end) < 0)
            goto fail;
        L->has_end = 1;
    }
    Py_buffer views[6];
    int got = 0;
    Py_ssize_t gl = L->l_last + 1, g = L->last + 1, nr = L->rows + 1;
    Py_ssize_t s_cap[1] = {gl}, s_acc[3] = {gl, -1, 5}, s_jerk[3] = {gl, -1, 7};
    Py_ssize_t s_vt[1] = {g}, s_lo[2] = {g, nr};
    PyObject *objs[6] = {cap, acc, jerk, vt, lo, hi};
    const int dims[6] = {1, 3, 3, 1, 2, 2};
    const Py_ssize_t *shapes[6] = {s_cap, s_acc, s_jerk, s_vt, s_lo, s_lo};
    const char *names[6] = {"cap", "acc", "jerk", "vt", "lo", "hi"};
    Py_ssize_t total = 0;
    for (; got < 6; got++) {
        Py_ssize_t n = read_table(objs[got], dims[got], shapes[got], &views[got],
                                  names[got]);
        if (n < 0)
            break;
        total += n;
    }
    if (got == 6) {
        L->n_acc = views[1].shape[1];
        L->n_jerk = views[2].shape[1];
        L->block = PyMem_Malloc((size_t)(total + 1) * sizeof(double));
        if (L->block == NULL)
            PyErr_NoMemory();
        else {
            double *p = L->block;
            double **dst[6] = {&L->cap, &L->acc, &L->jerk, &L->vt, &L->lo, &L->hi};
            for (int k = 0; k < 6; k++) {
                *dst[k] = p;
                memcpy(p, views[k].buf, (size_t)views[k].len);
                p += views[k].len / 8;
            }
        }
    }
    for (int k = 0; k < got; k++)
        PyBuffer_Release(&views[k]);
    if (L->block == NULL)
        goto fail;
    return (PyObject *)L;
fail:
    Py_DECREF(L);
    return NULL;
}

static PyObject *
limits_viable(Limits *L, PyObject *const *args, Py_ssize_t nargs)
{
    double x, v, lo, hi;
    if (nargs != 2) {
        PyErr_SetString(PyExc_TypeError, "viable(x, v)");
        return NULL;
    }
    if ((x = PyFloat_AsDouble(args[0])) == -1.0 && PyErr_Occurred())
        return NULL;
    if ((v = PyFloat_AsDouble(args[1])) == -1.0 && PyErr_Occurred())
        return NULL;
    if (lim_viable(L, x, v, &lo, &hi) < 0)
        return NULL;
    return Py_BuildValue("(dd)", lo, hi);
}

static PyObject *
limits_viable_velocity(Limits *L, PyObject *arg)
{
    double x = PyFloat_AsDouble(arg), top;
    if (x == -1.0 && PyErr_Occurred())
        return NULL;
    if (lim_top(L, x, &top) < 0)
        return NULL;
    return PyFloat_FromDouble(top);
}

PyObject *
limits_stop_distance(PyObject *mod, PyObject *const *args, Py_ssize_t nargs)
{
    double q[5], d;
    if (nargs != 5) {
        PyErr_SetString(PyExc_TypeError, "stop_distance(v, a, jd, ju, floor)");
        return NULL;
    }
    for (int k = 0; k < 5; k++)
        if ((q[k] = PyFloat_AsDouble(args[k])) == -1.0 && PyErr_Occurred())
            return NULL;
    if (stop_distance(q[0], q[1], q[2], q[3], q[4], &d) < 0)
        return NULL;
    return PyFloat_FromDouble(d);
}

static PyMethodDef limits_methods[] = {
    {"viable", (PyCFunction)(void (*)(void))limits_viable, METH_FASTCALL,
     "viable(x, v) -> (lo, hi): the viable accelerations [path units/s^2]."},
    {"viable_velocity", (PyCFunction)limits_viable_velocity, METH_O,
     "viable_velocity(x) -> the largest viable velocity [path units/s]."},
    {NULL},
};

PyTypeObject LimitsType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "trajscale._jerk.LimitsCore",
    .tp_basicsize = sizeof(Limits),
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_doc = "A jerk filter's limits, their tables copied "
              "(see trajscale.jerkfilter._compile_limits).",
    .tp_new = limits_new,
    .tp_dealloc = (destructor)limits_dealloc,
    .tp_methods = limits_methods,
};
