/* Dynamics: the Dormand-Prince and RK4 periods of any robot, pinocchio.aba
 * called back (see common.h). */
#include "common.h"

/* Dormand-Prince 5(4): the stage matrix (its last row the fifth-order
 * weights, first same as last) and the difference of the two solutions,
 * as plant.py's _DP_A and _DP_E (the same quotients, rounded the same). */
static double DP_A[7][7];
static double DP_E[7];
/* The weights of the dense output's last term, plant.py's _DP_D. */
static const double DP_D[7] = {
    -12715105075.0 / 11282082432.0, 0.0,
    87487479700.0 / 32700410799.0,  -10690763975.0 / 1880347072.0,
    701980252875.0 / 199316789632.0, -1453857185.0 / 822651844.0,
    69997945.0 / 29380423.0};

void
dp_tables(void)
{
    static const double a[7][7] = {
        {0, 0, 0, 0, 0, 0, 0},
        {1.0 / 5, 0, 0, 0, 0, 0, 0},
        {3.0 / 40, 9.0 / 40, 0, 0, 0, 0, 0},
        {44.0 / 45, -56.0 / 15, 32.0 / 9, 0, 0, 0, 0},
        {19372.0 / 6561, -25360.0 / 2187, 64448.0 / 6561, -212.0 / 729, 0, 0,
         0},
        {9017.0 / 3168, -355.0 / 33, 46732.0 / 5247, 49.0 / 176,
         -5103.0 / 18656, 0, 0},
        {35.0 / 384, 0, 500.0 / 1113, 125.0 / 192, -2187.0 / 6784, 11.0 / 84,
         0},
    };
    static const double b4[7] = {5179.0 / 57600,     0,
                                 7571.0 / 16695,     393.0 / 640,
                                 -92097.0 / 339200, 187.0 / 2100,
                                 1.0 / 40};
    memcpy(DP_A, a, sizeof(a));
    for (int j = 0; j < 7; j++)
        DP_E[j] = a[6][j] - b4[j];
}

typedef struct {
    PyObject_HEAD
    PyObject *aba, *model, *data;
    PyObject *bufs[3]; /* the arrays aba reads: q, v, tau - F v */
    Py_buffer views[3];
    int held; /* how many of views are held */
    Py_ssize_t n;
    double tolerance;
    double *mem; /* all of the below: one allocation */
    double *damping, *a0, *y, *yi, *k; /* k: 7 x 2n */
    double *friction;                  /* Coulomb friction [N or N m] */
    double *friction_velocity;         /* its regularisation's scales, n */
    int coulomb;                       /* any friction > 0 */
    double *rk;                        /* the RK4's 12 arrays of n */
    double *dense;                     /* the dense output's 4 arrays of n */
} DynObject;

static int
dyn_clear(DynObject *self)
{
    Py_CLEAR(self->aba);
    Py_CLEAR(self->model);
    Py_CLEAR(self->data);
    for (int i = 0; i < 3; i++)
        Py_CLEAR(self->bufs[i]);
    return 0;
}

static void
dyn_release(DynObject *self)
{
    for (int i = 0; i < self->held; i++)
        PyBuffer_Release(&self->views[i]);
    self->held = 0;
    PyMem_Free(self->mem);
    self->mem = NULL;
}

static void
dyn_dealloc(DynObject *self)
{
    PyObject_GC_UnTrack(self);
    dyn_release(self);
    dyn_clear(self);
    Py_TYPE(self)->tp_free((PyObject *)self);
}

static int
dyn_traverse(DynObject *self, visitproc visit, void *arg)
{
    Py_VISIT(self->aba);
    Py_VISIT(self->model);
    Py_VISIT(self->data);
    for (int i = 0; i < 3; i++)
        Py_VISIT(self->bufs[i]);
    return 0;
}

static int
dyn_init(DynObject *self, PyObject *args, PyObject *kwds)
{
    PyObject *aba, *model, *data, *damping, *b[3], *friction = Py_None, *fv = Py_None;
    double tol;
    static char *kwlist[] = {"aba",      "model",    "data",
                             "damping",  "q_buf",    "v_buf",
                             "tau_buf",  "tolerance", "friction",
                             "friction_velocity",    NULL};
    if (!PyArg_ParseTupleAndKeywords(args, kwds, "OOOOOOOd|OO", kwlist, &aba,
                                     &model, &data, &damping, &b[0], &b[1],
                                     &b[2], &tol, &friction, &fv))
        return -1;
    dyn_release(self);
    dyn_clear(self);
    Py_buffer dv;
    if (PyObject_GetBuffer(damping, &dv, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) <
        0)
        return -1;
    Py_ssize_t n = dv.len / (Py_ssize_t)sizeof(double);
    if (n < 1 || dv.itemsize != (Py_ssize_t)sizeof(double)) {
        PyBuffer_Release(&dv);
        PyErr_SetString(PyExc_ValueError,
                        "trajscale._plant: damping must be float64 numbers");
        return -1;
    }
    self->mem = PyMem_Malloc(sizeof(double) * (size_t)(38 * n));
    if (self->mem == NULL) {
        PyBuffer_Release(&dv);
        PyErr_NoMemory();
        return -1;
    }
    self->n = n;
    self->damping = self->mem;
    self->a0 = self->damping + n;
    self->y = self->a0 + n;     /* 2n */
    self->yi = self->y + 2 * n; /* 2n */
    self->k = self->yi + 2 * n; /* 7 x 2n */
    self->rk = self->k + 14 * n; /* 12 x n */
    self->dense = self->rk + 12 * n; /* 4 x n */
    self->friction = self->dense + 4 * n;
    self->friction_velocity = self->friction + n;
    memcpy(self->damping, dv.buf, sizeof(double) * (size_t)n);
    PyBuffer_Release(&dv);
    self->coulomb = 0;
    for (Py_ssize_t i = 0; i < n; i++) {
        self->friction[i] = 0.0;
        self->friction_velocity[i] = 1.0;
    }
    if (friction != Py_None) {
        Py_buffer fview;
        if (vec(friction, &fview, n, 0, "friction") < 0)
            return -1;
        memcpy(self->friction, fview.buf, sizeof(double) * (size_t)n);
        PyBuffer_Release(&fview);
        for (Py_ssize_t i = 0; i < n; i++)
            if (self->friction[i] != 0.0)
                self->coulomb = 1;
    }
    if (fv != Py_None) {
        Py_buffer sview;
        if (vec(fv, &sview, n, 0, "friction_velocity") < 0)
            return -1;
        memcpy(self->friction_velocity, sview.buf, sizeof(double) * (size_t)n);
        PyBuffer_Release(&sview);
        for (Py_ssize_t i = 0; i < n; i++)
            if (!(self->friction_velocity[i] > 0.0)) {
                PyErr_SetString(PyExc_ValueError,
                                "trajscale._plant: friction_velocity must be > 0");
                return -1;
            }
    }
    static const char *names[3] = {"q_buf", "v_buf", "tau_buf"};
    for (int i = 0; i < 3; i++) {
        if (vec(b[i], &self->views[i], n, 1, names[i]) < 0)
            return -1;
        self->held = i + 1;
        Py_INCREF(b[i]);
        self->bufs[i] = b[i];
    }
    Py_INCREF(aba);
    Py_INCREF(model);
    Py_INCREF(data);
    self->aba = aba;
    self->model = model;
    self->data = data;
    self->tolerance = tol;
    return 0;
}

/* out = aba(model, data, q, v, tau - F v - f tanh(v / v_s)): n
 * accelerations (the friction term only where some f is not zero). */
static int
accel(DynObject *self, const double *q, const double *v, const double *tau,
      double *out)
{
    Py_ssize_t n = self->n;
    double *qb = self->views[0].buf, *vb = self->views[1].buf,
           *tb = self->views[2].buf;
    for (Py_ssize_t i = 0; i < n; i++) {
        qb[i] = q[i];
        vb[i] = v[i];
        tb[i] = tau[i] - self->damping[i] * v[i];
    }
    if (self->coulomb)
        for (Py_ssize_t i = 0; i < n; i++)
            tb[i] = tb[i] -
                    self->friction[i] * tanh(v[i] / self->friction_velocity[i]);
    PyObject *args[5] = {self->model, self->data, self->bufs[0],
                         self->bufs[1], self->bufs[2]};
    PyObject *r = PyObject_Vectorcall(self->aba, args, 5, NULL);
    if (r == NULL)
        return -1;
    Py_buffer view;
    if (vec(r, &view, n, 0, "pinocchio.aba's result") < 0) {
        Py_DECREF(r);
        return -1;
    }
    memcpy(out, view.buf, sizeof(double) * (size_t)n);
    PyBuffer_Release(&view);
    Py_DECREF(r);
    return 0;
}

/* plant.py's _DormandPrince._grid_clear: whether the RK4 of steps steps
 * per period would neither hold nor clip a joint at its grid points within
 * step s of sub (of h [s], from the velocities v0 to v1, its stages in k):
 * the step's dense output (_dense_velocity) strictly inside vgrid at each
 * of them. */
static int
grid_clear(DynObject *self, const double *v0, const double *v1,
           const double *k, double h, long s, long sub, long steps,
           const double *vgrid)
{
    Py_ssize_t n = self->n, m = 2 * n;
    double *r2 = self->dense, *r3 = r2 + n, *r4 = r3 + n, *r5 = r4 + n;
    const double *a[7];
    for (int j = 0; j < 7; j++)
        a[j] = k + j * m + n;
    for (Py_ssize_t i = 0; i < n; i++) {
        r2[i] = v1[i] - v0[i];
        r3[i] = h * a[0][i] - r2[i];
        r4[i] = r2[i] - h * a[6][i] - r3[i];
        r5[i] = h * (DP_D[0] * a[0][i] + DP_D[2] * a[2][i] +
                     DP_D[3] * a[3][i] + DP_D[4] * a[4][i] +
                     DP_D[5] * a[5][i] + DP_D[6] * a[6][i]);
    }
    long first = (s * steps + sub - 1) / sub, last = ((s + 1) * steps) / sub;
    for (long j = first; j <= last; j++) {
        double theta = (double)(j * sub - s * steps) / (double)steps;
        double t1 = 1.0 - theta;
        for (Py_ssize_t i = 0; i < n; i++) {
            double x = v0[i] +
                       theta * (r2[i] +
                                t1 * (r3[i] + theta * (r4[i] + t1 * r5[i])));
            if (!(fabs(x) < vgrid[i]))
                return 0;
        }
    }
    return 1;
}

/* sub steps of h [s] of Dormand-Prince 5(4) from (q, v) with tau held, as
 * _DormandPrince._run: DP_SPLIT (and that step's error estimate in *worst)
 * at the first step whose estimate is above the tolerance, DP_LIMIT where
 * the saturation of the RK4 of steps steps could act in a step (neither
 * clear_of_limits with vlim nor grid_clear with vgrid; vlim NULL: not
 * checked), else
 * DP_OK with the fifth-order solution in qo, vo and the largest estimate.
 * fresh false reuses the acceleration at (q, v) of the previous call (the
 * same period, tried again with shorter steps). -1 with a Python error set
 * where pinocchio.aba failed.
 */
static int
dopri_run(DynObject *self, const double *q, const double *v,
          const double *tau, double h, long sub, long steps,
          const double *vlim, const double *vgrid, int fresh, double *qo,
          double *vo, double *worst_out)
{
    Py_ssize_t n = self->n, m = 2 * n;
    double ah[7][7];
    for (int i = 0; i < 7; i++)
        for (int j = 0; j < i; j++)
            ah[i][j] = DP_A[i][j] * h;
    double *y = self->y, *k = self->k;
    memcpy(y, q, sizeof(double) * (size_t)n);
    memcpy(y + n, v, sizeof(double) * (size_t)n);
    if (fresh && accel(self, q, v, tau, self->a0) < 0)
        return -1;
    memcpy(k, v, sizeof(double) * (size_t)n);
    memcpy(k + n, self->a0, sizeof(double) * (size_t)n);
    double *yi = self->yi;
    double worst = 0.0;
    int code = DP_OK;
    for (long s = 0; s < sub; s++) {
        for (int i = 1; i < 7; i++) {
            for (Py_ssize_t c = 0; c < m; c++) {
                double acc = 0.0;
                for (int j = 0; j < i; j++)
                    acc += ah[i][j] * k[j * m + c];
                yi[c] = y[c] + acc;
            }
            double *ki = k + i * m;
            memcpy(ki, yi + n, sizeof(double) * (size_t)n);
            if (accel(self, yi, yi + n, tau, ki + n) < 0)
                return -1;
        }
        double err = 0.0;
        for (Py_ssize_t c = 0; c < m; c++) {
            double e = 0.0;
            for (int j = 0; j < 7; j++)
                e += DP_E[j] * k[j * m + c];
            e = fabs(h * e);
            if (e > err || e != e) /* NaN propagates, as NumPy's max */
                err = e;
        }
        if (err > self->tolerance) {
            code = DP_SPLIT;
            worst = err;
            break;
        }
        if (err > worst || err != err)
            worst = err;
        if (vlim != NULL &&
            !clear_of_limits(y + n, yi + n, k + n, k + 6 * m + n, h, vlim,
                             n) &&
            !grid_clear(self, y + n, yi + n, k, h, s, sub, steps, vgrid)) {
            code = DP_LIMIT;
            break;
        }
        memcpy(y, yi, sizeof(double) * (size_t)m);
        memcpy(k, k + 6 * m, sizeof(double) * (size_t)m); /* FSAL */
    }
    if (code == DP_OK) {
        memcpy(qo, y, sizeof(double) * (size_t)n);
        memcpy(vo, y + n, sizeof(double) * (size_t)n);
    }
    *worst_out = worst;
    return code;
}

/* plant.py's _steps_for: steps per period that bring the estimate err of
 * a step of sub per period to half the tolerance. */
static long
steps_for(DynObject *self, long sub, double err)
{
    if (!(err > 0.0))
        return 1;
    double ratio = err / (0.5 * self->tolerance);
    if (!(ratio < 1e30)) /* inf or NaN: as many as allowed */
        return 1L << 30;
    double c = ceil((double)sub * pow(ratio, 0.2));
    return c > 1.0 ? (long)c : 1;
}

/* period(q, v, tau, T, steps, sub, vlim, vgrid, q_out, v_out) -> int
 *
 * _DormandPrince.__call__: one period of T [s] in equal Dormand-Prince
 * steps, their count searched from sub (the last period's prediction)
 * below steps (the RK4's count). The new count where the period passed
 * (the result in q_out, v_out), its negative where it did not (the
 * velocity saturation could act, or it would take steps steps): the
 * caller's RK4 then runs. vgrid: the limits of grid_clear (None with vlim).
 */
static PyObject *
dyn_period(DynObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    if (nargs != 10) {
        PyErr_SetString(
            PyExc_TypeError,
            "period(q, v, tau, T, steps, sub, vlim, vgrid, q_out, v_out)");
        return NULL;
    }
    if (self->mem == NULL) {
        PyErr_SetString(PyExc_RuntimeError, "Dynamics not initialised");
        return NULL;
    }
    double T = PyFloat_AsDouble(args[3]);
    long steps = PyLong_AsLong(args[4]);
    long last = PyLong_AsLong(args[5]);
    if (PyErr_Occurred())
        return NULL;
    Py_ssize_t n = self->n;
    Views vs = {.held = 0};
    double *q, *v, *tau, *vlim, *vgrid, *qo, *vo;
    if (views_get(&vs, args[0], n, 0, "q", &q) < 0 ||
        views_get(&vs, args[1], n, 0, "v", &v) < 0 ||
        views_get(&vs, args[2], n, 0, "tau", &tau) < 0 ||
        views_get(&vs, args[6], n, 0, "vlim", &vlim) < 0 ||
        views_get(&vs, args[7], n, 0, "vgrid", &vgrid) < 0 ||
        views_get(&vs, args[8], n, 1, "q_out", &qo) < 0 ||
        views_get(&vs, args[9], n, 1, "v_out", &vo) < 0)
        goto fail;
    if (q == NULL || v == NULL || tau == NULL || qo == NULL || vo == NULL) {
        PyErr_SetString(PyExc_TypeError,
                        "period: only vlim and vgrid may be None");
        goto fail;
    }
    if ((vlim == NULL) != (vgrid == NULL)) {
        PyErr_SetString(PyExc_TypeError,
                        "period: vlim and vgrid are None together");
        goto fail;
    }
    long sub = last < steps - 1 ? last : steps - 1, out = -last;
    if (sub < 1)
        sub = 1;
    int fresh = 1;
    while (sub < steps) {
        double err;
        int code =
            dopri_run(self, q, v, tau, T / (double)sub, sub, steps, vlim,
                      vgrid, fresh, qo, vo, &err);
        fresh = 0;
        if (code < 0)
            goto fail;
        if (code == DP_OK) {
            long next = steps_for(self, sub, err);
            out = next < sub ? next : sub;
            break;
        }
        out = -sub;
        if (code == DP_LIMIT)
            break;
        long next = steps_for(self, sub, err);
        sub = next > sub + 1 ? next : sub + 1;
    }
    views_release(&vs);
    return PyLong_FromLong(out);
fail:
    views_release(&vs);
    return NULL;
}

/* rk4(q, v, tau, h, steps, vmax, q_out, v_out) -> None
 *
 * plant.py's _rk4: steps classical RK4 steps of h [s]; a joint at its
 * velocity limit vmax (None: no saturation) at the start of a step keeps
 * its acceleration zeroed at every stage while it pushes outward, and the
 * velocities are clipped to the limits after every step.
 */
static PyObject *
dyn_rk4(DynObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    if (nargs != 8) {
        PyErr_SetString(PyExc_TypeError,
                        "rk4(q, v, tau, h, steps, vmax, q_out, v_out)");
        return NULL;
    }
    if (self->mem == NULL) {
        PyErr_SetString(PyExc_RuntimeError, "Dynamics not initialised");
        return NULL;
    }
    double h = PyFloat_AsDouble(args[3]);
    long steps = PyLong_AsLong(args[4]);
    if (PyErr_Occurred())
        return NULL;
    Py_ssize_t n = self->n;
    Views vs = {.held = 0};
    double *q0, *v0, *tau, *vmax, *qo, *vo;
    if (views_get(&vs, args[0], n, 0, "q", &q0) < 0 ||
        views_get(&vs, args[1], n, 0, "v", &v0) < 0 ||
        views_get(&vs, args[2], n, 0, "tau", &tau) < 0 ||
        views_get(&vs, args[5], n, 0, "vmax", &vmax) < 0 ||
        views_get(&vs, args[6], n, 1, "q_out", &qo) < 0 ||
        views_get(&vs, args[7], n, 1, "v_out", &vo) < 0)
        goto fail;
    if (q0 == NULL || v0 == NULL || tau == NULL || qo == NULL || vo == NULL) {
        PyErr_SetString(PyExc_TypeError, "rk4: only vmax may be None");
        goto fail;
    }
    double *q = self->rk, *v = q + n, *qs = v + n, *vs1 = qs + n,
           *vs2 = vs1 + n, *vs3 = vs2 + n, *vs4 = vs3 + n, *sign = vs4 + n,
           *a1 = sign + n, *a2 = a1 + n, *a3 = a2 + n, *a4 = a3 + n;
    size_t bytes = sizeof(double) * (size_t)n;
    memcpy(q, q0, bytes);
    memcpy(v, v0, bytes);
    double half = 0.5 * h, sixth = h / 6.0;
    /* One stage: the state (q + c dq, v + c dv) into qs, vout; its
     * acceleration into a, zeroed where a pinned joint pushes outward. */
#define STAGE(c, dq, dv, vout, a)                                           \
    do {                                                                    \
        for (Py_ssize_t i = 0; i < n; i++) {                                \
            qs[i] = q[i] + (c) * (dq)[i];                                   \
            (vout)[i] = v[i] + (c) * (dv)[i];                               \
        }                                                                   \
        if (accel(self, qs, (vout), tau, (a)) < 0)                          \
            goto fail;                                                      \
        for (Py_ssize_t i = 0; i < n; i++)                                  \
            if (sign[i] != 0.0 && (a)[i] * sign[i] > 0.0)                   \
                (a)[i] = 0.0;                                               \
    } while (0)
    for (long s = 0; s < steps; s++) {
        for (Py_ssize_t i = 0; i < n; i++)
            sign[i] = (vmax != NULL && fabs(v[i]) >= vmax[i])
                          ? (v[i] > 0.0 ? 1.0 : -1.0)
                          : 0.0;
        STAGE(0.0, v, v, vs1, a1);
        STAGE(half, v, a1, vs2, a2);
        STAGE(half, vs2, a2, vs3, a3);
        STAGE(h, vs3, a3, vs4, a4);
        for (Py_ssize_t i = 0; i < n; i++) {
            q[i] = q[i] + sixth * (v[i] + 2.0 * (vs2[i] + vs3[i]) + vs4[i]);
            v[i] = v[i] + sixth * (a1[i] + 2.0 * (a2[i] + a3[i]) + a4[i]);
        }
        if (vmax != NULL)
            for (Py_ssize_t i = 0; i < n; i++) {
                double x = v[i] < -vmax[i] ? -vmax[i] : v[i];
                v[i] = vmax[i] < x ? vmax[i] : x;
            }
    }
#undef STAGE
    memcpy(qo, q, bytes);
    memcpy(vo, v, bytes);
    views_release(&vs);
    Py_RETURN_NONE;
fail:
    views_release(&vs);
    return NULL;
}

static PyMethodDef dyn_methods[] = {
    {"period", (PyCFunction)(void (*)(void))dyn_period, METH_FASTCALL,
     "period(q, v, tau, T, steps, sub, vlim, vgrid, q_out, v_out) -> int"},
    {"rk4", (PyCFunction)(void (*)(void))dyn_rk4, METH_FASTCALL,
     "rk4(q, v, tau, h, steps, vmax, q_out, v_out) -> None"},
    {NULL},
};

PyTypeObject DynType = {
    PyVarObject_HEAD_INIT(NULL, 0).tp_name = "trajscale._plant.Dynamics",
    .tp_basicsize = sizeof(DynObject),
    .tp_flags = Py_TPFLAGS_DEFAULT | Py_TPFLAGS_HAVE_GC,
    .tp_doc = "Dynamics(aba, model, data, damping, q_buf, v_buf, tau_buf, "
              "tolerance, friction=None, friction_velocity=None): the plant's period integrators, compiled "
              "(trajscale.plant).",
    .tp_methods = dyn_methods,
    .tp_init = (initproc)dyn_init,
    .tp_new = PyType_GenericNew,
    .tp_dealloc = (destructor)dyn_dealloc,
    .tp_traverse = (traverseproc)dyn_traverse,
    .tp_clear = (inquiry)dyn_clear,
};
