/* ---------------------------------------------------------------- Linear
 *
 * integrators.py's _ExactStep.__call__: the exact period of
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

#include "common.h"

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

PyTypeObject LinType = {
    PyVarObject_HEAD_INIT(NULL, 0).tp_name = "trajscale._plant.Linear",
    .tp_basicsize = sizeof(LinObject),
    .tp_flags = Py_TPFLAGS_DEFAULT | Py_TPFLAGS_HAVE_GC,
    .tp_doc = "Linear(hinv, a, g, vmax, maps): the exact period of a "
              "constant-inertia plant, its velocity saturation included, "
              "compiled (trajscale.integrators._ExactStep).",
    .tp_methods = lin_methods,
    .tp_init = (initproc)lin_init,
    .tp_new = PyType_GenericNew,
    .tp_dealloc = (destructor)lin_dealloc,
    .tp_traverse = (traverseproc)lin_traverse,
    .tp_clear = (inquiry)lin_clear,
};
