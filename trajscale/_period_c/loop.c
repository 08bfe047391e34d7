/* The loop's estimates and the torque-rate stage, compiled:
 * trajscale.estimates.PyLoopEstimates (LoopCore) and
 * trajscale.command.PyCommandStage (StageCore), line for line, over the
 * same floats in the same order. follow.c calls the loop_* and stage_*
 * functions directly; the methods are the references' for the Python
 * period and the parity tests.
 */
#include "kernels.h"

/* ------------------------------------------------------------ LoopCore */

static void
loop_dealloc(Loop *l)
{
    PyMem_Free(l->block);
    Py_TYPE(l)->tp_free((PyObject *)l);
}

static const double SIGMA_PER_D2 = 0.51, SIGMA_PER_SCALE = 0.88;

static double
kalman_gain(double process, double noise)
{
    if (!(noise > 0.0))
        return 1.0;
    double r = process / noise;
    double lam = r * r;
    return py_min(1.0, 0.5 * (sqrt(lam * lam + 4.0 * lam) - lam));
}

/* _setup(n, period, bandwidth, state, v_hold, acceleration_noise, refresh). */
static PyObject *
loop_setup(Loop *l, PyObject *args, PyObject *kwds)
{
    static char *kwlist[] = {"n", "period", "bandwidth", "state", "v_hold",
                             "acceleration_noise", "refresh", NULL};
    Py_ssize_t n;
    double period, bw, acc_noise;
    int state;
    long long refresh;
    PyObject *vh;
    if (!PyArg_ParseTupleAndKeywords(args, kwds, "nddpOdL:_setup", kwlist, &n, &period,
                                     &bw, &state, &vh, &acc_noise, &refresh))
        return NULL;
    if (n <= 0 || !(bw * period >= 0.0 && bw * period < 1.0) || refresh < 1) {
        PyErr_SetString(PyExc_ValueError, "LoopCore: bad constants");
        return NULL;
    }
    PyMem_Free(l->block);
    /* 18 vectors of n, and the Cholesky factor (n, n). */
    l->block = PyMem_Calloc((size_t)(18 * n + n * n), sizeof(double));
    if (l->block == NULL)
        return PyErr_NoMemory();
    double *p = l->block;
    double **slots[] = {&l->v_hold, &l->hold, &l->alpha, &l->beta, &l->nv.mean, &l->nv.floor,
                        &l->q, &l->v, &l->v1, &l->v2, &l->acc, &l->p0,
                        &l->integral, &l->w, &l->corr, &l->work, &l->work2, &l->vd_pred,
                        &l->chol};
    for (size_t i = 0; i < sizeof(slots) / sizeof(slots[0]); i++) {
        *slots[i] = p;
        p += n;
    }
    l->n = n;
    if (vec_need(vh, l->v_hold, n, "v_hold") < 0)
        return NULL;
    for (Py_ssize_t i = 0; i < n; i++) {
        l->hold[i] = l->v_hold[i];
        l->alpha[i] = l->beta[i] = 1.0;
        l->nv.floor[i] = 1e-9;
    }
    l->nv.window = 200;
    l->nv.clip = 6.0;
    l->nv.count = 0;
    l->period = period;
    l->bandwidth = bw;
    l->state = state;
    l->acc_noise = acc_noise;
    l->refresh = refresh;
    l->count = 0;
    loop_reset_c(l);
    Py_RETURN_NONE;
}

void
loop_reset_c(Loop *l)
{
    l->have_q = l->have_v1 = l->have_v2 = l->have_acc = l->have_p0 = 0;
    l->have_corr = l->have_vd_pred = 0;
    for (Py_ssize_t i = 0; i < l->n; i++)
        l->integral[i] = l->w[i] = 0.0;
}

static int
ready(Loop *l)
{
    if (l->block == NULL) {
        PyErr_SetString(PyExc_RuntimeError, "LoopCore: _setup() not called");
        return 0;
    }
    return 1;
}

static void
tune(Loop *l, const double *noise_q)
{
    double T = l->period;
    double p_v = l->acc_noise * T;
    for (Py_ssize_t i = 0; i < l->n; i++) {
        double sv = l->nv.mean[i];
        double a = kalman_gain(p_v, SIGMA_PER_D2 * sv);
        l->alpha[i] = a;
        double s_v = SIGMA_PER_D2 * sv * sqrt(a / (2.0 - a));
        l->beta[i] = kalman_gain(py_max(s_v, 0.5 * p_v) * T, SIGMA_PER_SCALE * noise_q[i]);
        l->hold[i] = l->v_hold[i] + py_max(0.0, 3.0 * s_v - 1e-3 * l->v_hold[i]);
    }
}

void
loop_feedback_c(Loop *l, const double *q, const double *vm, const double *noise_q,
                double *q_out, double *v_out)
{
    Py_ssize_t n = l->n;
    if (l->have_v2) {
        double *d = l->work;
        for (Py_ssize_t i = 0; i < n; i++)
            d[i] = vm[i] - 2.0 * l->v1[i] + l->v2[i];
        noise_update(&l->nv, d, n);
    }
    if (l->have_v1) {
        memcpy(l->v2, l->v1, (size_t)n * sizeof(double));
        l->have_v2 = 1;
    }
    else
        l->have_v2 = 0;
    memcpy(l->v1, vm, (size_t)n * sizeof(double));
    l->have_v1 = 1;
    if (l->count < l->refresh || l->count % l->refresh == 0)
        tune(l, noise_q);
    l->count += 1;
    if (!l->have_q) {
        memcpy(l->q, q, (size_t)n * sizeof(double));
        memcpy(l->v, vm, (size_t)n * sizeof(double));
        l->have_q = 1;
    }
    else {
        double T = l->period;
        for (Py_ssize_t i = 0; i < n; i++) {
            double x = l->q[i], v = l->v[i], a = l->have_acc ? l->acc[i] : 0.0;
            double ga = l->alpha[i], gb = l->beta[i], v1, x1;
            if (ga >= 1.0)
                v1 = vm[i];
            else {
                double vp = v + T * a;
                v1 = vp + ga * (vm[i] - vp);
            }
            if (gb >= 1.0)
                x1 = q[i];
            else {
                double xp = x + 0.5 * T * (v + v1);
                x1 = xp + gb * (q[i] - xp);
            }
            l->q[i] = x1;
            l->v[i] = v1;
        }
    }
    memcpy(q_out, l->q, (size_t)n * sizeof(double));
    memcpy(v_out, l->v, (size_t)n * sizeof(double));
}

int
loop_disturbance_c(Loop *l, const double *h, const double *v_path, const double *v_fb,
                   double *comp)
{
    double K = l->bandwidth;
    if (K == 0.0)
        return 0;
    Py_ssize_t n = l->n;
    double *ed = l->work, *p = l->work2;
    for (Py_ssize_t i = 0; i < n; i++)
        ed[i] = v_path[i] - v_fb[i];
    for (Py_ssize_t i = 0; i < n; i++) {
        double acc = 0.0;
        for (Py_ssize_t j = 0; j < n; j++)
            acc += h[i * n + j] * ed[j];
        p[i] = acc;
    }
    if (!l->have_p0 || !l->have_corr) {
        memcpy(l->p0, p, (size_t)n * sizeof(double));
        l->have_p0 = 1;
        for (Py_ssize_t i = 0; i < n; i++) {
            l->integral[i] = l->w[i] = 0.0;
            comp[i] = 0.0;
        }
        return 1;
    }
    double T = l->period;
    if (l->have_vd_pred) {
        /* The desired velocity's change the feed-forward did not make (an
         * exact stop, a resync): no torque of the arm's, so p0 follows it. */
        for (Py_ssize_t i = 0; i < n; i++)
            ed[i] = v_path[i] - l->vd_pred[i];
        for (Py_ssize_t i = 0; i < n; i++) {
            double acc = 0.0;
            for (Py_ssize_t j = 0; j < n; j++)
                acc += h[i * n + j] * ed[j];
            l->p0[i] = l->p0[i] + acc;
        }
    }
    for (Py_ssize_t i = 0; i < n; i++) {
        double s = l->integral[i], last = l->w[i], c = l->corr[i], v = v_fb[i], e;
        s = s + T * (c + last);
        double out = c > 0.0 ? v : c < 0.0 ? -v : 0.0;
        if (out >= l->hold[i]) {
            s = -last / K - (p[i] - l->p0[i]);
            e = last;
        }
        else
            e = -K * (p[i] - l->p0[i] + s);
        l->w[i] = e;
        l->integral[i] = s;
        comp[i] = -e;
    }
    return 1;
}

/* H^-1 b by Cholesky into x (b and x may not alias): 0, or -1 not positive
 * definite (estimates.py _cholesky_solve). */
static int
cholesky_solve(Loop *l, const double *h, const double *b, double *x)
{
    Py_ssize_t n = l->n;
    double *L = l->chol, *y = l->work;
    for (Py_ssize_t i = 0; i < n * n; i++)
        L[i] = 0.0;
    for (Py_ssize_t i = 0; i < n; i++)
        for (Py_ssize_t j = 0; j <= i; j++) {
            double s = h[i * n + j];
            for (Py_ssize_t k = 0; k < j; k++)
                s -= L[i * n + k] * L[j * n + k];
            if (i == j) {
                if (!(s > 0.0))
                    return -1;
                L[i * n + i] = sqrt(s);
            }
            else
                L[i * n + j] = s / L[j * n + j];
        }
    for (Py_ssize_t i = 0; i < n; i++) {
        double s = b[i];
        for (Py_ssize_t k = 0; k < i; k++)
            s -= L[i * n + k] * y[k];
        y[i] = s / L[i * n + i];
    }
    for (Py_ssize_t i = n - 1; i >= 0; i--) {
        double s = y[i];
        for (Py_ssize_t k = i + 1; k < n; k++)
            s -= L[k * n + i] * x[k];
        x[i] = s / L[i * n + i];
    }
    return 0;
}

void
loop_predict_c(Loop *l, const double *dq, const double *ddq, double xd, double u,
               const double *tau, const double *model, const double *comp,
               const double *h)
{
    Py_ssize_t n = l->n;
    double T = l->period, s2 = xd * xd;
    for (Py_ssize_t i = 0; i < n; i++)
        l->corr[i] = tau[i] - model[i];
    l->have_corr = 1;
    /* The next period's desired velocity, as the feed-forward makes it. */
    for (Py_ssize_t i = 0; i < n; i++)
        l->vd_pred[i] = dq[i] * xd + T * (ddq[i] * s2 + dq[i] * u);
    l->have_vd_pred = 1;
    if (!l->state)
        return;
    double *c = l->work2;
    for (Py_ssize_t i = 0; i < n; i++)
        c[i] = comp == NULL ? l->corr[i] : l->corr[i] - comp[i];
    double s = xd * xd;
    double *x = l->acc; /* the solution, then (index by index) acc */
    int ok = cholesky_solve(l, h, c, x) == 0;
    for (Py_ssize_t i = 0; i < n; i++) {
        double a = ddq[i] * s + dq[i] * u;
        l->acc[i] = ok ? a + x[i] : a;
    }
    l->have_acc = 1;
}

/* ---- the methods (the reference's API) ---- */

static int
need_vec(PyObject *o, double *out, Py_ssize_t n, const char *what)
{
    return vec_need(o, out, n, what);
}

static int
noise_q_of(PyObject *screen, double *out, Py_ssize_t n)
{
    if (PyObject_TypeCheck(screen, &ScreenType)) {
        Screen *s = (Screen *)screen;
        if (s->n != n) {
            PyErr_SetString(PyExc_ValueError, "LoopCore: a screen of another robot");
            return -1;
        }
        memcpy(out, s->nq.mean, (size_t)n * sizeof(double));
        return 0;
    }
    PyObject *nq = PyObject_GetAttrString(screen, "noise_q");
    if (nq == NULL)
        return -1;
    PyObject *mean = PyObject_GetAttrString(nq, "mean");
    Py_DECREF(nq);
    if (mean == NULL)
        return -1;
    int rc = need_vec(mean, out, n, "screen.noise_q.mean");
    Py_DECREF(mean);
    return rc;
}

/* feedback(q, q_dot, screen) -> (q_fb, v_fb) */
static PyObject *
loop_feedback(Loop *l, PyObject *const *args, Py_ssize_t nargs)
{
    if (nargs != 3) {
        PyErr_SetString(PyExc_TypeError, "feedback(q, q_dot, screen)");
        return NULL;
    }
    if (!ready(l))
        return NULL;
    if (!l->state)
        return PyTuple_Pack(2, args[0], args[1]);
    Py_ssize_t n = l->n;
    double stackbuf[5 * 16];
    double *buf = n <= 16 ? stackbuf : PyMem_Malloc(5 * (size_t)n * sizeof(double));
    if (buf == NULL)
        return PyErr_NoMemory();
    double *q = buf, *v = buf + n, *nq = buf + 2 * n, *qo = buf + 3 * n, *vo = buf + 4 * n;
    PyObject *res = NULL;
    if (need_vec(args[0], q, n, "q") == 0 && need_vec(args[1], v, n, "q_dot") == 0 &&
        noise_q_of(args[2], nq, n) == 0) {
        loop_feedback_c(l, q, v, nq, qo, vo);
        res = Py_BuildValue("(NN)", vec_new(qo, n), vec_new(vo, n));
    }
    if (buf != stackbuf)
        PyMem_Free(buf);
    return res;
}

/* disturbance(h, v_path, v_fb) -> comp, or None */
static PyObject *
loop_disturbance(Loop *l, PyObject *const *args, Py_ssize_t nargs)
{
    if (nargs != 3) {
        PyErr_SetString(PyExc_TypeError, "disturbance(h, v_path, v_fb)");
        return NULL;
    }
    if (!ready(l))
        return NULL;
    if (l->bandwidth == 0.0)
        Py_RETURN_NONE;
    Py_ssize_t n = l->n;
    double *buf = PyMem_Malloc((size_t)(n * n + 3 * n) * sizeof(double));
    if (buf == NULL)
        return PyErr_NoMemory();
    double *h = buf, *vp = buf + n * n, *vf = vp + n, *c = vf + n;
    PyObject *res = NULL;
    if (read_square(args[0], h, n, "h") == 0 && need_vec(args[1], vp, n, "v_path") == 0 &&
        need_vec(args[2], vf, n, "v_fb") == 0) {
        loop_disturbance_c(l, h, vp, vf, c);
        res = vec_new(c, n);
    }
    PyMem_Free(buf);
    return res;
}

/* predict(dq, ddq, x_dot, u, tau, model_torque, comp, h) */
static PyObject *
loop_predict(Loop *l, PyObject *const *args, Py_ssize_t nargs)
{
    if (nargs != 8) {
        PyErr_SetString(PyExc_TypeError,
                        "predict(dq, ddq, x_dot, u, tau, model_torque, comp, h)");
        return NULL;
    }
    if (!ready(l))
        return NULL;
    Py_ssize_t n = l->n;
    double xd = PyFloat_AsDouble(args[2]);
    if (xd == -1.0 && PyErr_Occurred())
        return NULL;
    double u = PyFloat_AsDouble(args[3]);
    if (u == -1.0 && PyErr_Occurred())
        return NULL;
    double *buf = PyMem_Malloc((size_t)(n * n + 5 * n) * sizeof(double));
    if (buf == NULL)
        return PyErr_NoMemory();
    double *h = buf, *dq = buf + n * n, *ddq = dq + n, *tau = ddq + n, *model = tau + n;
    double *comp = model + n;
    int has_comp = args[6] != Py_None, ok = 0;
    if (need_vec(args[0], dq, n, "dq") == 0 && need_vec(args[1], ddq, n, "ddq") == 0 &&
        need_vec(args[4], tau, n, "tau") == 0 &&
        need_vec(args[5], model, n, "model_torque") == 0 &&
        (!has_comp || need_vec(args[6], comp, n, "comp") == 0) &&
        read_square(args[7], h, n, "h") == 0) {
        loop_predict_c(l, dq, ddq, xd, u, tau, model, has_comp ? comp : NULL, h);
        ok = 1;
    }
    PyMem_Free(buf);
    if (!ok)
        return NULL;
    Py_RETURN_NONE;
}

static PyObject *
loop_reset(Loop *l, PyObject *Py_UNUSED(ignored))
{
    if (!ready(l))
        return NULL;
    loop_reset_c(l);
    Py_RETURN_NONE;
}

static PyObject *
loop_get_estimate(Loop *l, void *c)
{
    return ready(l) ? vec_new(l->w, l->n) : NULL;
}

static PyObject *
loop_get_alpha(Loop *l, void *c)
{
    return ready(l) ? list_new(l->alpha, l->n) : NULL;
}

static PyObject *
loop_get_beta(Loop *l, void *c)
{
    return ready(l) ? list_new(l->beta, l->n) : NULL;
}

static PyObject *
loop_get_bandwidth(Loop *l, void *c)
{
    return PyFloat_FromDouble(l->bandwidth);
}

static PyObject *
loop_get_state(Loop *l, void *c)
{
    return PyBool_FromLong(l->state);
}

static PyGetSetDef loop_getset[] = {
    {"estimate", (getter)loop_get_estimate, NULL, "w_hat [N or N m].", NULL},
    {"alpha", (getter)loop_get_alpha, NULL, "Velocity gains per joint.", NULL},
    {"beta", (getter)loop_get_beta, NULL, "Position gains per joint.", NULL},
    {"bandwidth", (getter)loop_get_bandwidth, NULL, "K [1/s] (0: off).", NULL},
    {"state", (getter)loop_get_state, NULL, "Whether the state estimate runs.", NULL},
    {NULL},
};

static PyMethodDef loop_methods[] = {
    {"_setup", (PyCFunction)(void (*)(void))loop_setup, METH_VARARGS | METH_KEYWORDS,
     "The constants."},
    {"reset", (PyCFunction)loop_reset, METH_NOARGS, "Start again from the next reading."},
    {"feedback", (PyCFunction)(void (*)(void))loop_feedback, METH_FASTCALL,
     "feedback(q, q_dot, screen) -> (q_fb, v_fb)."},
    {"disturbance", (PyCFunction)(void (*)(void))loop_disturbance, METH_FASTCALL,
     "disturbance(h, v_path, v_fb) -> compensation, or None."},
    {"predict", (PyCFunction)(void (*)(void))loop_predict, METH_FASTCALL,
     "predict(dq, ddq, x_dot, u, tau, model_torque, comp, h)."},
    {NULL},
};

PyTypeObject LoopType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "trajscale._period.LoopCore",
    .tp_basicsize = sizeof(Loop),
    .tp_flags = Py_TPFLAGS_DEFAULT | Py_TPFLAGS_BASETYPE,
    .tp_doc = "The loop's state and disturbance estimates (see trajscale.estimates).",
    .tp_new = PyType_GenericNew,
    .tp_dealloc = (destructor)loop_dealloc,
    .tp_methods = loop_methods,
    .tp_getset = loop_getset,
};

/* ----------------------------------------------------------- StageCore */

static void
stage_dealloc(Stage *s)
{
    PyMem_Free(s->block);
    Py_TYPE(s)->tp_free((PyObject *)s);
}

/* _setup(torque_limit, step): step = torque_rate_limit * period. */
static PyObject *
stage_setup(Stage *s, PyObject *args, PyObject *kwds)
{
    static char *kwlist[] = {"torque_limit", "step", NULL};
    PyObject *lim, *step;
    if (!PyArg_ParseTupleAndKeywords(args, kwds, "OO:_setup", kwlist, &lim, &step))
        return NULL;
    Py_ssize_t n = PyObject_Length(lim);
    if (n <= 0) {
        if (!PyErr_Occurred())
            PyErr_SetString(PyExc_ValueError, "StageCore: no torque limit");
        return NULL;
    }
    PyMem_Free(s->block);
    s->block = PyMem_Calloc(3 * (size_t)n, sizeof(double));
    if (s->block == NULL)
        return PyErr_NoMemory();
    s->n = n;
    s->limit = s->block;
    s->step = s->block + n;
    s->last = s->block + 2 * n;
    s->have_last = 0;
    if (vec_need(lim, s->limit, n, "torque_limit") < 0 ||
        vec_need(step, s->step, n, "torque step") < 0)
        return NULL;
    Py_RETURN_NONE;
}

int
stage_apply_c(Stage *s, double *tau)
{
    Py_ssize_t n = s->n;
    if (!s->have_last) {
        memcpy(s->last, tau, (size_t)n * sizeof(double));
        s->have_last = 1;
        return 0;
    }
    int limited = 0;
    for (Py_ssize_t i = 0; i < n; i++) {
        double lo = s->last[i] - s->step[i], hi = s->last[i] + s->step[i];
        double x = py_min(py_max(tau[i], lo), hi);
        if (x != tau[i])
            limited = 1;
        tau[i] = x;
    }
    if (limited)
        for (Py_ssize_t i = 0; i < n; i++)
            tau[i] = py_min(py_max(tau[i], -s->limit[i]), s->limit[i]);
    memcpy(s->last, tau, (size_t)n * sizeof(double));
    return limited;
}

static int
stage_ready(Stage *s)
{
    if (s->block == NULL) {
        PyErr_SetString(PyExc_RuntimeError, "StageCore: _setup() not called");
        return 0;
    }
    return 1;
}

/* apply(tau) -> (sent, limited) */
static PyObject *
stage_apply(Stage *s, PyObject *arg)
{
    if (!stage_ready(s))
        return NULL;
    PyObject *out = vec_zeros(s->n);
    if (out == NULL)
        return NULL;
    double *t = PyArray_DATA((PyArrayObject *)out);
    if (vec_need(arg, t, s->n, "tau") < 0) {
        Py_DECREF(out);
        return NULL;
    }
    int limited = stage_apply_c(s, t);
    return Py_BuildValue("(NO)", out, limited ? Py_True : Py_False);
}

/* reset(tau=None) */
static PyObject *
stage_reset(Stage *s, PyObject *const *args, Py_ssize_t nargs)
{
    if (!stage_ready(s))
        return NULL;
    if (nargs > 1) {
        PyErr_SetString(PyExc_TypeError, "reset(tau=None)");
        return NULL;
    }
    if (nargs == 0 || args[0] == Py_None) {
        s->have_last = 0;
        Py_RETURN_NONE;
    }
    if (vec_need(args[0], s->last, s->n, "tau") < 0)
        return NULL;
    s->have_last = 1;
    Py_RETURN_NONE;
}

static PyObject *
stage_get_last(Stage *s, void *c)
{
    if (!stage_ready(s))
        return NULL;
    if (!s->have_last)
        Py_RETURN_NONE;
    return vec_new(s->last, s->n);
}

static PyGetSetDef stage_getset[] = {
    {"last", (getter)stage_get_last, NULL, "The last torque sent, or None.", NULL},
    {NULL},
};

static PyMethodDef stage_methods[] = {
    {"_setup", (PyCFunction)(void (*)(void))stage_setup, METH_VARARGS | METH_KEYWORDS,
     "_setup(torque_limit, step)."},
    {"apply", (PyCFunction)stage_apply, METH_O, "apply(tau) -> (sent, limited)."},
    {"reset", (PyCFunction)(void (*)(void))stage_reset, METH_FASTCALL,
     "reset(tau=None): forget (or set) the last torque sent."},
    {NULL},
};

PyTypeObject StageType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "trajscale._period.StageCore",
    .tp_basicsize = sizeof(Stage),
    .tp_flags = Py_TPFLAGS_DEFAULT | Py_TPFLAGS_BASETYPE,
    .tp_doc = "The torque-rate stage (see trajscale.command).",
    .tp_new = PyType_GenericNew,
    .tp_dealloc = (destructor)stage_dealloc,
    .tp_methods = stage_methods,
    .tp_getset = stage_getset,
};
