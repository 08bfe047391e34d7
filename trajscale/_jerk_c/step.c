/* JerkCore: the filter's state and its step (PyJerkFilter.step). */
#include "jerk.h"

/* JerkStatus's bits. */
enum {
    RDOT_SATURATED = 1,
    LOOK_AHEAD = 256,
    JERK_EMPTY = 512,
    NOT_VIABLE = 1024,
    NOMINAL_FAILED = 2048,
    BRAKE = 4096,
    LIMIT_CONFLICT = 8192,
    LEAD_CAPPED = 16384,
};

#define MAX_ABS 1e100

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
step_core(Jerk *f, const Limits *L, double r, double r_dot, double r_ddot, int brake,
          double v_cap)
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
    double v_max = here.velocity_bound, v_slope = here.velocity_slope;
    if (v_cap < v_max) { /* the governor's ceiling: flat */
        v_max = py_max(v_cap, 0.0);
        v_slope = 0.0;
        status |= LEAD_CAPPED;
    }
    int outrun = r_dot >= v_max && r > x;
    if (r_dot > v_max) {
        r_dot = v_max;
        r_ddot = v_slope * v;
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
    if (!(a_lo < r_ddot && r_ddot < a_hi)) { /* untrackable: at its velocity */
        r_ddot = 0.0;
        status |= RDOT_SATURATED;
    }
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
        got = nominal(f, r, r_dot, r_ddot, v_max, i_alo, i_ahi, i_jlo, i_jhi, x_end, st);
        if (got == 0)
            got = nominal(f, r, r_dot, r_ddot, v_max, a_lo, a_hi, pj_lo, pj_hi, x_end, st);
        if (got < 0)
            return -1;
        if (r < x_end && got == 1) { /* not _stops_in(nominal, c) */
            int stops;
            double tol = 1e-9 * (fabs(c->acc_min) + fabs(c->acc_max));
            if (viable_state(NULL, c, st[0], st[1], st[2], tol, &stops) < 0)
                return -1;
            if (!stops) {
                double st2[3];
                int g2 = nominal(f, x_end, 0.0, 0.0, v_max, i_alo, i_ahi, i_jlo, i_jhi, x_end,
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
        got = nominal(f, r, r_dot, r_ddot, v_ceiling, a_lo, a_hi, pj_lo, pj_hi, x_end, st);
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

/* step(r, r_dot, r_ddot, limits, *, brake=False, v_cap=inf) -> the period's
 * jerk. */
static PyObject *
jerk_step(Jerk *f, PyObject *const *args, size_t nargsf, PyObject *kwnames)
{
    Py_ssize_t nargs = PyVectorcall_NARGS(nargsf);
    Py_ssize_t nkw = kwnames == NULL ? 0 : PyTuple_GET_SIZE(kwnames);
    double r, r_dot, r_ddot, v_cap = INFINITY;
    int brake = 0, seen = 0, take = nargs == 4 && nkw <= 2;
    for (Py_ssize_t k = 0; take && k < nkw; k++) {
        PyObject *name = PyTuple_GET_ITEM(kwnames, k), *value = args[4 + k];
        if (PyUnicode_Check(name) && PyUnicode_Compare(name, s_brake) == 0 &&
            !(seen & 1)) {
            seen |= 1;
            if ((brake = PyObject_IsTrue(value)) < 0)
                return NULL;
        }
        else if (PyUnicode_Check(name) && PyUnicode_Compare(name, s_v_cap) == 0 &&
                 !(seen & 2)) {
            seen |= 2;
            take = PyFloat_CheckExact(value); /* else the reference's */
            if (take)
                v_cap = PyFloat_AS_DOUBLE(value);
        }
        else
            take = 0;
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
    if (step_core(f, L, r, r_dot, r_ddot, brake, v_cap) < 0)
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
     "step(r, r_dot, r_ddot, limits, *, brake=False, v_cap=inf) -> the period's "
     "mean jerk."},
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

PyTypeObject JerkType = {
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
