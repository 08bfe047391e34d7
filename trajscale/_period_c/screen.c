/* The measurement screen, compiled: trajscale.screen.PyMeasurementScreen.
 *
 * ScreenCore holds the state as C arrays; the Python class
 * trajscale.screen.MeasurementScreen derives from it, computes the
 * constants from the robot and calls _setup(). Every method here follows
 * the reference's, line for line (see its docstrings for the why).
 */
#include "kernels.h"


static void
screen_free_arrays(Screen *s)
{
    PyMem_Free(s->block);
    s->block = NULL;
}

static int
screen_traverse(Screen *s, visitproc visit, void *arg)
{
    Py_VISIT(s->q);
    Py_VISIT(s->q_dot);
    return 0;
}

static int
screen_clear(Screen *s)
{
    Py_CLEAR(s->q);
    Py_CLEAR(s->q_dot);
    return 0;
}

static void
screen_dealloc(Screen *s)
{
    PyObject_GC_UnTrack(s);
    screen_clear(s);
    screen_free_arrays(s);
    Py_TYPE(s)->tp_free((PyObject *)s);
}

static PyObject *
screen_new(PyTypeObject *type, PyObject *args, PyObject *kw)
{
    Screen *s = (Screen *)type->tp_alloc(type, 0);
    if (s == NULL)
        return NULL;
    s->q = Py_None;
    Py_INCREF(Py_None);
    s->q_dot = Py_None;
    Py_INCREF(Py_None);
    return (PyObject *)s;
}

/* _setup(period, base, vmax, v_plausible, q_low, q_high, floor_q, floor_v,
 *        confirm, kappa, warmup, window, clip): the constants and the
 * initial state (the reference's __init__). */
static PyObject *
screen_setup(Screen *s, PyObject *args, PyObject *kwds)
{
    static char *kwlist[] = {"period", "base", "vmax", "v_plausible", "q_low", "q_high",
                             "floor_q", "floor_v", "confirm", "kappa", "warmup", "window",
                             "clip", NULL};
    PyObject *base, *vmax, *vpl, *qlo, *qhi, *fq, *fv;
    double period, kappa, clip;
    long long confirm, warmup, window;
    if (!PyArg_ParseTupleAndKeywords(args, kwds, "dOOOOOOOLdLLd:_setup", kwlist, &period,
                                     &base, &vmax, &vpl, &qlo, &qhi, &fq, &fv, &confirm,
                                     &kappa, &warmup, &window, &clip))
        return NULL;
    PyObject *seq = PySequence_Fast(base, "base: a sequence");
    if (seq == NULL)
        return NULL;
    Py_ssize_t n = PySequence_Fast_GET_SIZE(seq);
    Py_DECREF(seq);
    if (n <= 0) {
        PyErr_SetString(PyExc_ValueError, "the screen needs at least one joint");
        return NULL;
    }
    screen_free_arrays(s);
    s->block = PyMem_Calloc((size_t)(22 * n), sizeof(double));
    if (s->block == NULL)
        return PyErr_NoMemory();
    double *p = s->block;
    double **slots[] = {&s->base, &s->vmax, &s->vplaus, &s->qlo, &s->qhi,
                        &s->nq.mean, &s->nq.floor, &s->nv.mean, &s->nv.floor,
                        &s->offset, &s->raw_q, &s->raw_v, &s->cand, &s->ql,
                        &s->vl, &s->work};
    for (size_t i = 0; i < sizeof(slots) / sizeof(slots[0]); i++) {
        *slots[i] = p;
        p += n;
    }
    /* work, the last slot, takes 6 n: the block holds 15 n + 6 n (+ n spare). */
    s->n = n;
    PyObject *src[] = {base, vmax, vpl, qlo, qhi, fq, fv};
    double *dst[] = {s->base, s->vmax, s->vplaus, s->qlo, s->qhi, s->nq.floor,
                     s->nv.floor};
    const char *names[] = {"base", "vmax", "v_plausible", "q_low", "q_high",
                           "floor_q", "floor_v"};
    for (int i = 0; i < 7; i++)
        if (vec_need(src[i], dst[i], n, names[i]) < 0)
            return NULL;
    s->period = period;
    s->kappa = kappa;
    s->confirm = confirm;
    s->warmup = warmup;
    s->nq.window = s->nv.window = window;
    s->nq.clip = s->nv.clip = clip;
    s->nq.count = s->nv.count = 0;
    s->offset_set = 0;
    Py_INCREF(Py_None);
    Py_XSETREF(s->q, Py_None);
    Py_INCREF(Py_None);
    Py_XSETREF(s->q_dot, Py_None);
    s->position_run = s->velocity_run = 0;
    s->run_jumped = 0;
    s->k0 = 0;
    s->have_raw = s->have_cand = s->rebase = s->have_last = 0;
    s->wait = 0;
    s->cand_n = 0;
    Py_RETURN_NONE;
}

static int
ready(Screen *s)
{
    if (s->block == NULL) {
        PyErr_SetString(PyExc_RuntimeError, "ScreenCore: _setup() not called");
        return 0;
    }
    return 1;
}

/* The reference's _tolerance(dt), into tol. */
static void
tolerance(Screen *s, double dt, double *tol)
{
    double gap = dt - s->period;
    for (Py_ssize_t i = 0; i < s->n; i++)
        tol[i] = py_max(s->base[i], s->kappa * s->nq.mean[i]) +
                 (gap > 0.0 ? s->vmax[i] * gap : 0.0);
}

/* A reading as n doubles, checked against [lo, hi]: 1 usable, 0 not. */
static int
parse(PyObject *obj, double *out, Py_ssize_t n, const double *lo,
      const double *hi, int symmetric)
{
    int ok = vec_read(obj, out, n);
    if (ok != 1)
        return ok;
    for (Py_ssize_t i = 0; i < n; i++) {
        double x = out[i];
        if (symmetric ? !(-hi[i] <= x && x <= hi[i]) : !(lo[i] <= x && x <= hi[i]))
            return 0;
    }
    return 1;
}

/* The reference's _candidate(nu, tol): 1 and the step in out once found. */
static int
candidate(Screen *s, const double *nu, const double *tol, double *out)
{
    Py_ssize_t n = s->n;
    int same = s->have_cand;
    if (same) {
        double cn = (double)s->cand_n;
        for (Py_ssize_t i = 0; i < n; i++)
            if (!(fabs(nu[i] - s->cand[i] / cn) <= tol[i])) {
                same = 0;
                break;
            }
    }
    if (same) {
        for (Py_ssize_t i = 0; i < n; i++)
            s->cand[i] = s->cand[i] + nu[i];
        s->cand_n += 1;
    }
    else {
        memcpy(s->cand, nu, (size_t)n * sizeof(double));
        s->cand_n = 1;
        s->have_cand = 1;
    }
    if (s->cand_n < s->confirm)
        return 0;
    s->have_cand = 0;
    int any = 0;
    double cn = (double)s->cand_n;
    for (Py_ssize_t i = 0; i < n; i++) {
        double c = s->cand[i] / cn;
        out[i] = fabs(c) > tol[i] ? c : 0.0;
        if (out[i] != 0.0)
            any = 1;
    }
    return any;
}

/* The reference's _noise(ql, vl, k). */
static void
noise(Screen *s, const double *ql, const double *vl, long long k)
{
    Py_ssize_t n = s->n;
    double *d = s->work + 5 * n;
    if (s->have_raw && s->raw_k == k - 1) {
        double h = 0.5 * s->period;
        for (Py_ssize_t i = 0; i < n; i++)
            d[i] = ql[i] - s->raw_q[i] - h * (vl[i] + s->raw_v[i]);
        noise_update(&s->nq, d, n);
        if (!(k & 7)) {
            for (Py_ssize_t i = 0; i < n; i++)
                d[i] = vl[i] - s->raw_v[i];
            noise_update(&s->nv, d, n);
        }
    }
    memcpy(s->raw_q, ql, (size_t)n * sizeof(double));
    memcpy(s->raw_v, vl, (size_t)n * sizeof(double));
    s->raw_k = k;
    s->have_raw = 1;
}

/* The reference's screen(): bad, jump and step into the flags given. */
int
screen_run(Screen *s, PyObject *q_obj, PyObject *v_obj, long long k, int *bad_out,
           int *jump_out, int *step_out)
{
    if (!ready(s))
        return -1;
    Py_ssize_t n = s->n;
    size_t nb = (size_t)n * sizeof(double);
    /* Scratch: readings qr, vr; pred; qc (then q_use); tol/nu; v_use. */
    double *qr = s->work, *vr = s->work + n, *pred = s->work + 2 * n;
    double *use = s->work + 3 * n, *tol = s->work + 4 * n;
    double stackbuf[64];
    double *vuse = n <= 16 ? stackbuf : NULL, *nu = n <= 16 ? stackbuf + 16 : NULL;
    double *found = n <= 16 ? stackbuf + 32 : NULL, *qc = n <= 16 ? stackbuf + 48 : NULL;
    double *heap = NULL;
    if (vuse == NULL) {
        heap = PyMem_Malloc(4 * nb);
        if (heap == NULL) {
            PyErr_NoMemory();
            return -1;
        }
        vuse = heap;
        nu = heap + n;
        found = heap + 2 * n;
        qc = heap + 3 * n;
    }
    int rc = -1;
    int qok = parse(q_obj, qr, n, s->qlo, s->qhi, 0);
    if (qok < 0)
        goto done;
    int vok = parse(v_obj, vr, n, NULL, s->vplaus, 1);
    if (vok < 0)
        goto done;
    int bad = !qok || !vok;
    double T = s->period;
    int have_last = s->have_last;
    double dt = (double)(k - s->k0) * T;
    int have_pred = have_last;
    if (have_last) {
        if (vok) {
            double h = 0.5 * dt;
            for (Py_ssize_t i = 0; i < n; i++)
                pred[i] = s->ql[i] + h * (s->vl[i] + vr[i]);
        }
        else
            for (Py_ssize_t i = 0; i < n; i++)
                pred[i] = s->ql[i] + dt * s->vl[i];
    }
    int jump = 0, step = 0, have_use = 0;
    if (qok) {
        if (s->offset_set)
            for (Py_ssize_t i = 0; i < n; i++)
                qc[i] = qr[i] - s->offset[i];
        else
            memcpy(qc, qr, nb);
        if (!have_pred || s->rebase || s->nq.count < s->warmup) {
            memcpy(use, qc, nb);
            have_use = 1;
            s->rebase = 0;
            s->wait = 0;
        }
        else {
            tolerance(s, dt, tol);
            int within = 1;
            for (Py_ssize_t i = 0; i < n; i++) {
                double e = qc[i] - pred[i];
                if (!(-tol[i] <= e && e <= tol[i])) {
                    within = 0;
                    break;
                }
            }
            if (within) {
                s->have_cand = 0;
                if (s->wait)
                    s->wait -= 1;
                else {
                    memcpy(use, qc, nb);
                    have_use = 1;
                }
            }
            else {
                jump = 1;
                s->wait = s->confirm;
                for (Py_ssize_t i = 0; i < n; i++)
                    nu[i] = qc[i] - pred[i];
                if (candidate(s, nu, tol, found)) {
                    for (Py_ssize_t i = 0; i < n; i++)
                        s->offset[i] = s->offset[i] + found[i];
                    s->offset_set = 1;
                    for (Py_ssize_t i = 0; i < n; i++)
                        use[i] = qc[i] - found[i];
                    have_use = 1;
                    step = 1;
                }
            }
        }
    }
    if (jump)
        s->run_jumped = 1;
    if (have_use) {
        s->position_run = 0;
        s->run_jumped = 0;
        if (vok)
            noise(s, qr, vr, k);
    }
    else {
        s->position_run += 1;
        if (have_pred) {
            memcpy(use, pred, nb);
            have_use = 1;
        }
    }
    if (vok) {
        s->velocity_run = 0;
        memcpy(vuse, vr, nb);
    }
    else {
        s->velocity_run += 1;
        if (!have_last)
            memset(vuse, 0, nb);
        else if (qok && !jump && dt > 0.0 && have_use) {
            for (Py_ssize_t i = 0; i < n; i++) {
                double b = s->vl[i];
                double v = b + 0.2 * ((use[i] - s->ql[i]) / dt - b);
                double m = s->vmax[i];
                vuse[i] = py_min(py_max(v, -m), m);
            }
        }
        else
            memcpy(vuse, s->vl, nb);
    }
    if (have_use) {
        PyObject *qa = vec_new(use, n);
        if (qa == NULL)
            goto done;
        PyObject *va = vec_new(vuse, n);
        if (va == NULL) {
            Py_DECREF(qa);
            goto done;
        }
        memcpy(s->ql, use, nb);
        memcpy(s->vl, vuse, nb);
        s->have_last = 1;
        s->k0 = k;
        Py_XSETREF(s->q, qa);
        Py_XSETREF(s->q_dot, va);
    }
    *bad_out = bad;
    *jump_out = jump;
    *step_out = step;
    rc = 0;
done:
    PyMem_Free(heap);
    return rc;
}

/* screen(q, q_dot, k) -> (bad, jump, step). */
static PyObject *
screen_screen(Screen *s, PyObject *const *args, Py_ssize_t nargs)
{
    if (nargs != 3) {
        PyErr_SetString(PyExc_TypeError, "screen() takes 3 arguments (q, q_dot, k)");
        return NULL;
    }
    long long k = PyLong_AsLongLong(args[2]);
    if (k == -1 && PyErr_Occurred())
        return NULL;
    int bad, jump, step;
    if (screen_run(s, args[0], args[1], k, &bad, &jump, &step) < 0)
        return NULL;
    return PyTuple_Pack(3, bad ? Py_True : Py_False, jump ? Py_True : Py_False,
                        step ? Py_True : Py_False);
}

static PyObject *
screen_rebase(Screen *s, PyObject *unused)
{
    if (!ready(s))
        return NULL;
    s->rebase = 1;
    s->have_cand = 0;
    if (s->have_last) {
        PyObject *z = vec_zeros(s->n);
        if (z == NULL)
            return NULL;
        memset(s->vl, 0, (size_t)s->n * sizeof(double));
        Py_XSETREF(s->q_dot, z);
    }
    Py_RETURN_NONE;
}

static PyObject *
screen_reset_offset(Screen *s, PyObject *unused)
{
    if (!ready(s))
        return NULL;
    memset(s->offset, 0, (size_t)s->n * sizeof(double));
    s->offset_set = 0;
    return screen_rebase(s, NULL);
}

static PyObject *
screen_clear_runs(Screen *s, PyObject *unused)
{
    s->position_run = s->velocity_run = 0;
    Py_RETURN_NONE;
}

static PyObject *
screen_tolerance(Screen *s, PyObject *arg)
{
    if (!ready(s))
        return NULL;
    double dt = PyFloat_AsDouble(arg);
    if (dt == -1.0 && PyErr_Occurred())
        return NULL;
    double *tol = s->work + 4 * s->n;
    tolerance(s, dt, tol);
    return list_new(tol, s->n);
}

static PyObject *
get_offset(Screen *s, void *c)
{
    if (!ready(s))
        return NULL;
    return list_new(s->offset, s->n);
}

static PyObject *
get_noise(Screen *s, void *c)
{
    if (!ready(s))
        return NULL;
    Noise *z = c == NULL ? &s->nq : &s->nv;
    PyObject *mean = list_new(z->mean, s->n);
    if (mean == NULL)
        return NULL;
    return Py_BuildValue("(NL)", mean, z->count);
}

static PyObject *
get_flag(Screen *s, void *c)
{
    int v = c == NULL ? s->offset_set : s->run_jumped;
    return PyBool_FromLong(v);
}

static PyObject *
get_period(Screen *s, void *c)
{
    return PyFloat_FromDouble(s->period);
}

static PyGetSetDef screen_getset[] = {
    {"offset", (getter)get_offset, NULL,
     "Sensor offset per joint, subtracted from the position readings [m or rad].",
     NULL},
    {"_noise_q", (getter)get_noise, NULL, "(mean, count) of the position noise.",
     NULL},
    {"_noise_v", (getter)get_noise, NULL, "(mean, count) of the velocity noise.",
     (void *)1},
    {"offset_set", (getter)get_flag, NULL, "Whether any offset is not zero.", NULL},
    {"run_jumped", (getter)get_flag, NULL,
     "Whether the readings of the position run jumped.", (void *)1},
    {"period", (getter)get_period, NULL, "Control period [s].", NULL},
    {NULL},
};

static PyMemberDef screen_members[] = {
    {"q", T_OBJECT, offsetof(Screen, q), READONLY,
     "Joint positions of the last period, as used (None before any)."},
    {"q_dot", T_OBJECT, offsetof(Screen, q_dot), READONLY,
     "Joint velocities of the last period, as used."},
    {"position_run", T_LONGLONG, offsetof(Screen, position_run), 0,
     "Consecutive periods without a usable position reading."},
    {"velocity_run", T_LONGLONG, offsetof(Screen, velocity_run), 0,
     "Consecutive periods without a usable velocity reading."},
    {"n", T_PYSSIZET, offsetof(Screen, n), READONLY, "Number of joints."},
    {"confirm", T_LONGLONG, offsetof(Screen, confirm), READONLY,
     "Periods a jump must hold to be a sensor step."},
    {"kappa", T_DOUBLE, offsetof(Screen, kappa), READONLY,
     "Tolerance in units of the noise scale."},
    {"warmup", T_LONGLONG, offsetof(Screen, warmup), READONLY,
     "Noise samples before the jump test starts."},
    {NULL},
};

static PyMethodDef screen_methods[] = {
    {"_setup", (PyCFunction)(void (*)(void))screen_setup, METH_VARARGS | METH_KEYWORDS,
     "The constants."},
    {"screen", (PyCFunction)(void (*)(void))screen_screen, METH_FASTCALL,
     "screen(q, q_dot, k) -> (bad, jump, step)."},
    {"rebase", (PyCFunction)screen_rebase, METH_NOARGS,
     "Take the next position reading as it is (no jump test)."},
    {"reset_offset", (PyCFunction)screen_reset_offset, METH_NOARGS,
     "Forget the sensor offset."},
    {"clear_runs", (PyCFunction)screen_clear_runs, METH_NOARGS,
     "Restart the counts of periods without usable readings."},
    {"tolerance", (PyCFunction)screen_tolerance, METH_O,
     "tolerance(dt) -> jump tolerance per joint [m or rad] after dt [s]."},
    {NULL},
};

PyTypeObject ScreenType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "trajscale._period.ScreenCore",
    .tp_basicsize = sizeof(Screen),
    .tp_flags = Py_TPFLAGS_DEFAULT | Py_TPFLAGS_BASETYPE | Py_TPFLAGS_HAVE_GC,
    .tp_doc = "The measurement screen's state and step (see trajscale.screen).",
    .tp_new = screen_new,
    .tp_dealloc = (destructor)screen_dealloc,
    .tp_traverse = (traverseproc)screen_traverse,
    .tp_clear = (inquiry)screen_clear,
    .tp_methods = screen_methods,
    .tp_members = screen_members,
    .tp_getset = screen_getset,
};
