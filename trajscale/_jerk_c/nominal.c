/* The nominal laws (PyJerkFilter._nominal and _nominal_velocity), through
 * Ruckig's Python objects as the reference calls them. */
#include "jerk.h"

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
int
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

/* _nominal(r, r_dot, r_ddot, v_max, a_lo, a_hi, j_lo, j_hi, x_end) into s. */
int
nominal(Jerk *f, double r, double r_dot, double r_ddot, double v_max, double a_lo,
        double a_hi, double j_lo, double j_hi, double x_end, double *s)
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
    double y = f->x - r, y_dot = f->x_dot - r_dot, y_ddot = f->x_ddot - r_ddot;
    double room = 1e-9 * (v_max + 1e-9);
    if (r >= x_end && r_dot <= room && min_acc <= y_ddot && y_ddot <= max_acc) {
        /* At rest at the end, which the hardest stop passes: no profile. */
        double over;
        if (stop_distance(y_dot, y_ddot, jerk, jerk, -min_acc, &over) < 0)
            return -1;
        if (over < INFINITY && y + over > 1e-9 * (1.0 + fabs(y)))
            return 0;
    }
    if (set1(inp, s_cur_p, y) < 0 || set1(inp, s_cur_v, y_dot) < 0 ||
        set1(inp, s_cur_a, y_ddot) < 0 ||
        set1(inp, s_max_v, py_max(v_max - r_dot, room)) < 0 ||
        set1(inp, s_min_v, py_min(-r_dot, -room)) < 0 || set1(inp, s_max_a, max_acc) < 0 ||
        set1(inp, s_min_a, min_acc) < 0 || set1(inp, s_max_j, jerk) < 0)
        return -1;
    int got = ruckig(f, inp);
    if (got <= 0)
        return got;
    double e, e_dot, e_ddot, T = f->dt; /* the error a period later */
    if (get1(f->out, s_new_p, &e) < 0 || get1(f->out, s_new_v, &e_dot) < 0 ||
        get1(f->out, s_new_a, &e_ddot) < 0)
        return -1;
    s[0] = r + T * (r_dot + 0.5 * T * r_ddot) + e;
    s[1] = r_dot + T * r_ddot + e_dot;
    s[2] = r_ddot + e_ddot;
    return 1;
}
