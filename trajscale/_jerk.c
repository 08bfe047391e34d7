/* trajscale._jerk: the third-order filter's step, compiled.
 *
 * Transcribes, operation for operation (setup.py builds without
 * floating-point contraction), trajscale.jerkfilter.PyJerkFilter.step and
 * its pieces (_advance, _admissible, _shield, _nominal, _nominal_velocity,
 * _viable, _stops_in), the bounds it reads (trajscale.pathlimits.
 * PyLocalBounds, trajscale.viability.ViableSet.interval and .top, and
 * trajscale.jerkfilter.ConstantJerkLimits with its stop_distance), so that
 * every state, jerk and status bit is the reference's, bit for bit. Ruckig
 * is called through its Python objects, as the reference does.
 *
 * LimitsCore is a copy of one limits object's tables (built by
 * trajscale.jerkfilter._compile_limits, for the types it knows); JerkCore is
 * the filter's state and step. For limits it does not know, or arguments it
 * does not take as plain numbers, the step is the reference's itself.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <structmember.h>
#include <math.h>
#include "_period_c/pyfloat.h"
#include "_period_c/rows.h"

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
static int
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
static int
int_error(double f)
{
    if (isnan(f))
        PyErr_SetString(PyExc_ValueError, "cannot convert float NaN to integer");
    else
        PyErr_SetString(PyExc_OverflowError, "cannot convert float infinity to integer");
    return -1;
}

/* ------------------------------------------------------------ the limits */

/* trajscale.jerkfilter.ConstantJerkLimits. */
typedef struct {
    double vel_max, acc_min, acc_max, jerk_min, jerk_max, x_final, jd, ju;
} Const;

enum { KIND_CONSTANT = 1, KIND_PATH = 2 };

typedef struct {
    PyObject_HEAD
    int kind;
    double x_final, jerk_reserve;
    Const c; /* KIND_CONSTANT: the limits themselves */
    /* KIND_PATH: PathLimits' tables (local), ViableSet's (viable, top) */
    Py_ssize_t l_last, n_acc, n_jerk;
    double l_inv_dx, l_x_final;
    double *cap;  /* (l_last + 1,) */
    double *acc;  /* (l_last + 1, n_acc, 5) */
    double *jerk; /* (l_last + 1, n_jerk, 7) */
    Py_ssize_t rows, zone, last;
    double inv_dx;
    double *vt, *lo, *hi; /* (last + 1,), (last + 1, rows + 1) twice */
    int has_end;          /* the end zone's constant bounds */
    double zone_x;
    Const end;
    double *block;
} Limits;

/* The module function stop_distance(v, a, jd, ju, floor). */
static int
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
static int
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
static int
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
static int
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
static int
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

/* limits.local(x): PyLocalBounds (PathLimits.local), or the constant's. */
typedef struct {
    double velocity_bound, velocity_slope;
    const Const *c; /* the constant bounds, or NULL: */
    double *acc, *jerk;
    Py_ssize_t n_acc, n_jerk;
} Local;

static int
lim_local(const Limits *L, double x, Local *out)
{
    if (L->kind == KIND_CONSTANT) {
        out->c = &L->c;
        out->velocity_bound = L->c.vel_max;
        out->velocity_slope = 0.0;
        return 0;
    }
    out->c = NULL;
    double f = py_min(py_max(x, 0.0), L->l_x_final) * L->l_inv_dx;
    if (!isfinite(f))
        return int_error(f);
    Py_ssize_t i = (Py_ssize_t)f;
    if (L->l_last - 1 < i)
        i = L->l_last - 1;
    double w = f - (double)i;
    double c0 = L->cap[i], c1 = L->cap[i + 1];
    out->velocity_bound = c0 + w * (c1 - c0);
    out->velocity_slope = (c1 - c0) * L->l_inv_dx;
    Py_ssize_t m = 5 * L->n_acc;
    const double *p = L->acc + i * m, *q = p + m;
    for (Py_ssize_t k = 0; k < m; k++)
        out->acc[k] = p[k] + w * (q[k] - p[k]);
    m = 7 * L->n_jerk;
    p = L->jerk + i * m;
    q = p + m;
    for (Py_ssize_t k = 0; k < m; k++)
        out->jerk[k] = p[k] + w * (q[k] - p[k]);
    out->n_acc = L->n_acc;
    out->n_jerk = L->n_jerk;
    return 0;
}

/* PyLocalBounds.acceleration_bounds(v). */
static void
acceleration_bounds(const Local *l, double v, double *lo_out, double *hi_out)
{
    if (l->c != NULL) {
        *lo_out = l->c->acc_min;
        *hi_out = l->c->acc_max;
        return;
    }
    rows_acceleration(l->acc, l->n_acc, v, lo_out, hi_out);
}

/* PyLocalBounds.jerk_bounds(v, a). */
static void
jerk_bounds(const Local *l, double v, double a, double *lo_out, double *hi_out)
{
    if (l->c != NULL) {
        *lo_out = l->c->jerk_min;
        *hi_out = l->c->jerk_max;
        return;
    }
    rows_jerk(l->jerk, l->n_jerk, v, a, lo_out, hi_out);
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

/* The scratch a Local needs (doubles). */
static inline Py_ssize_t
local_size(const Limits *L)
{
    return L->kind == KIND_PATH ? 5 * L->n_acc + 7 * L->n_jerk : 0;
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

static PyObject *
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

static PyTypeObject LimitsType = {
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

/* ------------------------------------------------------------ the filter */

/* JerkStatus's bits. */
enum {
    RDOT_SATURATED = 1,
    LOOK_AHEAD = 256,
    JERK_EMPTY = 512,
    NOT_VIABLE = 1024,
    NOMINAL_FAILED = 2048,
    BRAKE = 4096,
    LIMIT_CONFLICT = 8192,
};

#define MAX_ABS 1e100

typedef struct {
    PyObject_HEAD
    double x, x_dot, x_ddot, jerk, a_mean;
    double b_lo, b_hi, b_v; /* bounds */
    int status;
    char conflict;
    double dt;
    PyObject *otg, *inp, *out, *vel_inp; /* Ruckig's objects */
    PyObject *lim_obj, *lim_core;        /* the last limits and their core */
    double *scratch;                     /* two Locals' tables */
    Py_ssize_t scratch_n;
} Jerk;

static PyObject *fallback_step; /* PyJerkFilter.step */
static PyObject *compile_limits; /* limits -> LimitsCore or None */
static PyObject *s_update, *s_cur_p, *s_cur_v, *s_cur_a, *s_tgt_v, *s_tgt_a, *s_max_a,
    *s_min_a, *s_max_j, *s_max_v, *s_min_v, *s_new_p, *s_new_v, *s_new_a, *s_brake;

static int
jerk_traverse(Jerk *f, visitproc visit, void *arg)
{
    Py_VISIT(f->otg);
    Py_VISIT(f->inp);
    Py_VISIT(f->out);
    Py_VISIT(f->vel_inp);
    Py_VISIT(f->lim_obj);
    Py_VISIT(f->lim_core);
    return 0;
}

static int
jerk_clear(Jerk *f)
{
    Py_CLEAR(f->otg);
    Py_CLEAR(f->inp);
    Py_CLEAR(f->out);
    Py_CLEAR(f->vel_inp);
    Py_CLEAR(f->lim_obj);
    Py_CLEAR(f->lim_core);
    return 0;
}

static void
jerk_dealloc(Jerk *f)
{
    PyObject_GC_UnTrack(f);
    jerk_clear(f);
    PyMem_Free(f->scratch);
    Py_TYPE(f)->tp_free((PyObject *)f);
}

/* The state after one period at constant jerk j (_advance). */
static inline void
advance(const Jerk *f, double j, double *s)
{
    double T = f->dt, x = f->x, v = f->x_dot, a = f->x_ddot;
    s[0] = x + T * (v + T * (0.5 * a + T * j / 6.0));
    s[1] = v + T * (a + 0.5 * T * j);
    s[2] = a + T * j;
}

/* _viable(limits, x1, v1, a1, tol), over a Limits or a Const (the zone). */
static int
viable_state(const Limits *L, const Const *c, double x1, double v1, double a1,
             double tol, int *out)
{
    double top, lo, hi;
    if ((c ? const_top(c, x1, &top) : lim_top(L, x1, &top)) < 0)
        return -1;
    if (v1 > top * (1.0 + 1e-6)) {
        *out = 0;
        return 0;
    }
    if ((c ? const_viable(c, x1, v1, &lo, &hi) : lim_viable(L, x1, v1, &lo, &hi)) < 0)
        return -1;
    *out = lo - tol <= a1 && a1 <= hi + tol;
    return 0;
}

/* _admissible(state, there, limits, soft). */
static int
admissible(const Jerk *f, const double *s, const Local *there, const Limits *L,
           int soft, int *out)
{
    double x1 = s[0], v1 = s[1], a1 = s[2], je_lo, je_hi, a_lo, a_hi;
    jerk_bounds(there, v1, a1, &je_lo, &je_hi);
    double j = (a1 - f->x_ddot) / f->dt;
    *out = 0;
    if (!(je_lo - 1e-9 * fabs(je_lo) <= j && j <= je_hi + 1e-9 * fabs(je_hi)))
        return 0;
    if (v1 < 0.0 || v1 > there->velocity_bound * (1.0 + 1e-9))
        return 0;
    acceleration_bounds(there, v1, &a_lo, &a_hi);
    double tol = 1e-9 * (fabs(a_lo) + fabs(a_hi)) + 1e-12;
    if (!(a_lo - tol <= a1 && a1 <= a_hi + tol))
        return 0;
    if (!soft) {
        *out = 1;
        return 0;
    }
    return viable_state(L, NULL, x1, v1, a1, tol, out);
}

/* _shield(j_nom, j_lo, j_hi, there, limits, buffer, soft) into *j_out, *ok_out. */
static int
shield(Jerk *f, double j_nom, double j_lo, double j_hi, const Local *there,
       const Limits *L, double buffer, int soft, double *j_out, int *ok_out)
{
    double T = f->dt, v = f->x_dot, a = f->x_ddot;
    double inv_t = 1.0 / T, inv_t2 = 2.0 / (T * T);
    double room = L->x_final - f->x - T * (v + 0.5 * T * a);
    double past_end = 6.0 * room / (T * T * T);
    double cap = there->velocity_bound;
    double s[3], acc_lo, acc_hi, je_lo, je_hi;
    advance(f, j_nom, s);
    acceleration_bounds(there, s[1], &acc_lo, &acc_hi);
    jerk_bounds(there, s[1], s[2], &je_lo, &je_hi);
    if (je_lo <= je_hi) {
        j_lo = py_max(j_lo, je_lo);
        j_hi = py_min(j_hi, je_hi);
        if (j_lo > j_hi)
            j_lo = j_hi = 0.5 * (j_lo + j_hi);
    }
    double hard_lo = py_max(py_max(j_lo, (acc_lo - a) * inv_t), -(v + T * a) * inv_t2);
    double hard_hi = py_min(py_min(j_hi, (acc_hi - a) * inv_t), (cap - v - T * a) * inv_t2);
    hard_hi = py_min(hard_hi, past_end);
    double top = 0.0, top2 = 0.0;
    if (soft) {
        if (lim_top(L, s[0], &top) < 0)
            return -1;
        top = top * (1.0 - 1e-10) - buffer * T;
        if (lim_top(L, s[0] + T * s[1], &top2) < 0)
            return -1;
        top2 = top2 * (1.0 - 1e-10);
    }
    f->conflict = hard_lo > hard_hi;
    if (f->conflict)
        hard_lo = hard_hi = py_min(py_max(0.5 * (hard_lo + hard_hi), j_lo), j_hi);
    double j = j_nom;
    double tiny = 1e-9 * (fabs(j_lo) + fabs(j_hi) + fabs(a) * inv_t);
    int ok = 0;
    for (int it = 0; it < 8; it++) {
        double want;
        advance(f, j, s);
        if (soft) {
            double soft_hi = (top - v - T * a) * inv_t2, soft_lo, lo, hi;
            if (lim_viable(L, s[0], s[1], &lo, &hi) < 0)
                return -1;
            double floor_ = lo <= hi ? py_max(acc_lo, lo) : acc_lo;
            double by_jerk = (top2 - v - 2.0 * T * a - 0.5 * T * T * j_lo) / (1.5 * T * T);
            double by_floor = (top2 - v - 1.5 * T * a - 0.5 * T * floor_) / (T * T);
            soft_hi = py_min(py_min(soft_hi, by_jerk), by_floor);
            if (lo <= hi) {
                double b = py_min(buffer, 0.1 * (hi - lo));
                lo = lo + b;
                hi = hi - b;
                soft_lo = (lo - a) * inv_t;
                soft_hi = py_min(soft_hi, (hi - a) * inv_t);
            }
            else
                soft_lo = -INFINITY;
            ok = soft_lo <= soft_hi && soft_lo <= hard_hi && soft_hi >= hard_lo;
            want = soft_lo <= soft_hi ? py_min(py_max(j_nom, soft_lo), soft_hi) : soft_hi;
        }
        else {
            ok = 1;
            want = j_nom;
        }
        double j_new = py_min(py_max(want, hard_lo), hard_hi);
        if (fabs(j_new - j) <= tiny) {
            j = j_new;
            break;
        }
        j = j_new;
    }
    *j_out = j;
    *ok_out = ok;
    return 0;
}

/* _ruckig_jerk(j_lo, j_hi). */
static inline double
ruckig_jerk(const Jerk *f, double j_lo, double j_hi)
{
    double a = f->x_ddot;
    return a < 0.0 ? j_hi : a > 0.0 ? -j_lo : py_min(-j_lo, j_hi);
}

/* inp.<name> = [value]. */
static int
set1(PyObject *inp, PyObject *name, double value)
{
    PyObject *l = PyList_New(1), *x = PyFloat_FromDouble(value);
    if (l == NULL || x == NULL) {
        Py_XDECREF(l);
        Py_XDECREF(x);
        return -1;
    }
    PyList_SET_ITEM(l, 0, x);
    int r = PyObject_SetAttr(inp, name, l);
    Py_DECREF(l);
    return r;
}

/* out.<name>[0]. */
static int
get1(PyObject *out, PyObject *name, double *value)
{
    PyObject *l = PyObject_GetAttr(out, name);
    if (l == NULL)
        return -1;
    PyObject *x = PySequence_GetItem(l, 0);
    Py_DECREF(l);
    if (x == NULL)
        return -1;
    *value = PyFloat_AsDouble(x);
    Py_DECREF(x);
    return *value == -1.0 && PyErr_Occurred() ? -1 : 0;
}

/* _ruckig(inp): 1 a state in out, 0 not, -1 an error that is not an
 * Exception (the reference lets those through). */
static int
ruckig(Jerk *f, PyObject *inp)
{
    if (f->otg == NULL || f->out == NULL) {
        PyErr_SetString(PyExc_AttributeError, "JerkFilter: no Ruckig objects");
        return -1;
    }
    PyObject *args[3] = {f->otg, inp, f->out};
    PyObject *res =
        PyObject_VectorcallMethod(s_update, args, 3 | PY_VECTORCALL_ARGUMENTS_OFFSET, NULL);
    if (res == NULL) {
        if (PyErr_ExceptionMatches(PyExc_Exception)) {
            PyErr_Clear();
            return 0;
        }
        return -1;
    }
    PyObject *n = PyNumber_Long(res);
    Py_DECREF(res);
    if (n == NULL)
        return -1;
    long code = PyLong_AsLong(n);
    Py_DECREF(n);
    if (code == -1 && PyErr_Occurred())
        return -1;
    return code >= 0;
}

/* _nominal_velocity(...) into s: 1 a state, 0 None, -1 an error. */
static int
nominal_velocity(Jerk *f, double v_target, double a_target, double a_lo, double a_hi,
                 double j_lo, double j_hi, double *s)
{
    double jerk = ruckig_jerk(f, j_lo, j_hi);
    if (!(jerk > 0.0 && a_lo < 0.0 && 0.0 < a_hi))
        return 0;
    PyObject *inp = f->vel_inp;
    if (inp == NULL) {
        PyErr_SetString(PyExc_AttributeError, "JerkFilter: no Ruckig objects");
        return -1;
    }
    if (set1(inp, s_cur_p, f->x) < 0 || set1(inp, s_cur_v, f->x_dot) < 0 ||
        set1(inp, s_cur_a, f->x_ddot) < 0 || set1(inp, s_tgt_v, v_target) < 0 ||
        set1(inp, s_tgt_a, py_min(py_max(a_target, 0.999 * a_lo), 0.999 * a_hi)) < 0 ||
        set1(inp, s_max_a, a_hi) < 0 || set1(inp, s_min_a, a_lo) < 0 ||
        set1(inp, s_max_j, jerk) < 0)
        return -1;
    int got = ruckig(f, inp);
    if (got <= 0)
        return got;
    if (get1(f->out, s_new_p, s) < 0 || get1(f->out, s_new_v, s + 1) < 0 ||
        get1(f->out, s_new_a, s + 2) < 0)
        return -1;
    return 1;
}

/* _nominal(r, r_dot, r_ddot, v_max, a_lo, a_hi, j_lo, j_hi) into s. */
static int
nominal(Jerk *f, double r, double r_dot, double r_ddot, double v_max, double a_lo,
        double a_hi, double j_lo, double j_hi, double *s)
{
    double jerk = ruckig_jerk(f, j_lo, j_hi);
    double min_acc = a_lo - r_ddot, max_acc = a_hi - r_ddot;
    if (!(jerk > 0.0 && min_acc < 0.0 && 0.0 < max_acc))
        return 0;
    PyObject *inp = f->inp;
    if (inp == NULL) {
        PyErr_SetString(PyExc_AttributeError, "JerkFilter: no Ruckig objects");
        return -1;
    }
    double room = 1e-9 * (v_max + 1e-9);
    if (set1(inp, s_cur_p, f->x - r) < 0 || set1(inp, s_cur_v, f->x_dot - r_dot) < 0 ||
        set1(inp, s_cur_a, f->x_ddot - r_ddot) < 0 ||
        set1(inp, s_max_v, py_max(v_max - r_dot, room)) < 0 ||
        set1(inp, s_min_v, py_min(-r_dot, -room)) < 0 || set1(inp, s_max_a, max_acc) < 0 ||
        set1(inp, s_min_a, min_acc) < 0 || set1(inp, s_max_j, jerk) < 0)
        return -1;
    int got = ruckig(f, inp);
    if (got <= 0)
        return got;
    double y, yd, ydd, T = f->dt;
    if (get1(f->out, s_new_p, &y) < 0 || get1(f->out, s_new_v, &yd) < 0 ||
        get1(f->out, s_new_a, &ydd) < 0)
        return -1;
    s[0] = r + T * (r_dot + 0.5 * T * r_ddot) + y;
    s[1] = r_dot + T * r_ddot + yd;
    s[2] = r_ddot + ydd;
    return 1;
}

/* The core of `limits` (cached), or NULL with no error: the reference runs. */
static Limits *
core_of(Jerk *f, PyObject *limits)
{
    if (limits != f->lim_obj) {
        if (compile_limits == NULL)
            return NULL;
        PyObject *core = PyObject_CallOneArg(compile_limits, limits);
        if (core == NULL)
            return NULL;
        if (core != Py_None && !PyObject_TypeCheck(core, &LimitsType)) {
            Py_DECREF(core);
            PyErr_SetString(PyExc_TypeError, "_compile_limits: not a LimitsCore");
            return NULL;
        }
        Py_INCREF(limits);
        Py_XSETREF(f->lim_obj, limits);
        Py_XSETREF(f->lim_core, core);
    }
    if (f->lim_core == Py_None)
        return NULL;
    Limits *L = (Limits *)f->lim_core;
    Py_ssize_t need = 2 * local_size(L) + 1;
    if (f->scratch_n < need) {
        double *p = PyMem_Realloc(f->scratch, (size_t)need * sizeof(double));
        if (p == NULL) {
            PyErr_NoMemory();
            return NULL;
        }
        f->scratch = p;
        f->scratch_n = need;
    }
    return L;
}

/* A reference number: a float, or an int a double holds exactly (1 read,
 * 0 not such a number: the reference then runs). */
static int
number(PyObject *o, double *x)
{
    if (PyFloat_Check(o)) {
        *x = PyFloat_AS_DOUBLE(o);
        return 1;
    }
    if (PyLong_CheckExact(o)) {
        double d = PyLong_AsDouble(o);
        if (d == -1.0 && PyErr_Occurred()) {
            PyErr_Clear();
            return 0;
        }
        if (fabs(d) >= 9007199254740992.0)
            return 0;
        *x = d;
        return 1;
    }
    return 0;
}

/* The step proper (PyJerkFilter.step), limits compiled. */
static int
step_core(Jerk *f, const Limits *L, double r, double r_dot, double r_ddot, int brake)
{
    double T = f->dt, x = f->x, v = f->x_dot, a = f->x_ddot;
    int status = 0;
    double x_end = L->x_final;
    Local here, there;
    here.acc = f->scratch;
    here.jerk = here.acc + 5 * (L->kind == KIND_PATH ? L->n_acc : 0);
    there.acc = here.acc + local_size(L);
    there.jerk = there.acc + 5 * (L->kind == KIND_PATH ? L->n_acc : 0);
    if (r >= x_end) {
        r = x_end;
        r_dot = 0.0;
        r_ddot = 0.0;
    }
    if (lim_local(L, x, &here) < 0)
        return -1;
    double v_max = here.velocity_bound;
    int outrun = r_dot >= v_max && r > x;
    if (r_dot > v_max) {
        r_dot = v_max;
        r_ddot = here.velocity_slope * v;
        status |= RDOT_SATURATED;
    }
    else if (r_dot < 0.0) {
        r_dot = 0.0;
        r_ddot = 0.0;
        status |= RDOT_SATURATED;
    }
    double x_ahead = x + T * v, top;
    if (lim_top(L, x_ahead, &top) < 0)
        return -1;
    double v_ceiling = py_min(v_max, py_max(top, v));
    if (outrun && top < r_dot) {
        double h = 1e-6 * (fabs(x_ahead) + 1.0), top_h;
        if (lim_top(L, x_ahead + h, &top_h) < 0)
            return -1;
        double slope = (top_h - top) / h;
        r_dot = top;
        r_ddot = slope * v;
    }
    double j_lo, j_hi, a_lo, a_hi;
    jerk_bounds(&here, v, a, &j_lo, &j_hi);
    if (j_lo > j_hi) {
        status |= JERK_EMPTY;
        j_lo = j_hi = 0.5 * (j_lo + j_hi);
    }
    acceleration_bounds(&here, v, &a_lo, &a_hi);
    f->b_lo = a_lo;
    f->b_hi = a_hi;
    f->b_v = v_max;
    int in_zone = L->kind == KIND_PATH && L->has_end && x >= L->zone_x;
    double plan = 1.0 - L->jerk_reserve;
    double pj_lo = plan * j_lo, pj_hi = plan * j_hi;
    double st[3];
    int got;
    if (brake) {
        status |= BRAKE;
        got = nominal_velocity(f, 0.0, 0.0, a_lo, a_hi, pj_lo, pj_hi, st);
    }
    else if (in_zone) {
        const Const *c = &L->end;
        double i_alo = py_max(a_lo, c->acc_min), i_ahi = py_min(a_hi, c->acc_max);
        double i_jlo = py_max(pj_lo, c->jerk_min), i_jhi = py_min(pj_hi, c->jerk_max);
        got = nominal(f, r, r_dot, r_ddot, v_max, i_alo, i_ahi, i_jlo, i_jhi, st);
        if (got == 0)
            got = nominal(f, r, r_dot, r_ddot, v_max, a_lo, a_hi, pj_lo, pj_hi, st);
        if (got < 0)
            return -1;
        if (r < x_end && got == 1) { /* not _stops_in(nominal, c) */
            int stops;
            double tol = 1e-9 * (fabs(c->acc_min) + fabs(c->acc_max));
            if (viable_state(NULL, c, st[0], st[1], st[2], tol, &stops) < 0)
                return -1;
            if (!stops) {
                double st2[3];
                int g2 = nominal(f, x_end, 0.0, 0.0, v_max, i_alo, i_ahi, i_jlo, i_jhi,
                                 st2);
                if (g2 < 0)
                    return -1;
                if (g2 == 1)
                    memcpy(st, st2, sizeof st);
            }
        }
    }
    else if (outrun)
        got = nominal_velocity(f, r_dot, r_ddot, a_lo, a_hi, pj_lo, pj_hi, st);
    else
        got = nominal(f, r, r_dot, r_ddot, v_ceiling, a_lo, a_hi, pj_lo, pj_hi, st);
    if (got < 0)
        return -1;
    double j_nom;
    int have_state; /* state is not None */
    if (got == 0) {
        status |= NOMINAL_FAILED;
        j_nom = a > 0.5 * (a_lo + a_hi) ? j_lo : j_hi;
        have_state = 0;
    }
    else {
        have_state = 1;
        j_nom = (st[2] - a) / T;
        if (!(j_lo <= j_nom && j_nom <= j_hi)) {
            j_nom = py_min(py_max(j_nom, j_lo), j_hi);
            have_state = 0;
        }
    }
    if (lim_local(L, have_state ? st[0] : x + T * v, &there) < 0)
        return -1;
    int soft = !in_zone, adm = 0;
    if (have_state && admissible(f, st, &there, L, soft, &adm) < 0)
        return -1;
    if (!have_state || !adm) {
        double buffer = 0.5 * T * py_min(-j_lo, j_hi), j;
        int ok;
        if (shield(f, j_nom, j_lo, j_hi, &there, L, buffer, soft, &j, &ok) < 0)
            return -1;
        if (!ok && shield(f, j_nom, j_lo, j_hi, &there, L, 0.0, soft, &j, &ok) < 0)
            return -1;
        if (f->conflict)
            status |= LIMIT_CONFLICT;
        if (!ok)
            status |= NOT_VIABLE;
        else if (have_state || j != j_nom)
            status |= LOOK_AHEAD;
        advance(f, j, st);
    }
    double x1 = st[0], v1 = st[1], a1 = st[2];
    if (v1 < 0.0) {
        if (a1 < 0.0)
            status |= LIMIT_CONFLICT;
        v1 = 0.0;
        a1 = py_max(a1, 0.0);
    }
    if (x1 < x)
        x1 = x;
    if (x1 > x_end) {
        x1 = x_end;
        v1 = 0.0;
        a1 = 0.0;
        status |= LIMIT_CONFLICT;
    }
    double scale = 1e-7 * (1.0 + fabs(x_end));
    if (x1 >= x_end - scale && v1 * T <= scale) {
        double j_snap = -a / T;
        if (j_lo - 1e-9 * fabs(j_lo) <= j_snap && j_snap <= j_hi + 1e-9 * fabs(j_hi)) {
            x1 = x_end;
            v1 = 0.0;
            a1 = 0.0;
            status &= ~(NOT_VIABLE | LIMIT_CONFLICT);
        }
    }
    f->jerk = (a1 - a) / T;
    f->a_mean = 0.5 * (a + a1);
    f->x = x1;
    f->x_dot = v1;
    f->x_ddot = a1;
    f->status = status;
    return 0;
}

/* step(r, r_dot, r_ddot, limits, *, brake=False) -> the period's jerk. */
static PyObject *
jerk_step(Jerk *f, PyObject *const *args, size_t nargsf, PyObject *kwnames)
{
    Py_ssize_t nargs = PyVectorcall_NARGS(nargsf);
    Py_ssize_t nkw = kwnames == NULL ? 0 : PyTuple_GET_SIZE(kwnames);
    double r, r_dot, r_ddot;
    int brake = 0, take = nargs == 4 && nkw <= 1;
    if (take && nkw == 1) {
        PyObject *name = PyTuple_GET_ITEM(kwnames, 0);
        take = PyUnicode_Check(name) && PyUnicode_Compare(name, s_brake) == 0;
        if (take && (brake = PyObject_IsTrue(args[4])) < 0)
            return NULL;
    }
    take = take && number(args[0], &r) && number(args[1], &r_dot) &&
           number(args[2], &r_ddot) && -MAX_ABS <= r && r <= MAX_ABS &&
           -MAX_ABS <= r_dot && r_dot <= MAX_ABS && -MAX_ABS <= r_ddot &&
           r_ddot <= MAX_ABS;
    Limits *L = NULL;
    if (take) {
        L = core_of(f, args[3]);
        if (L == NULL && PyErr_Occurred())
            return NULL;
    }
    if (L == NULL) { /* the reference, on the same arguments */
        if (fallback_step == NULL) {
            PyErr_SetString(PyExc_RuntimeError, "trajscale._jerk: not configured");
            return NULL;
        }
        Py_ssize_t n = nargs + nkw;
        PyObject *small[8], **all = small;
        if (n + 1 > 8 && (all = PyMem_Malloc((size_t)(n + 1) * sizeof(PyObject *))) == NULL)
            return PyErr_NoMemory();
        all[0] = (PyObject *)f;
        for (Py_ssize_t k = 0; k < n; k++)
            all[k + 1] = args[k];
        PyObject *res = PyObject_Vectorcall(fallback_step, all, nargs + 1, kwnames);
        if (all != small)
            PyMem_Free(all);
        return res;
    }
    if (step_core(f, L, r, r_dot, r_ddot, brake) < 0)
        return NULL;
    return PyFloat_FromDouble(f->jerk);
}

static PyObject *
jerk_get_bounds(Jerk *f, void *closure)
{
    return Py_BuildValue("(ddd)", f->b_lo, f->b_hi, f->b_v);
}

static int
jerk_set_bounds(Jerk *f, PyObject *value, void *closure)
{
    if (value == NULL) {
        PyErr_SetString(PyExc_AttributeError, "bounds cannot be deleted");
        return -1;
    }
    double lo, hi, v;
    if (!PyArg_ParseTuple(value, "ddd;bounds: (U-, U+, xdot+)", &lo, &hi, &v))
        return -1;
    f->b_lo = lo;
    f->b_hi = hi;
    f->b_v = v;
    return 0;
}

static PyGetSetDef jerk_getset[] = {
    {"bounds", (getter)jerk_get_bounds, (setter)jerk_set_bounds,
     "(U-, U+, xdot+) of the last step's start [path units/s^2, /s^2, /s].", NULL},
    {NULL},
};

static PyMemberDef jerk_members[] = {
    {"x", T_DOUBLE, offsetof(Jerk, x), 0, "Path position [path units]."},
    {"x_dot", T_DOUBLE, offsetof(Jerk, x_dot), 0, "Path velocity [path units/s]."},
    {"x_ddot", T_DOUBLE, offsetof(Jerk, x_ddot), 0, "Path acceleration [path units/s^2]."},
    {"jerk", T_DOUBLE, offsetof(Jerk, jerk), 0, "Mean jerk of the last period."},
    {"a_mean", T_DOUBLE, offsetof(Jerk, a_mean), 0, "Mean acceleration of the last period."},
    {"status_code", T_INT, offsetof(Jerk, status), READONLY, "The status bits, an int."},
    {"_status", T_INT, offsetof(Jerk, status), 0, NULL},
    {"_conflict", T_BOOL, offsetof(Jerk, conflict), 0, NULL},
    {"_dt", T_DOUBLE, offsetof(Jerk, dt), 0, NULL},
    {"_otg", T_OBJECT_EX, offsetof(Jerk, otg), 0, NULL},
    {"_inp", T_OBJECT_EX, offsetof(Jerk, inp), 0, NULL},
    {"_out", T_OBJECT_EX, offsetof(Jerk, out), 0, NULL},
    {"_vel_inp", T_OBJECT_EX, offsetof(Jerk, vel_inp), 0, NULL},
    {NULL},
};

static PyMethodDef jerk_methods[] = {
    {"step", (PyCFunction)(void (*)(void))jerk_step, METH_FASTCALL | METH_KEYWORDS,
     "step(r, r_dot, r_ddot, limits, *, brake=False) -> the period's mean jerk."},
    {NULL},
};

static PyObject *
jerk_new(PyTypeObject *type, PyObject *args, PyObject *kw)
{
    Jerk *f = (Jerk *)type->tp_alloc(type, 0);
    if (f != NULL) {
        f->dt = 1e-3;
        f->b_lo = -INFINITY;
        f->b_hi = INFINITY;
        f->b_v = INFINITY;
    }
    return (PyObject *)f;
}

static PyTypeObject JerkType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "trajscale._jerk.JerkCore",
    .tp_basicsize = sizeof(Jerk),
    .tp_flags = Py_TPFLAGS_DEFAULT | Py_TPFLAGS_BASETYPE | Py_TPFLAGS_HAVE_GC,
    .tp_doc = "The jerk filter's state and step (see trajscale.jerkfilter).",
    .tp_new = jerk_new,
    .tp_dealloc = (destructor)jerk_dealloc,
    .tp_traverse = (traverseproc)jerk_traverse,
    .tp_clear = (inquiry)jerk_clear,
    .tp_methods = jerk_methods,
    .tp_members = jerk_members,
    .tp_getset = jerk_getset,
};

/* configure(fallback_step, compile_limits). */
static PyObject *
configure(PyObject *mod, PyObject *args)
{
    PyObject *step, *compile;
    if (!PyArg_ParseTuple(args, "OO", &step, &compile))
        return NULL;
    Py_INCREF(step);
    Py_XSETREF(fallback_step, step);
    Py_INCREF(compile);
    Py_XSETREF(compile_limits, compile);
    Py_RETURN_NONE;
}

static PyMethodDef module_methods[] = {
    {"configure", configure, METH_VARARGS,
     "configure(fallback_step, compile_limits): the reference's step, and the "
     "function giving a limits object's LimitsCore (or None)."},
    {"stop_distance", (PyCFunction)(void (*)(void))limits_stop_distance, METH_FASTCALL,
     "stop_distance(v, a, jd, ju, floor) (trajscale.jerkfilter.stop_distance)."},
    {NULL},
};

static struct PyModuleDef jerk_module = {
    PyModuleDef_HEAD_INIT, "trajscale._jerk",
    "The third-order filter's step, compiled (see trajscale.jerkfilter).", -1,
    module_methods,
};

PyMODINIT_FUNC
PyInit__jerk(void)
{
    struct {
        PyObject **s;
        const char *name;
    } names[] = {
        {&s_update, "update"},
        {&s_cur_p, "current_position"},
        {&s_cur_v, "current_velocity"},
        {&s_cur_a, "current_acceleration"},
        {&s_tgt_v, "target_velocity"},
        {&s_tgt_a, "target_acceleration"},
        {&s_max_a, "max_acceleration"},
        {&s_min_a, "min_acceleration"},
        {&s_max_j, "max_jerk"},
        {&s_max_v, "max_velocity"},
        {&s_min_v, "min_velocity"},
        {&s_new_p, "new_position"},
        {&s_new_v, "new_velocity"},
        {&s_new_a, "new_acceleration"},
        {&s_brake, "brake"},
    };
    for (size_t k = 0; k < sizeof names / sizeof names[0]; k++)
        if ((*names[k].s = PyUnicode_InternFromString(names[k].name)) == NULL)
            return NULL;
    if (PyType_Ready(&LimitsType) < 0 || PyType_Ready(&JerkType) < 0)
        return NULL;
    PyObject *m = PyModule_Create(&jerk_module);
    if (m == NULL)
        return NULL;
    Py_INCREF(&LimitsType);
    Py_INCREF(&JerkType);
    if (PyModule_AddObject(m, "LimitsCore", (PyObject *)&LimitsType) < 0 ||
        PyModule_AddObject(m, "JerkCore", (PyObject *)&JerkType) < 0) {
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
