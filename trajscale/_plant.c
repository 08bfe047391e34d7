/* The plant's integrators over one control period (trajscale/plant.py),
 * compiled.
 *
 * A transcription of the pure-Python reference in trajscale/plant.py, in
 * the same order of operations, built without floating-point contraction
 * (setup.py passes -ffp-contract=off):
 *
 * Dynamics(aba, model, data, damping, q_buf, v_buf, tau_buf, tolerance),
 * the integrators of any robot, calling Pinocchio's forward dynamics back:
 *   period(q, v, tau, T, steps, sub, vlim, vgrid, q_out, v_out) -> int
 *     a whole period of _DormandPrince.__call__ (the search for the step
 *     count, the steps of _DormandPrince._run: stage sums, error estimate,
 *     _clear_of_limits, _grid_clear and its dense output; _steps_for);
 *   rk4(q, v, tau, h, steps, vmax, q_out, v_out) -> None
 *     the fixed-step RK4 of _rk4, its velocity saturation included.
 * pinocchio.aba is called back through the Python C API on three
 * preallocated float64 arrays (q, v, tau - F v) that this module writes in
 * place, so nothing but the call and its result is allocated per stage.
 *
 * Linear(hinv, a, g, vmax, maps), the exact period of a robot of constant
 * inertia (_ExactStep.__call__), its saturated branch included; the maps
 * (matrix exponentials) are computed by the Python and kept here:
 *   period(q, v, tau, T, steps, q_out, v_out) -> bool
 *
 * Arrays are C-contiguous float64 buffers of n numbers (the joints); vlim
 * and vmax may be None (no velocity saturation).
 *
 * And two pieces of the simulation around the plant (trajscale/scaling.py):
 * Recorder(scalars, vectors).row(...), simulate's per-period recording of
 * its series, and frame_positions(...), the forward-kinematics loop of the
 * tool error, the same Pinocchio calls as the Python's.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <string.h>

/* Codes of dopri, as _DormandPrince._run's in plant.py. */
#define DP_OK 0
#define DP_SPLIT 1 /* an error estimate above the tolerance */
#define DP_LIMIT 2 /* the velocity saturation could act */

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

static void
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

/* A C-contiguous buffer of n doubles (writable if asked). */
static int
vec(PyObject *obj, Py_buffer *view, Py_ssize_t n, int writable,
    const char *what)
{
    int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT |
                (writable ? PyBUF_WRITABLE : 0);
    if (PyObject_GetBuffer(obj, view, flags) < 0)
        return -1;
    if (view->itemsize != (Py_ssize_t)sizeof(double) ||
        view->len != n * (Py_ssize_t)sizeof(double) ||
        (view->format != NULL && strcmp(view->format, "d") != 0)) {
        PyErr_Format(PyExc_ValueError,
                     "trajscale._plant: %s must be %zd float64 numbers", what,
                     n);
        PyBuffer_Release(view);
        return -1;
    }
    return 0;
}

static int
dyn_init(DynObject *self, PyObject *args, PyObject *kwds)
{
    PyObject *aba, *model, *data, *damping, *b[3];
    double tol;
    static char *kwlist[] = {"aba",   "model",   "data",      "damping",
                             "q_buf", "v_buf",   "tau_buf",   "tolerance",
                             NULL};
    if (!PyArg_ParseTupleAndKeywords(args, kwds, "OOOOOOOd", kwlist, &aba,
                                     &model, &data, &damping, &b[0], &b[1],
                                     &b[2], &tol))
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
    self->mem = PyMem_Malloc(sizeof(double) * (size_t)(36 * n));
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
    memcpy(self->damping, dv.buf, sizeof(double) * (size_t)n);
    PyBuffer_Release(&dv);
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

/* out = aba(model, data, q, v, tau - F v): n accelerations. */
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

/* plant.py's _clear_of_limits, on the velocities and accelerations at the
 * two ends of a step of h [s]. */
static int
clear_of_limits(const double *v0, const double *v1, const double *a0,
                const double *a1, double h, const double *vlim, Py_ssize_t n)
{
    double half = 0.5 * h;
    for (Py_ssize_t i = 0; i < n; i++) {
        double x0 = fabs(v0[i]), x1 = fabs(v1[i]);
        if ((x0 > x1 ? x0 : x1) + half * fabs(a1[i] - a0[i]) >= vlim[i])
            return 0;
    }
    return 1;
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

/* Buffers of the arguments: inputs (read) then outputs (written). */
typedef struct {
    Py_buffer b[7];
    int held;
} Views;

static void
views_release(Views *vs)
{
    for (int i = 0; i < vs->held; i++)
        PyBuffer_Release(&vs->b[i]);
    vs->held = 0;
}

static int
views_get(Views *vs, PyObject *obj, Py_ssize_t n, int writable,
          const char *what, double **ptr)
{
    if (obj == Py_None) {
        *ptr = NULL;
        return 0;
    }
    if (vec(obj, &vs->b[vs->held], n, writable, what) < 0)
        return -1;
    *ptr = vs->b[vs->held++].buf;
    return 0;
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

/* ---------------------------------------------------------------- Linear
 *
 * plant.py's _ExactStep.__call__: the exact period of
 * H qddot + F qdot + g = tau (H, g constant) by the period's map
 * [q1; v1] = M [q; v; tau - g], the check that no joint can reach its
 * velocity limit within it (_clear_of_limits on the velocities and on the
 * accelerations a0 = H^-1 (tau - g) - H^-1 F v, a1 = Phi a0 at its ends),
 * and where it could, the saturated branch (_held_period, then
 * _saturated: the RK4's grid, each step exact). Sums run left to right
 * from zero, as Python's sum does.
 *
 * Linear(hinv, a, g, vmax, maps): hinv, a n x n (row-major), g n, vmax
 * the velocity limits (None: no saturation), maps(length, held) -> (m,
 * phi) the map of a step of length [s] with the joints of the tuple held
 * (m 2n x 3n, phi n x n; _ExactStep._matrices), which this object keeps;
 *   period(q, v, tau, T, steps, q_out, v_out) -> bool
 * False where the saturated branch leaves the period to the RK4 itself.
 */

#define LIN_CACHE 64 /* maps kept, (length, held joints) -> (m, phi) */

typedef struct {
    double length;
    char *held; /* n flags */
    double *m, *phi;
} LinMap;

typedef struct {
    PyObject_HEAD
    Py_ssize_t n;
    PyObject *maps; /* the callable that computes a map */
    int saturate;   /* vmax given */
    int count, next; /* maps kept; the slot to fill next once full */
    LinMap cache[LIN_CACHE];
    char *flags;   /* cache[i].held, LIN_CACHE x n; then held, pinned */
    double *mem;   /* the maps' numbers, then the arrays below */
    double *hinv, *a, *g, *vmax, *vlim, *s, *a0, *a1, *sign, *q, *v, *v1;
    char *held;
} LinObject;

static void
lin_free(LinObject *self)
{
    PyMem_Free(self->mem);
    PyMem_Free(self->flags);
    self->mem = NULL;
    self->flags = NULL;
    self->count = self->next = 0;
}

static int
lin_clear(LinObject *self)
{
    Py_CLEAR(self->maps);
    return 0;
}

static int
lin_traverse(LinObject *self, visitproc visit, void *arg)
{
    Py_VISIT(self->maps);
    return 0;
}

static void
lin_dealloc(LinObject *self)
{
    PyObject_GC_UnTrack(self);
    lin_free(self);
    lin_clear(self);
    Py_TYPE(self)->tp_free((PyObject *)self);
}

/* Copy a C-contiguous float64 buffer of count numbers into dst. */
static int
copy_in(PyObject *obj, double *dst, Py_ssize_t count, const char *what)
{
    Py_buffer view;
    if (vec(obj, &view, count, 0, what) < 0)
        return -1;
    memcpy(dst, view.buf, sizeof(double) * (size_t)count);
    PyBuffer_Release(&view);
    return 0;
}

static int
lin_init(LinObject *self, PyObject *args, PyObject *kwds)
{
    PyObject *hinv, *a, *g, *vmax, *maps;
    static char *kwlist[] = {"hinv", "a", "g", "vmax", "maps", NULL};
    if (!PyArg_ParseTupleAndKeywords(args, kwds, "OOOOO", kwlist, &hinv, &a,
                                     &g, &vmax, &maps))
        return -1;
    if (!PyCallable_Check(maps)) {
        PyErr_SetString(PyExc_TypeError, "Linear: maps must be callable");
        return -1;
    }
    Py_ssize_t n = PyObject_Length(g);
    if (n < 1) {
        if (!PyErr_Occurred())
            PyErr_SetString(PyExc_ValueError,
                            "trajscale._plant: g must have one number per joint");
        return -1;
    }
    lin_free(self);
    lin_clear(self);
    size_t per_map = (size_t)(7 * n * n);
    self->mem = PyMem_Malloc(sizeof(double) *
                             (LIN_CACHE * per_map + (size_t)(2 * n * n + 14 * n)));
    self->flags = PyMem_Malloc((size_t)((LIN_CACHE + 1) * n));
    if (self->mem == NULL || self->flags == NULL) {
        lin_free(self);
        PyErr_NoMemory();
        return -1;
    }
    self->n = n;
    for (int i = 0; i < LIN_CACHE; i++) {
        self->cache[i].m = self->mem + i * per_map;
        self->cache[i].phi = self->cache[i].m + 6 * n * n;
        self->cache[i].held = self->flags + i * n;
    }
    self->held = self->flags + LIN_CACHE * n;
    double *p = self->mem + LIN_CACHE * per_map;
    self->hinv = p;
    self->a = self->hinv + n * n;
    self->g = self->a + n * n;
    self->vmax = self->g + n;
    self->vlim = self->vmax + n;
    self->s = self->vlim + n; /* 3n */
    self->a0 = self->s + 3 * n;
    self->a1 = self->a0 + n;
    self->sign = self->a1 + n;
    self->q = self->sign + n;
    self->v = self->q + n;
    self->v1 = self->v + n; /* up to 14 n in all */
    if (copy_in(hinv, self->hinv, n * n, "hinv") < 0 ||
        copy_in(a, self->a, n * n, "a") < 0 || copy_in(g, self->g, n, "g") < 0)
        return -1;
    self->saturate = vmax != Py_None;
    if (self->saturate) {
        if (copy_in(vmax, self->vmax, n, "vmax") < 0)
            return -1;
        for (Py_ssize_t i = 0; i < n; i++)
            self->vlim[i] = self->vmax[i] * (1.0 - 1e-9);
    }
    Py_INCREF(maps);
    self->maps = maps;
    return 0;
}

/* sum_j row[j] x[j], left to right from zero. */
static double
dot(const double *row, const double *x, Py_ssize_t count)
{
    double acc = 0.0;
    for (Py_ssize_t j = 0; j < count; j++)
        acc += row[j] * x[j];
    return acc;
}

/* The map of a step of length [s] with the joints flagged in held held:
 * kept, or asked of the maps callable. NULL with an error set. */
static LinMap *
lin_map(LinObject *self, double length, const char *held)
{
    Py_ssize_t n = self->n;
    for (int i = 0; i < self->count; i++) {
        LinMap *e = &self->cache[i];
        if (e->length == length && memcmp(e->held, held, (size_t)n) == 0)
            return e;
    }
    Py_ssize_t count = 0;
    for (Py_ssize_t i = 0; i < n; i++)
        count += held[i] != 0;
    PyObject *joints = PyTuple_New(count), *r = NULL;
    if (joints == NULL)
        return NULL;
    for (Py_ssize_t i = 0, j = 0; i < n; i++)
        if (held[i]) {
            PyObject *index = PyLong_FromSsize_t(i);
            if (index == NULL) {
                Py_DECREF(joints);
                return NULL;
            }
            PyTuple_SET_ITEM(joints, j++, index);
        }
    r = PyObject_CallFunction(self->maps, "dO", length, joints);
    Py_DECREF(joints);
    if (r == NULL)
        return NULL;
    int slot = self->count < LIN_CACHE ? self->count : self->next;
    LinMap *e = &self->cache[slot];
    if (!PyTuple_Check(r) || PyTuple_GET_SIZE(r) != 2) {
        PyErr_SetString(PyExc_TypeError, "Linear: maps must return (m, phi)");
        Py_DECREF(r);
        return NULL;
    }
    if (copy_in(PyTuple_GET_ITEM(r, 0), e->m, 6 * n * n, "m") < 0 ||
        copy_in(PyTuple_GET_ITEM(r, 1), e->phi, n * n, "phi") < 0) {
        Py_DECREF(r);
        e->length = NAN; /* matches nothing */
        return NULL;
    }
    Py_DECREF(r);
    e->length = length;
    memcpy(e->held, held, (size_t)n);
    if (self->count < LIN_CACHE)
        self->count++;
    else
        self->next = (self->next + 1) % LIN_CACHE;
    return e;
}

/* _ExactStep._accel: out = H^-1 f - H^-1 F v. */
static void
lin_accel(LinObject *self, const double *f, const double *v, double *out)
{
    Py_ssize_t n = self->n;
    for (Py_ssize_t r = 0; r < n; r++)
        out[r] = dot(self->hinv + r * n, f, n) - dot(self->a + r * n, v, n);
}

/* [qo; vo] = M s, s = [q; v; f] in self->s (qo, vo may not alias it). */
static void
lin_apply(LinObject *self, const LinMap *e, double *qo, double *vo)
{
    Py_ssize_t n = self->n, w = 3 * n;
    for (Py_ssize_t r = 0; r < n; r++) {
        qo[r] = dot(e->m + r * w, self->s, w);
        vo[r] = dot(e->m + (n + r) * w, self->s, w);
    }
}

/* Joints at their limit: sign[i] = +-1 (0 for the others); how many. */
static Py_ssize_t
lin_pinned(LinObject *self, const double *v)
{
    Py_ssize_t count = 0;
    for (Py_ssize_t i = 0; i < self->n; i++) {
        if (fabs(v[i]) >= self->vmax[i]) {
            self->sign[i] = v[i] > 0.0 ? 1.0 : -1.0;
            count++;
        } else
            self->sign[i] = 0.0;
    }
    return count;
}

/* _held_period: 1 (the period in qo, vo), 0 (not so), -1 (an error). The
 * state is in self->s. */
static int
lin_held_period(LinObject *self, double T, double *qo, double *vo)
{
    Py_ssize_t n = self->n;
    double *v = self->s + n, *f = self->s + 2 * n;
    double *a0 = self->a0, *a1 = self->a1, *sign = self->sign;
    Py_ssize_t pinned = lin_pinned(self, v);
    if (pinned == 0)
        return 0;
    lin_accel(self, f, v, a0);
    for (Py_ssize_t i = 0; i < n; i++) {
        self->held[i] = sign[i] != 0.0 && a0[i] * sign[i] > 0.0;
        if (sign[i] != 0.0 && !self->held[i])
            return 0;
    }
    LinMap *e = lin_map(self, T, self->held);
    if (e == NULL)
        return -1;
    lin_apply(self, e, qo, vo);
    lin_accel(self, f, vo, a1);
    for (Py_ssize_t i = 0; i < n; i++)
        if (sign[i] != 0.0 && a1[i] * sign[i] <= 0.0)
            return 0;
    double half = 0.5 * T;
    for (Py_ssize_t i = 0; i < n; i++) {
        if (self->held[i])
            continue;
        double x0 = fabs(v[i]), x1 = fabs(vo[i]);
        if ((x0 > x1 ? x0 : x1) + half * fabs(a1[i] - a0[i]) >= self->vlim[i])
            return 0;
    }
    return 1;
}

/* _saturated: 1 (the period in qo, vo), 0 (left to the RK4), -1 (an
 * error). The state is in self->s. */
static int
lin_saturated(LinObject *self, double T, long steps, double *qo, double *vo)
{
    Py_ssize_t n = self->n;
    int whole = lin_held_period(self, T, qo, vo);
    if (whole != 0)
        return whole;
    double *s = self->s, *f = s + 2 * n, *a = self->a0, *sign = self->sign;
    double *q = self->q, *v1 = self->v1;
    double h = T / (double)steps;
    size_t bytes = sizeof(double) * (size_t)n;
    for (long step = 0; step < steps; step++) {
        /* s holds [q; v; f] of the step's start. */
        Py_ssize_t pinned = lin_pinned(self, s + n);
        memset(self->held, 0, (size_t)n);
        if (pinned) {
            lin_accel(self, f, s + n, a);
            for (Py_ssize_t i = 0; i < n; i++)
                self->held[i] = sign[i] != 0.0 && a[i] * sign[i] > 0.0;
        }
        LinMap *e = lin_map(self, h, self->held);
        if (e == NULL)
            return -1;
        lin_apply(self, e, q, v1);
        if (pinned) {
            lin_accel(self, f, v1, a);
            for (Py_ssize_t i = 0; i < n; i++)
                if (sign[i] != 0.0 &&
                    (a[i] * sign[i] > 0.0) != (self->held[i] != 0))
                    return 0;
        }
        memcpy(s, q, bytes);
        for (Py_ssize_t i = 0; i < n; i++) {
            double m = self->vmax[i], x = v1[i] < -m ? -m : v1[i];
            s[n + i] = m < x ? m : x;
        }
    }
    memcpy(qo, s, bytes);
    memcpy(vo, s + n, bytes);
    return 1;
}

static PyObject *
lin_period(LinObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    if (nargs != 7) {
        PyErr_SetString(PyExc_TypeError,
                        "period(q, v, tau, T, steps, q_out, v_out)");
        return NULL;
    }
    if (self->mem == NULL) {
        PyErr_SetString(PyExc_RuntimeError, "Linear not initialised");
        return NULL;
    }
    double T = PyFloat_AsDouble(args[3]);
    long steps = PyLong_AsLong(args[4]);
    if (PyErr_Occurred())
        return NULL;
    Py_ssize_t n = self->n;
    Views vs = {.held = 0};
    double *q, *v, *tau, *qo, *vo;
    if (views_get(&vs, args[0], n, 0, "q", &q) < 0 ||
        views_get(&vs, args[1], n, 0, "v", &v) < 0 ||
        views_get(&vs, args[2], n, 0, "tau", &tau) < 0 ||
        views_get(&vs, args[5], n, 1, "q_out", &qo) < 0 ||
        views_get(&vs, args[6], n, 1, "v_out", &vo) < 0)
        goto fail;
    if (q == NULL || v == NULL || tau == NULL || qo == NULL || vo == NULL) {
        PyErr_SetString(PyExc_TypeError, "period: arrays, not None");
        goto fail;
    }
    double *s = self->s, *f = s + 2 * n;
    size_t bytes = sizeof(double) * (size_t)n;
    memcpy(s, q, bytes);
    memcpy(s + n, v, bytes);
    for (Py_ssize_t i = 0; i < n; i++)
        f[i] = tau[i] - self->g[i];
    memset(self->held, 0, (size_t)n);
    LinMap *e = lin_map(self, T, self->held);
    if (e == NULL)
        goto fail;
    lin_apply(self, e, qo, vo);
    int done = 1;
    if (self->saturate) {
        double *a0 = self->a0, *a1 = self->a1;
        lin_accel(self, f, v, a0);
        for (Py_ssize_t r = 0; r < n; r++)
            a1[r] = dot(e->phi + r * n, a0, n);
        if (!clear_of_limits(v, vo, a0, a1, T, self->vlim, n)) {
            done = lin_saturated(self, T, steps, qo, vo);
            if (done < 0)
                goto fail;
        }
    }
    views_release(&vs);
    return PyBool_FromLong(done);
fail:
    views_release(&vs);
    return NULL;
}

static PyMethodDef lin_methods[] = {
    {"period", (PyCFunction)(void (*)(void))lin_period, METH_FASTCALL,
     "period(q, v, tau, T, steps, q_out, v_out) -> bool"},
    {NULL},
};

static PyTypeObject LinType = {
    PyVarObject_HEAD_INIT(NULL, 0).tp_name = "trajscale._plant.Linear",
    .tp_basicsize = sizeof(LinObject),
    .tp_flags = Py_TPFLAGS_DEFAULT | Py_TPFLAGS_HAVE_GC,
    .tp_doc = "Linear(hinv, a, g, vmax, maps): the exact period of a "
              "constant-inertia plant, its velocity saturation included, "
              "compiled (trajscale.plant._ExactStep).",
    .tp_methods = lin_methods,
    .tp_init = (initproc)lin_init,
    .tp_new = PyType_GenericNew,
    .tp_dealloc = (destructor)lin_dealloc,
    .tp_traverse = (traverseproc)lin_traverse,
    .tp_clear = (inquiry)lin_clear,
};

static PyMethodDef dyn_methods[] = {
    {"period", (PyCFunction)(void (*)(void))dyn_period, METH_FASTCALL,
     "period(q, v, tau, T, steps, sub, vlim, q_out, v_out) -> int"},
    {"rk4", (PyCFunction)(void (*)(void))dyn_rk4, METH_FASTCALL,
     "rk4(q, v, tau, h, steps, vmax, q_out, v_out) -> None"},
    {NULL},
};

static PyTypeObject DynType = {
    PyVarObject_HEAD_INIT(NULL, 0).tp_name = "trajscale._plant.Dynamics",
    .tp_basicsize = sizeof(DynObject),
    .tp_flags = Py_TPFLAGS_DEFAULT | Py_TPFLAGS_HAVE_GC,
    .tp_doc = "Dynamics(aba, model, data, damping, q_buf, v_buf, tau_buf, "
              "tolerance): the plant's period integrators, compiled "
              "(trajscale.plant).",
    .tp_methods = dyn_methods,
    .tp_init = (initproc)dyn_init,
    .tp_new = PyType_GenericNew,
    .tp_dealloc = (destructor)dyn_dealloc,
    .tp_traverse = (traverseproc)dyn_traverse,
    .tp_clear = (inquiry)dyn_clear,
};

/* ------------------------------------------------------- frame_positions
 *
 * frame_positions(fk, place, model, data, frames, translations, q_buf, qs,
 *                 out) -> None
 *
 * The loop of scaling.py's _tool_error: for each row q of qs (samples x
 * nq), fk(model, data, q_buf) with q_buf holding q, then for each frame j
 * place(model, data, frames[j]) and out[j, k] = translations[j] (3
 * numbers each: references into data.oMf that the update refreshes).
 * fk and place are pinocchio.forwardKinematics and updateFramePlacement,
 * called as the Python would; out is frames x samples x 3.
 */
static PyObject *
frame_positions(PyObject *module, PyObject *const *args, Py_ssize_t nargs)
{
    if (nargs != 9) {
        PyErr_SetString(PyExc_TypeError,
                        "frame_positions(fk, place, model, data, frames, "
                        "translations, q_buf, qs, out)");
        return NULL;
    }
    PyObject *fk = args[0], *place = args[1], *model = args[2],
             *data = args[3], *frames = args[4], *where = args[5],
             *q_buf = args[6];
    if (!PyTuple_Check(frames) || !PyTuple_Check(where) ||
        PyTuple_GET_SIZE(frames) != PyTuple_GET_SIZE(where)) {
        PyErr_SetString(PyExc_TypeError,
                        "frame_positions: frames and translations must be "
                        "tuples of the same length");
        return NULL;
    }
    Py_ssize_t nf = PyTuple_GET_SIZE(frames);
    Py_buffer qb, qs, out;
    if (PyObject_GetBuffer(q_buf, &qb,
                           PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | PyBUF_WRITABLE) <
        0)
        return NULL;
    Py_ssize_t nq = qb.len / (Py_ssize_t)sizeof(double);
    if (qb.itemsize != (Py_ssize_t)sizeof(double) || nq < 1) {
        PyBuffer_Release(&qb);
        PyErr_SetString(PyExc_ValueError,
                        "frame_positions: q_buf must be float64 numbers");
        return NULL;
    }
    if (PyObject_GetBuffer(args[7], &qs, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) <
        0) {
        PyBuffer_Release(&qb);
        return NULL;
    }
    Py_ssize_t samples = qs.len / (Py_ssize_t)sizeof(double) / nq;
    if (qs.itemsize != (Py_ssize_t)sizeof(double) ||
        qs.len != samples * nq * (Py_ssize_t)sizeof(double) ||
        vec(args[8], &out, 3 * nf * samples, 1, "out") < 0) {
        if (!PyErr_Occurred())
            PyErr_SetString(PyExc_ValueError,
                            "frame_positions: qs must be samples x nq float64 "
                            "numbers");
        PyBuffer_Release(&qb);
        PyBuffer_Release(&qs);
        return NULL;
    }
    Py_buffer *views = PyMem_Calloc((size_t)(nf > 0 ? nf : 1), sizeof(Py_buffer));
    Py_ssize_t held = 0;
    int ok = views != NULL;
    if (!ok)
        PyErr_NoMemory();
    for (Py_ssize_t j = 0; ok && j < nf; j++) {
        if (vec(PyTuple_GET_ITEM(where, j), &views[j], 3, 0,
                "a translation") < 0)
            ok = 0;
        else
            held++;
    }
    double *qrow = qs.buf, *dst = out.buf, *qcur = qb.buf;
    PyObject *fk_args[3] = {model, data, q_buf};
    for (Py_ssize_t k = 0; ok && k < samples; k++) {
        memcpy(qcur, qrow + k * nq, sizeof(double) * (size_t)nq);
        PyObject *r = PyObject_Vectorcall(fk, fk_args, 3, NULL);
        if (r == NULL) {
            ok = 0;
            break;
        }
        Py_DECREF(r);
        for (Py_ssize_t j = 0; j < nf; j++) {
            PyObject *place_args[3] = {model, data, PyTuple_GET_ITEM(frames, j)};
            r = PyObject_Vectorcall(place, place_args, 3, NULL);
            if (r == NULL) {
                ok = 0;
                break;
            }
            Py_DECREF(r);
            memcpy(dst + (j * samples + k) * 3, views[j].buf, 3 * sizeof(double));
        }
    }
    for (Py_ssize_t j = 0; j < held; j++)
        PyBuffer_Release(&views[j]);
    PyMem_Free(views);
    PyBuffer_Release(&qb);
    PyBuffer_Release(&qs);
    PyBuffer_Release(&out);
    if (!ok)
        return NULL;
    Py_RETURN_NONE;
}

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

static PyTypeObject RecType = {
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

static PyMethodDef plant_functions[] = {
    {"frame_positions", (PyCFunction)(void (*)(void))frame_positions,
     METH_FASTCALL,
     "frame_positions(fk, place, model, data, frames, translations, q_buf, "
     "qs, out) -> None"},
    {NULL},
};

static struct PyModuleDef plant_module = {
    PyModuleDef_HEAD_INIT, "trajscale._plant",
    "The plant's period integrators and the simulation's recording, "
    "compiled (see trajscale.plant, trajscale.scaling).",
    -1,
    plant_functions,
};

PyMODINIT_FUNC
PyInit__plant(void)
{
    dp_tables();
    if (PyType_Ready(&DynType) < 0 || PyType_Ready(&LinType) < 0 ||
        PyType_Ready(&RecType) < 0)
        return NULL;
    for (int i = 0; i < 17; i++)
        if ((rec_names[i] = PyUnicode_InternFromString(rec_spelling[i])) ==
            NULL)
            return NULL;
    PyObject *m = PyModule_Create(&plant_module);
    if (m == NULL)
        return NULL;
    Py_INCREF(&DynType);
    if (PyModule_AddObject(m, "Dynamics", (PyObject *)&DynType) < 0) {
        Py_DECREF(&DynType);
        Py_DECREF(m);
        return NULL;
    }
    Py_INCREF(&LinType);
    if (PyModule_AddObject(m, "Linear", (PyObject *)&LinType) < 0) {
        Py_DECREF(&LinType);
        Py_DECREF(m);
        return NULL;
    }
    Py_INCREF(&RecType);
    if (PyModule_AddObject(m, "Recorder", (PyObject *)&RecType) < 0) {
        Py_DECREF(&RecType);
        Py_DECREF(m);
        return NULL;
    }
    if (PyModule_AddIntConstant(m, "OK", DP_OK) < 0 ||
        PyModule_AddIntConstant(m, "SPLIT", DP_SPLIT) < 0 ||
        PyModule_AddIntConstant(m, "LIMIT", DP_LIMIT) < 0) {
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
