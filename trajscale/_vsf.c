/* The paper's variable-structure filter (eqs. 17-31), compiled.
 *
 * A line-by-line transcription of the pure-Python reference in
 * trajscale/_pyvsf.py (PyVSFilter.step, _law, _law_y, _descent, _law_bounds,
 * _surrogate, _brake; _bound_flags in trajscale/_filter_types.py): the same
 * operations in the same order,
 * built without floating-point contraction (setup.py passes
 * -ffp-contract=off), so that every step is bit-for-bit the reference's.
 * Where the reference raises inside its law (math.floor or math.ceil of a
 * non-finite number, math.sqrt of a negative one) and falls back to the law
 * in velocity units, the functions here return NaN at the same place, and
 * the caller falls back the same way.
 *
 * Two entry points:
 *   VSFilterCore.step(r, r_dot, bounds): one period; the Python class
 *       trajscale.filter.VSFilter derives from it.
 *   run(...): the loop of trajscale.filter_reference over arrays.
 * Error messages come from trajscale.filter._step_error (registered with
 * configure()), so both implementations raise the same ValueError.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <structmember.h>
#include <float.h>
#include <math.h>
#include <stdint.h>

#define MAX_ABS 1e100
#define CEILING_REL 1e-12 /* the reference's _CEILING_REL */
#define ASYMMETRY 64.0
#define TINY_QUANTUM 0x1p-1000
#define SUBNORMAL_Z 0x1p-900

#define RDOT_SATURATED 1
#define INFINITE_BOUND 2
#define ACC_NO_BRAKE 4
#define ACC_NO_ACCEL 8
#define ACC_EMPTY 16
#define VEL_EMPTY 32
#define VEL_OUTSIDE 64
#define NUMERIC_FALLBACK 128
/* The same bit, with the same meaning, as JerkStatus.LIMIT_CONFLICT. */
#define LIMIT_CONFLICT 8192
#define MUST (ACC_NO_BRAKE | ACC_NO_ACCEL)
#define OUT_OF_DOMAIN \
    (INFINITE_BOUND | ACC_NO_BRAKE | ACC_NO_ACCEL | ACC_EMPTY | VEL_EMPTY)

/* Error codes passed to trajscale.filter._step_error. */
#define ERR_R 1
#define ERR_RDOT 2
#define ERR_NAN_BOUND 3
#define ERR_STATE 4
#define ERR_INF_FLOOR 5

/* ------------------------------------------------------------ the law */

static double
surrogate(double y, double yd, double T)
{
    double s = 2.0 * (fabs(y) / (T * T) + 2.0 * fabs(yd) / T);
    return s > 0.0 ? s : 1.0;
}

static void
law_bounds(double lo, double hi, double y, double yd, double T, double *am,
           double *ap)
{
    int has_m = -INFINITY < lo && lo < 0.0;
    int has_p = 0.0 < hi && hi < INFINITY;
    double m = lo, p = hi;
    if (!has_m && !has_p) {
        p = surrogate(y, yd, T);
        m = -p;
    }
    else if (!has_m) {
        m = lo == -INFINITY ? -surrogate(y, yd, T) : -p;
    }
    else if (!has_p) {
        p = hi == INFINITY ? surrogate(y, yd, T) : -m;
    }
    *am = m;
    *ap = p;
}

static double
brake(double lo, double hi, double y, double yd, double T)
{
    double a = fabs(lo), b = fabs(hi);
    double mag = b > a ? b : a; /* max(|lo|, |hi|) */
    if (mag == INFINITY)
        mag = surrogate(y, yd, T);
    return -mag;
}

/* Speed of the sliding surface (28) at |s| = d [path units/s]. */
static double
descent(double d, double T, double a)
{
    double quantum = T * a;
    double q = quantum > 0.0 ? d / quantum : INFINITY;
    if (q < 1.0)
        return d;
    if (q > 1e300)
        return sqrt(2.0 * d * T) * sqrt(a);
    double arg = 0.5 * (1.0 + sqrt(1.0 + 8.0 * q));
    if (!isfinite(arg))
        return NAN; /* math.floor would raise */
    double m = floor(arg); /* (27) */
    return 0.5 * quantum * (m - 1) + d / m;
}

/* Control law C, (18)-(30), in the (y, y_dot) plane. */
static double
law_y(double T, double y, double yd, double rd, double vlo, double vhi,
      double am, double ap)
{
    double s = y / T + 0.5 * yd;
    double surface;
    if (s > 0.0) {
        surface = -descent(s, T, ap);
        double fl = vlo - rd;
        if (surface < fl)
            surface = fl;
    }
    else {
        surface = descent(-s, T, -am);
        double ceiling = vhi - rd;
        if (surface > ceiling)
            surface = ceiling;
    }
    double u = (surface - yd) / T;
    if (u < am)
        return am;
    if (u > ap)
        return ap;
    return u;
}

/* Control law C, eqs. (18)-(30), for finite am < 0 < ap; NaN: fall back. */
static double
law(double T, double y, double yd, double rd, double vlo, double vhi,
    double am, double ap)
{
    double t_am = T * am;
    double t_ap = T * ap;
    double v = vhi > -vlo ? vhi : -vlo;
    if (t_ap < TINY_QUANTUM || -t_am < TINY_QUANTUM ||
        (0.0 < v && v < SUBNORMAL_Z * (t_ap > -t_am ? t_ap : -t_am)))
        return NAN;
    double s = y / T + 0.5 * yd;
    double zd, zt;
    if (s > 0.0) {
        /* Right half-plane: [alpha beta] = [U+ U-]. */
        double zdm = (vlo - rd) / t_ap; /* (22) */
        double zm;
        if (zdm > -INFINITY) {
            if (!isfinite(zdm))
                return NAN;
            double c = ceil(-zdm);
            zm = c * (-zdm - 0.5 * (c - 1)); /* (23) */
        }
        else {
            zm = INFINITY;
        }
        double z = s / t_ap;     /* (25) */
        double g = z > zm ? zm : z; /* (26) */
        if (g == INFINITY)
            return NAN;
        double arg = 0.5 * (1.0 + sqrt(1.0 + 8.0 * g));
        if (!isfinite(arg))
            return NAN;
        double m = floor(arg); /* (27) */
        double half = 0.5 * (m - 1);
        zt = -g / m - half; /* (28) */
        double w = yd / t_ap;
        if (w <= zt) /* (29) */
            zd = w;
        else if (-am > ASYMMETRY * ap || ap > ASYMMETRY * -am)
            return law_y(T, y, yd, rd, vlo, vhi, am, ap);
        else /* (30) */
            zd = -yd / t_am - (half + g / m) * (ap + am) / am;
    }
    else {
        /* Left half-plane: [alpha beta] = [U- U+]. */
        double zdp = (rd - vhi) / t_am; /* (20) */
        double zp;
        if (zdp < INFINITY) {
            if (!isfinite(zdp))
                return NAN;
            double c = ceil(zdp);
            zp = -c * (zdp - 0.5 * (c - 1)); /* (21) */
        }
        else {
            zp = -INFINITY;
        }
        double z = -s / t_am;       /* (25) */
        double g = z < zp ? zp : z; /* (26) */
        if (g == -INFINITY)
            return NAN;
        double arg = 0.5 * (1.0 + sqrt(1.0 - 8.0 * g));
        if (!isfinite(arg))
            return NAN;
        double m = floor(arg); /* (27) */
        double half = 0.5 * (m - 1);
        zt = half - g / m; /* (28) */
        double w = -yd / t_am;
        if (w >= zt) /* (29), as Appendix (37) */
            zd = w;
        else if (ap > ASYMMETRY * -am || -am > ASYMMETRY * ap)
            return law_y(T, y, yd, rd, vlo, vhi, am, ap);
        else /* (30), as Appendix (38) */
            zd = yd / t_ap + (half - g / m) * (ap + am) / ap;
    }
    double sigma = zd - zt; /* (19) */
    if (sigma >= 0.0) /* (18) */
        return am * (sigma < 1.0 ? sigma : 1.0);
    if (sigma < 0.0)
        return -ap * (sigma > -1.0 ? sigma : -1.0);
    return NAN;
}

/* Status bits of a set of bounds alone; -1 if one is NaN. */
static long
bound_flags(double lo, double hi, double vlo, double vhi)
{
    if (lo != lo || hi != hi || vlo != vlo || vhi != vhi)
        return -1;
    long flags = 0;
    if (fabs(lo) == INFINITY || fabs(hi) == INFINITY ||
        fabs(vlo) == INFINITY || fabs(vhi) == INFINITY)
        flags |= INFINITE_BOUND;
    if (vhi < vlo)
        flags |= VEL_EMPTY;
    if (hi < lo) {
        flags |= ACC_EMPTY;
    }
    else {
        if (lo >= 0.0)
            flags |= ACC_NO_BRAKE;
        if (hi <= 0.0)
            flags |= ACC_NO_ACCEL;
    }
    return flags;
}

typedef struct {
    double x, xd, u;
    long status;
    int error; /* ERR_* or 0 */
    double x_next, xd_next; /* for ERR_STATE */
} StepOut;

/* One period of the filter from (x, xd); the bounds' own flags given. */
static void
step_core(double T, double x, double xd, double r, double r_dot, double lo,
          double hi, double vlo, double vhi, long status, StepOut *out)
{
    out->error = 0;
    if (!(-MAX_ABS <= r && r <= MAX_ABS && -MAX_ABS <= r_dot &&
          r_dot <= MAX_ABS)) {
        out->error = (-MAX_ABS <= r && r <= MAX_ABS) ? ERR_RDOT : ERR_R;
        return;
    }
    if (status) {
        if (status < 0) {
            out->error = ERR_NAN_BOUND;
            return;
        }
        if (vlo == INFINITY) { /* no finite velocity is allowed */
            out->error = ERR_INF_FLOOR;
            return;
        }
        if (status & VEL_EMPTY)
            vhi = vlo;
    }
    /* (31): the reference velocity is saturated into the velocity bounds. */
    double rd;
    if (r_dot > vhi) {
        rd = vhi;
        status |= RDOT_SATURATED;
    }
    else if (r_dot < vlo) {
        rd = vlo;
        status |= RDOT_SATURATED;
    }
    else {
        rd = r_dot;
    }
    if (xd < vlo || xd > vhi)
        status |= VEL_OUTSIDE;
    double y = x - r;
    double yd = xd - rd;

    double am = lo, ap = hi, u;
    if (!(status & OUT_OF_DOMAIN)) {
        u = law(T, y, yd, rd, vlo, vhi, lo, hi);
    }
    else if (status & ACC_EMPTY) {
        u = brake(lo, hi, y, yd, T);
    }
    else {
        law_bounds(lo, hi, y, yd, T, &am, &ap);
        u = law(T, y, yd, rd, vlo, vhi, am, ap);
    }
    if (u != u) {
        status |= NUMERIC_FALLBACK;
        u = law_y(T, y, yd, rd, vlo, vhi, am, ap);
    }
    if ((status & OUT_OF_DOMAIN) && !(status & ACC_EMPTY)) {
        if (u < lo)
            u = lo;
        else if (u > hi)
            u = hi;
        if (u == INFINITY || u == -INFINITY)
            u = copysign(surrogate(y, yd, T), u);
    }
    /* The velocity floor comes last: never backward along the path. */
    if (xd >= vlo) {
        double fl = (vlo - xd) / T;
        if (u < fl)
            u = fl;
    }
    if ((status & MUST) && (u > hi || (lo > 0.0 && xd + T * lo > vhi)))
        status |= LIMIT_CONFLICT; /* the floor beat U+, or U- beat vel_max */
    /* State update (17): exact discretisation of the double integrator. */
    double xd_next = xd + T * u;
    if (xd >= vlo && vlo > xd_next)
        xd_next = vlo;
    else if (xd <= vhi && vhi < xd_next && lo <= 0.0 &&
             (vhi < DBL_MIN ||
              xd_next - vhi > CEILING_REL * fmax(fabs(vlo), fabs(vhi))))
        xd_next = vhi; /* subnormal rounding beyond the ceiling (the reference's) */
    double x_next = x + T * xd + 0.5 * T * T * u;
    if (!(-MAX_ABS <= x_next && x_next <= MAX_ABS && -MAX_ABS <= xd_next &&
          xd_next <= MAX_ABS)) {
        out->error = ERR_STATE;
        out->u = u;
        out->x_next = x_next;
        out->xd_next = xd_next;
        return;
    }
    out->x = x_next;
    out->xd = xd_next;
    out->u = u;
    out->status = status;
}

/* ------------------------------------------------- module-level state */

static PyObject *step_error = NULL;  /* trajscale.filter._step_error */
static PyObject *bounds_type = NULL; /* trajscale.filter.Bounds */
static Py_ssize_t off_lo, off_hi, off_vlo, off_vhi, off_flags;
static PyObject *s_acc_min, *s_acc_max, *s_vel_min, *s_vel_max, *s_flags;

/* Raise the ValueError of trajscale.filter._step_error; returns NULL. */
static PyObject *
raise_step_error(const StepOut *o, double r, double r_dot, PyObject *bounds,
                 double lo, double hi, double vlo, double vhi)
{
    if (step_error == NULL) {
        PyErr_SetString(PyExc_ValueError, "trajscale._vsf: invalid step");
        return NULL;
    }
    PyObject *res;
    if (bounds == NULL)
        res = PyObject_CallFunction(step_error, "iddOddddddd", o->error, r,
                                    r_dot, Py_None, lo, hi, vlo, vhi, o->u,
                                    o->x_next, o->xd_next);
    else
        res = PyObject_CallFunction(step_error, "iddOddddddd", o->error, r,
                                    r_dot, bounds, lo, hi, vlo, vhi, o->u,
                                    o->x_next, o->xd_next);
    Py_XDECREF(res);
    if (!PyErr_Occurred())
        PyErr_SetString(PyExc_ValueError, "trajscale._vsf: invalid step");
    return NULL;
}

static int
as_double(PyObject *v, double *out)
{
    if (PyFloat_CheckExact(v)) {
        *out = PyFloat_AS_DOUBLE(v);
        return 0;
    }
    double d = PyFloat_AsDouble(v);
    if (d == -1.0 && PyErr_Occurred())
        return -1;
    *out = d;
    return 0;
}

static int
slot_double(PyObject *b, Py_ssize_t off, PyObject *name, double *out)
{
    PyObject *v = *(PyObject **)((char *)b + off);
    if (v == NULL) {
        PyErr_SetObject(PyExc_AttributeError, name);
        return -1;
    }
    return as_double(v, out);
}

/* The four bounds and their flags from a Bounds (or a look-alike). */
static int
read_bounds(PyObject *b, double *lo, double *hi, double *vlo, double *vhi,
            long *flags)
{
    if (bounds_type != NULL && (PyObject *)Py_TYPE(b) == bounds_type) {
        if (slot_double(b, off_lo, s_acc_min, lo) ||
            slot_double(b, off_hi, s_acc_max, hi) ||
            slot_double(b, off_vlo, s_vel_min, vlo) ||
            slot_double(b, off_vhi, s_vel_max, vhi))
            return -1;
        PyObject *f = *(PyObject **)((char *)b + off_flags);
        if (f == NULL) {
            PyErr_SetObject(PyExc_AttributeError, s_flags);
            return -1;
        }
        *flags = PyLong_AsLong(f);
        return (*flags == -1 && PyErr_Occurred()) ? -1 : 0;
    }
    PyObject *names[4] = {s_acc_min, s_acc_max, s_vel_min, s_vel_max};
    double *outs[4] = {lo, hi, vlo, vhi};
    for (int i = 0; i < 4; i++) {
        PyObject *v = PyObject_GetAttr(b, names[i]);
        if (v == NULL)
            return -1;
        int bad = as_double(v, outs[i]);
        Py_DECREF(v);
        if (bad)
            return -1;
    }
    PyObject *f = PyObject_GetAttr(b, s_flags);
    if (f == NULL)
        return -1;
    *flags = PyLong_AsLong(f);
    Py_DECREF(f);
    return (*flags == -1 && PyErr_Occurred()) ? -1 : 0;
}

/* ----------------------------------------------------- VSFilterCore */

typedef struct {
    PyObject_HEAD
    double dt;
    double x;
    double x_dot;
    double u;
    long status;
} CoreObject;

static int
core_init(CoreObject *self, PyObject *args, PyObject *kwds)
{
    static char *kwlist[] = {"dt", "x", "x_dot", NULL};
    double dt = 1.0, x = 0.0, xd = 0.0;
    if (!PyArg_ParseTupleAndKeywords(args, kwds, "|ddd", kwlist, &dt, &x, &xd))
        return -1;
    self->dt = dt;
    self->x = x;
    self->x_dot = xd;
    self->u = 0.0;
    self->status = 0;
    return 0;
}

static PyObject *
core_step(CoreObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    if (nargs != 3) {
        PyErr_Format(PyExc_TypeError,
                     "step() takes 3 arguments (r, r_dot, bounds), %zd given",
                     nargs);
        return NULL;
    }
    double r, r_dot, lo, hi, vlo, vhi;
    long flags;
    if (as_double(args[0], &r) || as_double(args[1], &r_dot) ||
        read_bounds(args[2], &lo, &hi, &vlo, &vhi, &flags))
        return NULL;
    StepOut o = {0};
    step_core(self->dt, self->x, self->x_dot, r, r_dot, lo, hi, vlo, vhi,
              flags, &o);
    if (o.error)
        return raise_step_error(&o, r, r_dot, args[2], lo, hi, vlo, vhi);
    self->x = o.x;
    self->x_dot = o.xd;
    self->u = o.u;
    self->status = o.status;
    return PyFloat_FromDouble(o.u);
}

static PyObject *
core_status_code(CoreObject *self, void *closure)
{
    return PyLong_FromLong(self->status);
}

static PyObject *
core_reduce(CoreObject *self, PyObject *unused)
{
    return Py_BuildValue("O(ddd)(dl)", (PyObject *)Py_TYPE(self), self->dt,
                         self->x, self->x_dot, self->u, self->status);
}

static PyObject *
core_setstate(CoreObject *self, PyObject *state)
{
    double u;
    long status;
    if (!PyArg_ParseTuple(state, "dl", &u, &status))
        return NULL;
    self->u = u;
    self->status = status;
    Py_RETURN_NONE;
}

static PyMemberDef core_members[] = {
    {"_dt", T_DOUBLE, offsetof(CoreObject, dt), 0, "Sampling period T [s]."},
    {"x", T_DOUBLE, offsetof(CoreObject, x), 0,
     "Path position at the current sample [path units]."},
    {"x_dot", T_DOUBLE, offsetof(CoreObject, x_dot), 0,
     "Path velocity at the current sample [path units/s]."},
    {"u", T_DOUBLE, offsetof(CoreObject, u), 0,
     "Acceleration applied over the last period [path units/s^2]."},
    {"_status", T_LONG, offsetof(CoreObject, status), 0,
     "Status bits of the last step."},
    {NULL},
};

static PyGetSetDef core_getset[] = {
    {"status_code", (getter)core_status_code, NULL,
     "status as a plain int, cheaper in a loop.", NULL},
    {NULL},
};

static PyMethodDef core_methods[] = {
    {"step", (PyCFunction)(void (*)(void))core_step, METH_FASTCALL,
     "step(r, r_dot, bounds) -> u: advance one period (see VSFilter.step)."},
    {"__reduce__", (PyCFunction)core_reduce, METH_NOARGS, NULL},
    {"__setstate__", (PyCFunction)core_setstate, METH_O, NULL},
    {NULL},
};

static PyTypeObject CoreType = {
    PyVarObject_HEAD_INIT(NULL, 0).tp_name = "trajscale._vsf.VSFilterCore",
    .tp_basicsize = sizeof(CoreObject),
    .tp_flags = Py_TPFLAGS_DEFAULT | Py_TPFLAGS_BASETYPE,
    .tp_doc = "Compiled state and step of the paper's filter "
              "(trajscale.VSFilter derives from it).",
    .tp_methods = core_methods,
    .tp_members = core_members,
    .tp_getset = core_getset,
    .tp_init = (initproc)core_init,
    .tp_new = PyType_GenericNew,
};

/* --------------------------------------------------------- the batch */

static int
get_buffer(PyObject *obj, Py_buffer *view, Py_ssize_t n, Py_ssize_t item,
           int writable, const char *what)
{
    int flags = PyBUF_C_CONTIGUOUS | (writable ? PyBUF_WRITABLE : 0);
    if (PyObject_GetBuffer(obj, view, flags) < 0)
        return -1;
    if (view->itemsize != item || view->len != n * item) {
        PyErr_Format(PyExc_ValueError,
                     "trajscale._vsf.run: %s must hold %zd items of %zd bytes",
                     what, n, item);
        PyBuffer_Release(view);
        return -1;
    }
    return 0;
}

/* run(filter, r, r_dot, bounds, table, x, x_dot, u, status)
 *
 * Filters n = len(r) samples from the filter's state, writing the state
 * before each step into x, x_dot, the command into u and the status bits
 * into status (int64), and leaves the filter at the last state. The bounds
 * are either one Bounds (table None), a list or tuple of Bounds of length n
 * (table None), or bounds None and table a C-contiguous float64 buffer of
 * n x 4 numbers (acc_min, acc_max, vel_min, vel_max per sample).
 */
static PyObject *
vsf_run(PyObject *mod, PyObject *args)
{
    PyObject *filt, *r_obj, *rd_obj, *bounds, *table, *x_obj, *xd_obj, *u_obj,
        *st_obj;
    if (!PyArg_ParseTuple(args, "O!OOOOOOOO", &CoreType, &filt, &r_obj,
                          &rd_obj, &bounds, &table, &x_obj, &xd_obj, &u_obj,
                          &st_obj))
        return NULL;
    CoreObject *f = (CoreObject *)filt;
    Py_buffer rb, rdb, xb, xdb, ub, sb, tb;
    if (PyObject_GetBuffer(r_obj, &rb, PyBUF_C_CONTIGUOUS) < 0)
        return NULL;
    if (rb.itemsize != sizeof(double)) {
        PyBuffer_Release(&rb);
        PyErr_SetString(PyExc_ValueError, "trajscale._vsf.run: r must be float64");
        return NULL;
    }
    Py_ssize_t n = rb.len / (Py_ssize_t)sizeof(double);
    int have_table = table != Py_None;
    PyObject *seq = NULL;
    PyObject *result = NULL;
    tb.buf = NULL;
    if (get_buffer(rd_obj, &rdb, n, sizeof(double), 0, "r_dot") < 0) {
        PyBuffer_Release(&rb);
        return NULL;
    }
    if (get_buffer(x_obj, &xb, n, sizeof(double), 1, "x") < 0)
        goto release_rd;
    if (get_buffer(xd_obj, &xdb, n, sizeof(double), 1, "x_dot") < 0)
        goto release_x;
    if (get_buffer(u_obj, &ub, n, sizeof(double), 1, "u") < 0)
        goto release_xd;
    if (get_buffer(st_obj, &sb, n, sizeof(int64_t), 1, "status") < 0)
        goto release_u;
    if (have_table) {
        if (get_buffer(table, &tb, 4 * n, sizeof(double), 0, "the bounds table") < 0)
            goto release_st;
    }
    else if (!(bounds_type != NULL &&
               (PyObject *)Py_TYPE(bounds) == bounds_type) &&
             (PyList_Check(bounds) || PyTuple_Check(bounds))) {
        seq = bounds;
        if (PySequence_Fast_GET_SIZE(seq) != n) {
            PyErr_SetString(PyExc_ValueError,
                            "trajscale._vsf.run: one Bounds per sample");
            goto release_t;
        }
    }

    {
        const double *r = rb.buf, *rd = rdb.buf, *tab = tb.buf;
        double *xs = xb.buf, *xds = xdb.buf, *us = ub.buf;
        int64_t *st = sb.buf;
        double T = f->dt, x = f->x, xd = f->x_dot, u = f->u;
        long status = f->status;
        double lo = 0, hi = 0, vlo = 0, vhi = 0;
        long flags = 0;
        StepOut o = {0};
        if (!have_table && seq == NULL &&
            read_bounds(bounds, &lo, &hi, &vlo, &vhi, &flags) < 0)
            goto release_t;
        for (Py_ssize_t k = 0; k < n; k++) {
            PyObject *bk = bounds;
            if (have_table) {
                const double *row = tab + 4 * k;
                lo = row[0];
                hi = row[1];
                vlo = row[2];
                vhi = row[3];
                flags = bound_flags(lo, hi, vlo, vhi);
                bk = NULL;
            }
            else if (seq != NULL) {
                bk = PySequence_Fast_GET_ITEM(seq, k);
                if (read_bounds(bk, &lo, &hi, &vlo, &vhi, &flags) < 0)
                    goto store;
            }
            xs[k] = x;
            xds[k] = xd;
            step_core(T, x, xd, r[k], rd[k], lo, hi, vlo, vhi, flags, &o);
            if (o.error) {
                raise_step_error(&o, r[k], rd[k], bk, lo, hi, vlo, vhi);
                goto store;
            }
            x = o.x;
            xd = o.xd;
            u = o.u;
            status = o.status;
            us[k] = u;
            st[k] = status;
        }
        result = Py_None;
        Py_INCREF(result);
    store:
        f->x = x;
        f->x_dot = xd;
        f->u = u;
        f->status = status;
    }
release_t:
    if (have_table)
        PyBuffer_Release(&tb);
release_st:
    PyBuffer_Release(&sb);
release_u:
    PyBuffer_Release(&ub);
release_xd:
    PyBuffer_Release(&xdb);
release_x:
    PyBuffer_Release(&xb);
release_rd:
    PyBuffer_Release(&rdb);
    PyBuffer_Release(&rb);
    return result;
}

/* bound_flags(lo, hi, vlo, vhi) -> int, as trajscale._filter_types._bound_flags. */
static PyObject *
vsf_bound_flags(PyObject *mod, PyObject *const *args, Py_ssize_t nargs)
{
    double v[4];
    if (nargs != 4) {
        PyErr_SetString(PyExc_TypeError, "bound_flags() takes 4 arguments");
        return NULL;
    }
    for (int i = 0; i < 4; i++)
        if (as_double(args[i], &v[i]))
            return NULL;
    return PyLong_FromLong(bound_flags(v[0], v[1], v[2], v[3]));
}

/* new_bounds(lo, hi, vlo, vhi) -> Bounds, its flags set, without __init__.
 *
 * The object is trajscale.filter.Bounds with its slots filled (with the
 * numbers given, as they are) as its __init__ and
 * __post_init__ would: the frozen dataclass's construction costs about a
 * microsecond, this a tenth of it. */
static PyObject *
vsf_new_bounds(PyObject *mod, PyObject *const *args, Py_ssize_t nargs)
{
    (void)mod;
    if (nargs != 4) {
        PyErr_SetString(PyExc_TypeError, "new_bounds() takes 4 arguments");
        return NULL;
    }
    if (bounds_type == NULL) {
        PyErr_SetString(PyExc_RuntimeError, "trajscale._vsf: not configured");
        return NULL;
    }
    double v[4];
    for (int i = 0; i < 4; i++)
        if (as_double(args[i], &v[i]))
            return NULL;
    PyTypeObject *tp = (PyTypeObject *)bounds_type;
    PyObject *b = tp->tp_alloc(tp, 0);
    if (b == NULL)
        return NULL;
    PyObject *flags = PyLong_FromLong(bound_flags(v[0], v[1], v[2], v[3]));
    if (flags == NULL) {
        Py_DECREF(b);
        return NULL;
    }
    Py_ssize_t offs[4] = {off_lo, off_hi, off_vlo, off_vhi};
    for (int i = 0; i < 4; i++) {
        Py_INCREF(args[i]);
        *(PyObject **)((char *)b + offs[i]) = args[i];
    }
    *(PyObject **)((char *)b + off_flags) = flags;
    return b;
}

static Py_ssize_t
slot_offset(PyObject *type, PyObject *name)
{
    PyObject *d = PyObject_GetAttr(type, name);
    if (d == NULL)
        return -1;
    Py_ssize_t off = -1;
    if (Py_IS_TYPE(d, &PyMemberDescr_Type)) {
        PyMemberDef *m = ((PyMemberDescrObject *)d)->d_member;
        if (m->type == T_OBJECT_EX || m->type == T_OBJECT)
            off = m->offset;
    }
    Py_DECREF(d);
    if (off < 0)
        PyErr_Format(PyExc_TypeError,
                     "trajscale._vsf.configure: %R is not a slot", name);
    return off;
}

/* configure(Bounds, step_error): the slot layout of Bounds, the errors. */
static PyObject *
vsf_configure(PyObject *mod, PyObject *args)
{
    PyObject *type, *err;
    if (!PyArg_ParseTuple(args, "O!O", &PyType_Type, &type, &err))
        return NULL;
    Py_ssize_t o[5];
    PyObject *names[5] = {s_acc_min, s_acc_max, s_vel_min, s_vel_max, s_flags};
    for (int i = 0; i < 5; i++)
        if ((o[i] = slot_offset(type, names[i])) < 0)
            return NULL;
    off_lo = o[0];
    off_hi = o[1];
    off_vlo = o[2];
    off_vhi = o[3];
    off_flags = o[4];
    Py_INCREF(type);
    Py_XSETREF(bounds_type, type);
    Py_INCREF(err);
    Py_XSETREF(step_error, err);
    Py_RETURN_NONE;
}

static PyMethodDef vsf_methods[] = {
    {"run", vsf_run, METH_VARARGS,
     "run(filter, r, r_dot, bounds, table, x, x_dot, u, status): the batch."},
    {"bound_flags", (PyCFunction)(void (*)(void))vsf_bound_flags,
     METH_FASTCALL, "bound_flags(lo, hi, vlo, vhi) -> status bits (-1: NaN)."},
    {"new_bounds", (PyCFunction)(void (*)(void))vsf_new_bounds, METH_FASTCALL,
     "new_bounds(lo, hi, vlo, vhi) -> Bounds, as Bounds(lo, hi, vlo, vhi)."},
    {"configure", vsf_configure, METH_VARARGS,
     "configure(Bounds, step_error): register the Bounds type and errors."},
    {NULL},
};

static struct PyModuleDef vsf_module = {
    PyModuleDef_HEAD_INIT, "trajscale._vsf",
    "The paper's filter, compiled (see trajscale.filter).", -1, vsf_methods,
};

PyMODINIT_FUNC
PyInit__vsf(void)
{
    if (PyType_Ready(&CoreType) < 0)
        return NULL;
    s_acc_min = PyUnicode_InternFromString("acc_min");
    s_acc_max = PyUnicode_InternFromString("acc_max");
    s_vel_min = PyUnicode_InternFromString("vel_min");
    s_vel_max = PyUnicode_InternFromString("vel_max");
    s_flags = PyUnicode_InternFromString("_flags");
    if (!s_acc_min || !s_acc_max || !s_vel_min || !s_vel_max || !s_flags)
        return NULL;
    PyObject *m = PyModule_Create(&vsf_module);
    if (m == NULL)
        return NULL;
    Py_INCREF(&CoreType);
    if (PyModule_AddObject(m, "VSFilterCore", (PyObject *)&CoreType) < 0) {
        Py_DECREF(&CoreType);
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
