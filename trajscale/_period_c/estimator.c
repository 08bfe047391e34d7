/* The bounds estimator's period, compiled: trajscale.bounds.BoundsEstimator.
 *
 * EstimatorCore is the base of BoundsEstimator. Its _update_c() is the
 * reference's update(): the path at x (the path's own evaluate), one CRBA
 * and one RNEA through Pinocchio's Python functions, then the arithmetic
 * of (9)-(15), the joint acceleration limits and the guard, in the
 * reference's order; _terms_c() is terms(). _command_c(u) is the period's
 * torque from the same terms (FollowPeriod._py_follow's arithmetic).
 */
#include "kernels.h"



static PyObject **
estimator_objects(Estimator *e, int *count)
{
    *count = 13;
    return &e->model;
}

static int
estimator_traverse(Estimator *e, visitproc visit, void *arg)
{
    int count;
    PyObject **objs = estimator_objects(e, &count);
    for (int i = 0; i < count; i++)
        Py_VISIT(objs[i]);
    return 0;
}

static int
estimator_clear(Estimator *e)
{
    int count;
    PyObject **objs = estimator_objects(e, &count);
    for (int i = 0; i < count; i++)
        Py_CLEAR(objs[i]);
    return 0;
}

static void
estimator_dealloc(Estimator *e)
{
    PyObject_GC_UnTrack(e);
    estimator_clear(e);
    PyMem_Free(e->block);
    PyMem_Free(e->gs);
    Py_TYPE(e)->tp_free((PyObject *)e);
}

/* _setup(model, data, crba, rnea, evaluate, new_bounds, kp, kv, damping,
 *        friction, tau_max, vel_max, acc_idx, acc_lim, weighting, mask, actuator):
 * weighting 0 none, 1 every joint, 2 the joints of mask; actuator is the
 * torque limit the command saturates at [N or N m]. */
static PyObject *
estimator_setup(Estimator *e, PyObject *args, PyObject *kwds)
{
    static char *kwlist[] = {"model", "data", "crba", "rnea", "evaluate", "new_bounds",
                             "kp", "kv", "damping", "friction", "tau_max", "vel_max",
                             "acc_idx", "acc_lim", "weighting", "mask", "actuator", NULL};
    PyObject *model, *data, *crba, *rnea, *evaluate, *nb, *kp, *kv, *damp, *fric;
    PyObject *tmax, *vmax, *aidx, *alim, *mask, *act;
    int weighting;
    if (!PyArg_ParseTupleAndKeywords(args, kwds, "OOOOOOOOOOOOOOiOO:_setup", kwlist,
                                     &model, &data, &crba, &rnea, &evaluate, &nb, &kp,
                                     &kv, &damp, &fric, &tmax, &vmax, &aidx, &alim,
                                     &weighting, &mask, &act))
        return NULL;
    Py_ssize_t n = PyObject_Length(kp);
    Py_ssize_t na = PyObject_Length(aidx);
    if (n <= 0 || na < 0) {
        if (!PyErr_Occurred())
            PyErr_SetString(PyExc_ValueError, "the estimator needs joints");
        return NULL;
    }
    PyMem_Free(e->block);
    size_t doubles = (size_t)(14 * n + n * n + na + 1);
    e->block = PyMem_Calloc(doubles * sizeof(double) + (size_t)(na + 1) *
                            sizeof(Py_ssize_t) + (size_t)n + 1, 1);
    if (e->block == NULL)
        return PyErr_NoMemory();
    double *p = e->block;
    e->kp = p; p += n;
    e->kv = p; p += n;
    e->damping = p; p += n;
    e->friction = p; p += n;
    e->tau_max = p; p += n;
    e->vel_max = p; p += n;
    e->actuator = p; p += n;
    e->c_b1 = p; p += n;
    e->c_b2 = p; p += n;
    e->c_b2ff = p; p += n;
    e->c_b2bound = p; p += n;
    e->c_work = p; p += 3 * n + n * n; /* g dg ddg, H */
    e->acc_lim = p; p += na + 1;
    e->acc_idx = (Py_ssize_t *)p;
    e->mask = (char *)(e->acc_idx + na + 1);
    e->n = n;
    e->n_acc = na;
    PyObject *src[] = {kp, kv, damp, fric, tmax, vmax, act};
    double *dst[] = {e->kp,      e->kv,      e->damping, e->friction,
                     e->tau_max, e->vel_max, e->actuator};
    const char *names[] = {"kp",           "kv",
                           "damping",      "friction",
                           "torque_limit", "velocity_limit",
                           "actuator torque limit"};
    for (int i = 0; i < 7; i++)
        if (vec_need(src[i], dst[i], n, names[i]) < 0)
            return NULL;
    e->coulomb = 0;
    for (Py_ssize_t i = 0; i < n; i++)
        if (e->friction[i] > 0.0)
            e->coulomb = 1;
    if (na > 0 && vec_need(alim, e->acc_lim, na, "acceleration limits") < 0)
        return NULL;
    for (Py_ssize_t i = 0; i < na; i++) {
        PyObject *item = PySequence_GetItem(aidx, i);
        if (item == NULL)
            return NULL;
        Py_ssize_t j = PyNumber_AsSsize_t(item, PyExc_ValueError);
        Py_DECREF(item);
        if (j == -1 && PyErr_Occurred())
            return NULL;
        if (j < 0 || j >= n) {
            PyErr_SetString(PyExc_ValueError, "acceleration limit index out of range");
            return NULL;
        }
        e->acc_idx[i] = j;
    }
    e->weighting = weighting;
    if (weighting == WEIGHT_SOME) {
        for (Py_ssize_t i = 0; i < n; i++) {
            PyObject *item = PySequence_GetItem(mask, i);
            if (item == NULL)
                return NULL;
            int t = PyObject_IsTrue(item);
            Py_DECREF(item);
            if (t < 0)
                return NULL;
            e->mask[i] = (char)t;
        }
    }
    PyObject *objs[] = {model, data, crba, rnea, evaluate, nb};
    PyObject **slots[] = {&e->model, &e->data, &e->crba, &e->rnea, &e->evaluate,
                          &e->new_bounds};
    for (int i = 0; i < 6; i++) {
        Py_INCREF(objs[i]);
        Py_XSETREF(*slots[i], objs[i]);
    }
    e->have_terms = 0;
    Py_RETURN_NONE;
}

/* _set_guard(table, inv_dx, x_final, period) or _set_guard(None): the
 * guard's squared velocities on its grid (VelocityGuard._s). */
static PyObject *
estimator_set_guard(Estimator *e, PyObject *args)
{
    PyObject *table;
    double inv_dx = 0.0, x_final = 0.0, period = 0.0;
    if (!PyArg_ParseTuple(args, "O|ddd", &table, &inv_dx, &x_final, &period))
        return NULL;
    PyMem_Free(e->gs);
    e->gs = NULL;
    e->g_n = 0;
    if (table == Py_None)
        Py_RETURN_NONE;
    Py_ssize_t m = PyObject_Length(table);
    if (m < 2) {
        if (!PyErr_Occurred())
            PyErr_SetString(PyExc_ValueError, "a guard table of at least 2 entries");
        return NULL;
    }
    e->gs = PyMem_Malloc((size_t)m * sizeof(double));
    if (e->gs == NULL)
        return PyErr_NoMemory();
    if (vec_need(table, e->gs, m, "the guard's table") < 0) {
        PyMem_Free(e->gs);
        e->gs = NULL;
        return NULL;
    }
    e->g_n = m - 1;
    e->g_inv_dx = inv_dx;
    e->g_x_final = x_final;
    e->period = period;
    Py_RETURN_NONE;
}

/* VelocityGuard.__call__(x). */
static double
guard_at(Estimator *e, double x)
{
    const double *s = e->gs;
    if (x >= e->g_x_final)
        return sqrt(s[e->g_n]);
    if (x <= 0.0)
        return sqrt(s[0]);
    double f = x * e->g_inv_dx;
    double fi = floor(f); /* int(f) for f > 0 */
    if (fi >= (double)e->g_n)
        return sqrt(s[e->g_n]);
    Py_ssize_t i = (Py_ssize_t)fi;
    double w = f - fi;
    double v = s[i] + w * (s[i + 1] - s[i]);
    return v > 0.0 ? sqrt(v) : 0.0;
}

/* A float64 matrix (n, n) into out, row-major. */
/* An (n, n) float64 matrix into out, row by row: 0, or -1 with the error set
 * (naming what). The estimator's CRBA and the loop's h. */
int
read_square(PyObject *obj, double *out, Py_ssize_t n, const char *what)
{
    PyArrayObject *a = (PyArrayObject *)PyArray_FROMANY(obj, NPY_DOUBLE, 2, 2, 0);
    if (a == NULL)
        return -1;
    if (PyArray_DIM(a, 0) != n || PyArray_DIM(a, 1) != n) {
        Py_DECREF(a);
        PyErr_Format(PyExc_ValueError, "%s: not an (n, n) matrix", what);
        return -1;
    }
    const char *p = PyArray_BYTES(a);
    npy_intp s0 = PyArray_STRIDE(a, 0), s1 = PyArray_STRIDE(a, 1);
    for (Py_ssize_t i = 0; i < n; i++)
        for (Py_ssize_t j = 0; j < n; j++)
            out[i * n + j] = *(const double *)(p + i * s0 + j * s1);
    Py_DECREF(a);
    return 0;
}

/* Replace v by the signs dynamics.coulomb gives it: 1, -1, or 0 where
 * |v_i| <= 1e-12 max |v|. */
static void
coulomb_signs(double *v, Py_ssize_t n)
{
    double tiny = 0.0;
    for (Py_ssize_t i = 0; i < n; i++)
        if (fabs(v[i]) > tiny)
            tiny = fabs(v[i]);
    tiny = 1e-12 * tiny;
    for (Py_ssize_t i = 0; i < n; i++)
        v[i] = v[i] > tiny ? 1.0 : (v[i] < -tiny ? -1.0 : 0.0);
}

/* out += friction * sign(v) (dynamics.coulomb); v is not changed. */
void
add_coulomb(double *out, const double *friction, const double *v, Py_ssize_t n)
{
    double tiny = 0.0;
    for (Py_ssize_t i = 0; i < n; i++)
        if (fabs(v[i]) > tiny)
            tiny = fabs(v[i]);
    tiny = 1e-12 * tiny;
    for (Py_ssize_t i = 0; i < n; i++) {
        double sg = v[i] > tiny ? 1.0 : (v[i] < -tiny ? -1.0 : 0.0);
        out[i] = out[i] + friction[i] * sg;
    }
}

/* The terms (9)-(11) at the filter state and the measured state. */
static int
terms(Estimator *e, double x, double xd, PyObject *q_obj, PyObject *qd_obj)
{
    Py_ssize_t n = e->n;
    double *g = e->c_work, *dg = g + n, *ddg = g + 2 * n, *h = g + 3 * n;
    double stackbuf[64];
    double *q = n <= 16 ? stackbuf : PyMem_Malloc(4 * (size_t)n * sizeof(double));
    if (q == NULL) {
        PyErr_NoMemory();
        return -1;
    }
    double *qd = q + n, *v = q + 2 * n, *fb = q + 3 * n;
    int rc = -1;
    PyObject *xo = NULL, *out = NULL, *va = NULL, *aa = NULL, *ho = NULL, *to = NULL;
    PyObject *b1 = NULL, *b2 = NULL, *b2ff = NULL;
    if (vec_need(q_obj, q, n, "q") < 0 || vec_need(qd_obj, qd, n, "q_dot") < 0)
        goto done;
    xo = PyFloat_FromDouble(x);
    if (xo == NULL)
        goto done;
    PyObject *call = PyObject_CallOneArg(e->evaluate, xo);
    if (call == NULL)
        goto done;
    out = seq3(call, "path.evaluate(x)");
    Py_DECREF(call);
    if (out == NULL)
        goto done;
    PyObject **items = PySequence_Fast_ITEMS(out);
    PyObject *go = items[0], *dgo = items[1], *ddgo = items[2];
    if (vec_need(go, g, n, "Gamma(x)") < 0 || vec_need(dgo, dg, n, "Gamma'(x)") < 0 ||
        vec_need(ddgo, ddg, n, "Gamma''(x)") < 0)
        goto done;
    double s = xd * xd;
    for (Py_ssize_t i = 0; i < n; i++)
        v[i] = dg[i] * xd;
    va = vec_new(v, n);
    if (va == NULL)
        goto done;
    for (Py_ssize_t i = 0; i < n; i++)
        fb[i] = ddg[i] * s;
    aa = vec_new(fb, n);
    if (aa == NULL)
        goto done;
    PyObject *cargs[3] = {e->model, e->data, go};
    ho = PyObject_Vectorcall(e->crba, cargs, 3, NULL);
    if (ho == NULL || read_square(ho, h, n, "crba") < 0)
        goto done;
    PyObject *rargs[5] = {e->model, e->data, go, va, aa};
    to = PyObject_Vectorcall(e->rnea, rargs, 5, NULL);
    if (to == NULL || vec_need(to, e->c_b2ff, n, "rnea") < 0)
        goto done;
    for (Py_ssize_t i = 0; i < n; i++) {
        double acc = 0.0;
        for (Py_ssize_t j = 0; j < n; j++)
            acc += h[i * n + j] * dg[j];
        e->c_b1[i] = acc;
    }
    for (Py_ssize_t i = 0; i < n; i++)
        e->c_b2ff[i] = e->c_b2ff[i] + e->damping[i] * v[i];
    if (e->coulomb) /* dynamics.coulomb(friction, v_path) */
        add_coulomb(e->c_b2ff, e->friction, v, n);
    if (e->weighting == WEIGHT_NONE) {
        for (Py_ssize_t i = 0; i < n; i++)
            e->c_b2[i] = e->c_b2ff[i] +
                         (e->kp[i] * (g[i] - q[i]) + e->kv[i] * (v[i] - qd[i]));
    }
    else {
        for (Py_ssize_t i = 0; i < n; i++)
            fb[i] = e->kp[i] * (g[i] - q[i]) + e->kv[i] * (v[i] - qd[i]);
        for (Py_ssize_t i = 0; i < n; i++) {
            double acc = 0.0;
            for (Py_ssize_t j = 0; j < n; j++)
                acc += h[i * n + j] * fb[j];
            int w = e->weighting == WEIGHT_ALL || e->mask[i];
            e->c_b2[i] = e->c_b2ff[i] + (w ? acc : fb[i]);
        }
    }
    b1 = vec_new(e->c_b1, n);
    b2 = vec_new(e->c_b2, n);
    b2ff = vec_new(e->c_b2ff, n);
    if (b1 == NULL || b2 == NULL || b2ff == NULL)
        goto done;
    Py_INCREF(go);
    Py_XSETREF(e->q_path, go);
    Py_INCREF(dgo);
    Py_XSETREF(e->dq_path, dgo);
    Py_INCREF(ddgo);
    Py_XSETREF(e->ddq_path, ddgo);
    Py_XSETREF(e->v_path, va);
    va = NULL;
    Py_XSETREF(e->b1, b1);
    Py_XSETREF(e->b2, b2);
    Py_XSETREF(e->b2_ff, b2ff);
    b1 = b2 = b2ff = NULL;
    e->have_terms = 1;
    e->at_rest = !(xd > 0.0);
    rc = 0;
done:
    Py_XDECREF(xo);
    Py_XDECREF(out);
    Py_XDECREF(va);
    Py_XDECREF(aa);
    Py_XDECREF(ho);
    Py_XDECREF(to);
    Py_XDECREF(b1);
    Py_XDECREF(b2);
    Py_XDECREF(b2ff);
    if (q != stackbuf)
        PyMem_Free(q);
    return rc;
}

int
estimator_terms_run(Estimator *e, double x, double xd, PyObject *q, PyObject *q_dot)
{
    return terms(e, x, xd, q, q_dot);
}

static int
ready(Estimator *e)
{
    if (e->block == NULL || e->evaluate == NULL) {
        PyErr_SetString(PyExc_RuntimeError, "EstimatorCore: _setup() not called");
        return 0;
    }
    return 1;
}

static int
state_args(PyObject *const *args, Py_ssize_t nargs, double *x, double *xd,
           const char *name)
{
    if (nargs != 4) {
        PyErr_Format(PyExc_TypeError, "%s() takes 4 arguments (x, x_dot, q, q_dot)",
                     name);
        return -1;
    }
    *x = PyFloat_AsDouble(args[0]);
    if (*x == -1.0 && PyErr_Occurred())
        return -1;
    *xd = PyFloat_AsDouble(args[1]);
    if (*xd == -1.0 && PyErr_Occurred())
        return -1;
    return 0;
}

/* _terms_c(x, x_dot, q, q_dot): the reference's terms(). */
static PyObject *
estimator_terms(Estimator *e, PyObject *const *args, Py_ssize_t nargs)
{
    double x, xd;
    if (!ready(e) || state_args(args, nargs, &x, &xd, "terms") < 0)
        return NULL;
    if (terms(e, x, xd, args[2], args[3]) < 0)
        return NULL;
    Py_RETURN_NONE;
}

/* _update_c(x, x_dot, q, q_dot) -> Bounds: the reference's update(). */
static PyObject *
estimator_update(Estimator *e, PyObject *const *args, Py_ssize_t nargs)
{
    double x, xd;
    if (!ready(e) || state_args(args, nargs, &x, &xd, "update") < 0)
        return NULL;
    return estimator_run(e, x, xd, args[2], args[3]);
}

/* acceleration_bounds(b1, b2) of the reference, on this period's b1. */
void
estimator_torque_bounds(Estimator *e, const double *b2, double *lo_out, double *hi_out)
{
    Py_ssize_t n = e->n;
    const double *b1 = e->c_b1;
    double tiny = fabs(b1[0]);
    for (Py_ssize_t i = 1; i < n; i++)
        if (fabs(b1[i]) > tiny)
            tiny = fabs(b1[i]);
    tiny = 1e-12 * tiny;
    double acc_min = -INFINITY, acc_max = INFINITY;
    int joint = -1;
    for (Py_ssize_t i = 0; i < n; i++) {
        double a = b1[i], b = b2[i];
        if (-tiny <= a && a <= tiny)
            continue;
        double hi = (e->tau_max[i] - b) / a;
        double lo = (-e->tau_max[i] - b) / a;
        if (a < 0.0) {
            double t = hi;
            hi = lo;
            lo = t;
        }
        if (hi < acc_max) {
            acc_max = hi;
            joint = (int)i;
        }
        if (lo > acc_min)
            acc_min = lo;
    }
    e->torque_joint = joint;
    *lo_out = acc_min;
    *hi_out = acc_max;
}

/* bounds_b2(x_dot) of the reference: the b2 the torque bounds use, this
 * period's, or (Coulomb friction, at rest) a copy in c_b2bound with the
 * friction of the path's direction. */
const double *
estimator_bounds_b2(Estimator *e, double xd)
{
    Py_ssize_t n = e->n;
    const double *b2 = e->c_b2;
    if (e->coulomb && !(xd > 0.0)) {
        /* b2 - coulomb(friction, v_path) + coulomb(friction, dg) */
        const double *dg = e->c_work + n;
        double *v = e->c_b2bound; /* v_path, then the bounds' b2 */
        for (Py_ssize_t i = 0; i < n; i++)
            v[i] = dg[i] * xd;
        coulomb_signs(v, n);
        for (Py_ssize_t i = 0; i < n; i++)
            v[i] = b2[i] - e->friction[i] * v[i];
        add_coulomb(v, e->friction, dg, n);
        return v;
    }
    return b2;
}

/* path_acceleration_bounds(x_dot, extra) of the reference: the torque
 * bounds on bounds_b2 (plus extra, summed into buf, where not NULL), then
 * the joint acceleration bounds. */
void
estimator_path_acc_bounds(Estimator *e, double xd, const double *extra, double *buf,
                          double *lo_out, double *hi_out)
{
    Py_ssize_t n = e->n;
    const double *dg = e->c_work + n, *ddg = e->c_work + 2 * n;
    const double *b2 = estimator_bounds_b2(e, xd);
    if (extra != NULL) {
        for (Py_ssize_t i = 0; i < n; i++)
            buf[i] = b2[i] + extra[i];
        b2 = buf;
    }
    double acc_min, acc_max;
    estimator_torque_bounds(e, b2, &acc_min, &acc_max);
    /* joint_acceleration_bounds(dg, ddg, x_dot) */
    if (e->n_acc > 0) {
        double s = xd * xd;
        double t1 = fabs(dg[0]);
        for (Py_ssize_t i = 1; i < n; i++)
            if (fabs(dg[i]) > t1)
                t1 = fabs(dg[i]);
        t1 = 1e-12 * t1;
        double lo = -INFINITY, hi = INFINITY;
        for (Py_ssize_t k = 0; k < e->n_acc; k++) {
            Py_ssize_t i = e->acc_idx[k];
            double limit = e->acc_lim[k];
            double a = dg[i], drift = ddg[i] * s;
            if (-t1 <= a && a <= t1) {
                if (fabs(drift) > limit) {
                    lo = INFINITY;
                    hi = -INFINITY;
                    break;
                }
                continue;
            }
            double u1 = (-limit - drift) / a, u2 = (limit - drift) / a;
            if (a < 0.0) {
                double t = u1;
                u1 = u2;
                u2 = t;
            }
            lo = py_max(lo, u1);
            hi = py_min(hi, u2);
        }
        acc_min = py_max(acc_min, lo);
        acc_max = py_min(acc_max, hi);
    }
    *lo_out = acc_min;
    *hi_out = acc_max;
}

PyObject *
estimator_run(Estimator *e, double x, double xd, PyObject *q, PyObject *q_dot)
{
    if (terms(e, x, xd, q, q_dot) < 0)
        return NULL;
    Py_ssize_t n = e->n;
    const double *dg = e->c_work + n;
    double acc_min, acc_max;
    estimator_path_acc_bounds(e, xd, NULL, NULL, &acc_min, &acc_max);
    /* velocity_bound(dg) */
    double t2 = fabs(dg[0]);
    for (Py_ssize_t i = 1; i < n; i++)
        if (fabs(dg[i]) > t2)
            t2 = fabs(dg[i]);
    t2 = 1e-12 * t2;
    double vel_max = INFINITY;
    int vj = -1;
    for (Py_ssize_t i = 0; i < n; i++) {
        double d = dg[i];
        if (-t2 <= d && d <= t2)
            continue;
        double rho = e->vel_max[i] / (d > 0.0 ? d : -d);
        if (rho < vel_max) {
            vel_max = rho;
            vj = (int)i;
        }
    }
    e->velocity_joint = vj;
    if (e->gs != NULL) {
        double vc = guard_at(e, x + e->period * xd);
        if (vc < vel_max) {
            vel_max = vc;
            e->velocity_joint = -1;
        }
    }
    PyObject *nums[4] = {PyFloat_FromDouble(acc_min), PyFloat_FromDouble(acc_max),
                         PyFloat_FromDouble(0.0), PyFloat_FromDouble(vel_max)};
    PyObject *res = NULL;
    if (nums[0] && nums[1] && nums[2] && nums[3])
        res = PyObject_Vectorcall(e->new_bounds, nums, 4, NULL);
    for (int i = 0; i < 4; i++)
        Py_XDECREF(nums[i]);
    return res;
}

/* The period's torque: tau_cmd = b1 u + b2 (plus, with Coulomb friction,
 * from rest with u > 0, the friction of the path's direction), tau it saturated at the
 * actuator's limit, whether any joint was beyond it, the feedback b2 - b2_ff
 * (into correction) and tau_cmd less it (into model). A non-finite torque
 * is a FloatingPointError, as FollowPeriod._py_follow's. */
int
estimator_torque(Estimator *e, double u, PyObject **tau_cmd, PyObject **tau,
                 int *saturated, double *c, double *m)
{
    if (!ready(e))
        return -1;
    if (!e->have_terms) {
        PyErr_SetString(PyExc_RuntimeError, "_command_c before the terms");
        return -1;
    }
    Py_ssize_t n = e->n;
    PyObject *tc = vec_zeros(n), *ta = vec_zeros(n);
    if (tc == NULL || ta == NULL)
        goto fail;
    double *t = PyArray_DATA((PyArrayObject *)tc), *s = PyArray_DATA((PyArrayObject *)ta);
    int sat = 0;
    for (Py_ssize_t i = 0; i < n; i++) {
        t[i] = e->c_b1[i] * u + e->c_b2[i];
    }
    if (e->coulomb && e->at_rest && u > 0.0) /* the start from rest */
        add_coulomb(t, e->friction, e->c_work + n, n);
    for (Py_ssize_t i = 0; i < n; i++) {
        if (!isfinite(t[i])) {
            PyErr_SetString(PyExc_FloatingPointError, "non-finite torque");
            goto fail;
        }
    }
    for (Py_ssize_t i = 0; i < n; i++) {
        double lim = e->actuator[i];
        /* np.minimum(np.maximum(tau_cmd, -lim), lim) */
        double a = t[i] > -lim ? t[i] : -lim;
        s[i] = a < lim ? a : lim;
        if (fabs(t[i]) > lim)
            sat = 1;
        c[i] = e->c_b2[i] - e->c_b2ff[i];
        m[i] = t[i] - c[i];
    }
    *tau_cmd = tc;
    *tau = ta;
    *saturated = sat;
    return 0;
fail:
    Py_XDECREF(tc);
    Py_XDECREF(ta);
    return -1;
}

/* _command_c(u) -> (tau_cmd, tau, saturated, correction, model_torque). */
static PyObject *
estimator_command(Estimator *e, PyObject *arg)
{
    if (!ready(e))
        return NULL;
    double u = PyFloat_AsDouble(arg);
    if (u == -1.0 && PyErr_Occurred())
        return NULL;
    Py_ssize_t n = e->n;
    PyObject *co = vec_zeros(n), *mo = vec_zeros(n), *tc = NULL, *ta = NULL;
    int saturated;
    if (co == NULL || mo == NULL ||
        estimator_torque(e, u, &tc, &ta, &saturated,
                         PyArray_DATA((PyArrayObject *)co),
                         PyArray_DATA((PyArrayObject *)mo)) < 0) {
        Py_XDECREF(co);
        Py_XDECREF(mo);
        return NULL;
    }
    return Py_BuildValue("(NNONN)", tc, ta, saturated ? Py_True : Py_False, co, mo);
}

/* _set_actuator(limit): the torque limit _command_c saturates at. */
static PyObject *
estimator_set_actuator(Estimator *e, PyObject *arg)
{
    if (!ready(e))
        return NULL;
    if (vec_need(arg, e->actuator, e->n, "actuator torque limit") < 0)
        return NULL;
    Py_RETURN_NONE;
}

static PyMemberDef estimator_members[] = {
    {"q_path", T_OBJECT, offsetof(Estimator, q_path), 0, "Gamma(x) [joint units]."},
    {"dq_path", T_OBJECT, offsetof(Estimator, dq_path), 0,
     "Gamma'(x) [joint units per path unit]."},
    {"ddq_path", T_OBJECT, offsetof(Estimator, ddq_path), 0,
     "Gamma''(x) [joint units per path unit^2]."},
    {"b1", T_OBJECT, offsetof(Estimator, b1), 0,
     "H(Gamma) Gamma' [N or N m per path unit/s^2]."},
    {"b2", T_OBJECT, offsetof(Estimator, b2), 0, "b2 of (11) [N or N m]."},
    {"b2_ff", T_OBJECT, offsetof(Estimator, b2_ff), 0,
     "b2 without the feedback terms [N or N m]."},
    {"v_path", T_OBJECT, offsetof(Estimator, v_path), 0,
     "Gamma'(x) xdot, the desired joint velocity [joint units/s]."},
    {"torque_joint", T_INT, offsetof(Estimator, torque_joint), 0,
     "Index of the joint that sets U+ (-1 if none)."},
    {"velocity_joint", T_INT, offsetof(Estimator, velocity_joint), 0,
     "Index of the joint that sets xdot+ (-1 if none or the guard)."},
    {"_at_rest", T_INT, offsetof(Estimator, at_rest), 0,
     "The terms' x_dot not > 0 (start_friction)."},
    {NULL},
};

/* h: the inertia H(Gamma(x)) of the last terms, a new (n, n) array. */
static PyObject *
estimator_get_h(Estimator *e, void *closure)
{
    if (!ready(e))
        return NULL;
    Py_ssize_t n = e->n;
    npy_intp dims[2] = {n, n};
    PyObject *a = PyArray_SimpleNew(2, dims, NPY_DOUBLE);
    if (a != NULL)
        memcpy(PyArray_DATA((PyArrayObject *)a), e->c_work + 3 * n,
               (size_t)(n * n) * sizeof(double));
    return a;
}

static PyGetSetDef estimator_getset[] = {
    {"_h_c", (getter)estimator_get_h, NULL,
     "H(Gamma(x)) of the period's terms, the joint-space inertia.", NULL},
    {NULL},
};

static PyMethodDef estimator_methods[] = {
    {"_setup", (PyCFunction)(void (*)(void))estimator_setup, METH_VARARGS | METH_KEYWORDS,
     "The constants."},
    {"_set_guard", (PyCFunction)estimator_set_guard, METH_VARARGS,
     "_set_guard(table, inv_dx, x_final, period) or _set_guard(None)."},
    {"_set_actuator", (PyCFunction)estimator_set_actuator, METH_O,
     "_set_actuator(limit): the torque limit of _command_c [N or N m]."},
    {"_terms_c", (PyCFunction)(void (*)(void))estimator_terms, METH_FASTCALL,
     "_terms_c(x, x_dot, q, q_dot): the terms of the period."},
    {"_update_c", (PyCFunction)(void (*)(void))estimator_update, METH_FASTCALL,
     "_update_c(x, x_dot, q, q_dot) -> Bounds."},
    {"_command_c", (PyCFunction)estimator_command, METH_O,
     "_command_c(u) -> (tau_cmd, tau, saturated, correction, model_torque)."},
    {NULL},
};

PyTypeObject EstimatorType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "trajscale._period.EstimatorCore",
    .tp_basicsize = sizeof(Estimator),
    .tp_flags = Py_TPFLAGS_DEFAULT | Py_TPFLAGS_BASETYPE | Py_TPFLAGS_HAVE_GC,
    .tp_doc = "The bounds estimator's period (see trajscale.bounds).",
    .tp_new = PyType_GenericNew,
    .tp_dealloc = (destructor)estimator_dealloc,
    .tp_traverse = (traverseproc)estimator_traverse,
    .tp_clear = (inquiry)estimator_clear,
    .tp_methods = estimator_methods,
    .tp_members = estimator_members,
    .tp_getset = estimator_getset,
};
