/* The online period's common case, compiled: OnlineScaler._update and
 * FollowPeriod._py_follow (trajscale/follow.py, the reference) with
 * Leg.step, for a tracking period whose readings pass the screen, in second
 * order (the paper's filter) or third (the jerk filter, its step called as
 * Leg.step does).
 *
 * FollowCore(setup) takes one trajscale.follow.FollowSetup: its fields are
 * read by name once, there (the parts of the period, its constants, the
 * status bits; documented beside the dataclass). run(q, q_dot, k, t_origin,
 * x_end, finished), with the main leg's state of this period, screens the
 * readings; where they are not clean (bad, jumped, a sensor step, a run of
 * unusable ones) or a joint trips its position limit, it returns the
 * screen's (bad, jump, step) and the period goes on in Python from there, as
 * if it had screened them itself. Otherwise it runs the period as _py_follow
 * does, in its order, with the same kernels (the estimator, the filter's
 * step, the torque, the residual, FINISHED's test), and returns the Command.
 * In the third order the leg's lead governor (legs.lead_cap) gives the step
 * its v_cap. The caller checks the rest of the common case first (tracking
 * the main leg, no start check pending, no observer, no clock event: see
 * OnlineScaler._update).
 *
 * It sets no Python attribute: the screen, estimator, residual, loop and
 * stage are this module's cores, their state updated as their own methods
 * do; the filter is stepped and read through its API (step, x, x_dot, u,
 * status_code; in the third order a_mean and bounds); what else the period
 * changes comes back in the Command (the bounds kept, FINISHED's latch, the
 * jerk) for the caller to keep (FollowPeriod._apply_follow), which also makes
 * the paper filter's exact stop at x_end (it sees the filter past it).
 *
 * With the setup's loop and stage it runs the loop's estimates (loop.c) as
 * _py_follow does: the state estimate on the screened readings before the
 * terms, the disturbance estimate after them (counted in the bounds, fed
 * forward), the torque-rate stage on the saturated torque, and the
 * prediction for the next period.
 */
#include "kernels.h"

#define FOLLOW_OBJECTS 9

typedef struct {
    PyObject_HEAD
    /* FOLLOW_OBJECTS references, in this order (traverse, clear). */
    PyObject *screen, *estimator, *residual, *filter, *time_law, *command, *jerk_limits;
    PyObject *loop, *stage; /* LoopCore, StageCore, or NULL */
    double period, duration, x_final, lead, lead_time;
    int has_lead; /* 0: lead None, no governor */
    Py_ssize_t n;
    double *low, *high, *start_tol, *v_floor;
    long f_offset, f_saturated, f_infeasible, f_mismatch, f_finished, f_rate, infeasible;
} Follow;

static PyObject *s_vel_max, *s_x, *s_x_dot, *s_u, *s_status_code, *s_step, *s_r,
    *s_evaluate, *s_bounds3, *s_a_mean, *k_v_cap;

static int
follow_traverse(Follow *f, visitproc visit, void *arg)
{
    PyObject **o = &f->screen;
    for (int i = 0; i < FOLLOW_OBJECTS; i++)
        Py_VISIT(o[i]);
    return 0;
}

static int
follow_clear(Follow *f)
{
    PyObject **o = &f->screen;
    for (int i = 0; i < FOLLOW_OBJECTS; i++)
        Py_CLEAR(o[i]);
    return 0;
}

static void
follow_dealloc(Follow *f)
{
    PyObject_GC_UnTrack(f);
    follow_clear(f);
    PyMem_Free(f->low);
    Py_TYPE(f)->tp_free((PyObject *)f);
}

/* The setup's field `name` (a new reference), or NULL with the error. */
static PyObject *
field(PyObject *setup, const char *name)
{
    PyObject *v = PyObject_GetAttrString(setup, name);
    if (v == NULL && PyErr_ExceptionMatches(PyExc_AttributeError)) {
        PyErr_Clear();
        PyErr_Format(PyExc_TypeError,
                     "FollowCore(setup): the setup has no field '%s' (give a "
                     "trajscale.follow.FollowSetup)", name);
    }
    return v;
}

static int
field_double(PyObject *setup, const char *name, double *out)
{
    PyObject *v = field(setup, name);
    if (v == NULL)
        return -1;
    *out = PyFloat_AsDouble(v);
    Py_DECREF(v);
    return (*out == -1.0 && PyErr_Occurred()) ? -1 : 0;
}

static int
field_long(PyObject *setup, const char *name, long *out)
{
    PyObject *v = field(setup, name);
    if (v == NULL)
        return -1;
    *out = PyLong_AsLong(v);
    Py_DECREF(v);
    return (*out == -1 && PyErr_Occurred()) ? -1 : 0;
}

static int
field_vec(PyObject *setup, const char *name, double *out, Py_ssize_t n)
{
    PyObject *v = field(setup, name);
    if (v == NULL)
        return -1;
    int r = vec_need(v, out, n, name);
    Py_DECREF(v);
    return r;
}

/* The setup's field `name`: an instance of `type` (or None where `none`
 * is allowed: *out NULL), set up for n joints (n < 0: any, *n_out set). */
static int
field_core(PyObject *setup, const char *name, PyTypeObject *type, int none,
           PyObject **out)
{
    PyObject *v = field(setup, name);
    if (v == NULL)
        return -1;
    if (none && v == Py_None) {
        Py_DECREF(v);
        *out = NULL;
        return 0;
    }
    if (!PyObject_TypeCheck(v, type)) {
        PyErr_Format(PyExc_TypeError, "FollowSetup.%s: expected a compiled %s%s, got %R",
                     name, type->tp_name, none ? " or None" : "", Py_TYPE(v));
        Py_DECREF(v);
        return -1;
    }
    *out = v;
    return 0;
}

/* FollowCore(setup): the setup's fields, read once (see FollowSetup). */
static int
follow_init(Follow *f, PyObject *args, PyObject *kwds)
{
    PyObject *setup;
    static char *kwlist[] = {"setup", NULL};
    if (!PyArg_ParseTupleAndKeywords(args, kwds, "O:FollowCore", kwlist, &setup))
        return -1;
    PyObject *o[FOLLOW_OBJECTS] = {NULL};
    double *vecs = NULL;
    if (field_core(setup, "screen", &ScreenType, 0, &o[0]) < 0 ||
        field_core(setup, "estimator", &EstimatorType, 0, &o[1]) < 0 ||
        field_core(setup, "residual", &ResidualType, 0, &o[2]) < 0 ||
        (o[3] = field(setup, "filter")) == NULL ||
        (o[4] = field(setup, "time_law")) == NULL ||
        (o[5] = field(setup, "command")) == NULL ||
        (o[6] = field(setup, "jerk_limits")) == NULL ||
        field_core(setup, "loop", &LoopType, 1, &o[7]) < 0 ||
        field_core(setup, "stage", &StageType, 1, &o[8]) < 0)
        goto fail;
    if (o[6] == Py_None)
        Py_CLEAR(o[6]);
    Py_ssize_t n = ((Screen *)o[0])->n;
    if (n <= 0 || ((Estimator *)o[1])->n != n || ((Residual *)o[2])->n != n ||
        (o[7] != NULL && (((Loop *)o[7])->block == NULL || ((Loop *)o[7])->n != n)) ||
        (o[8] != NULL && (((Stage *)o[8])->block == NULL || ((Stage *)o[8])->n != n))) {
        PyErr_SetString(PyExc_ValueError,
                        "FollowSetup: the screen, estimator, residual, loop and stage "
                        "set up, and of one robot");
        goto fail;
    }
    if (!PyCallable_Check(o[5])) {
        PyErr_SetString(PyExc_TypeError, "FollowSetup.command: expected a callable");
        goto fail;
    }
    double period, duration, x_final, lead_time, lead = NAN;
    long bits[7];
    const char *bit_names[7] = {"sensor_offset_flag", "saturated_flag", "infeasible_flag",
                                "mismatch_flag",      "finished_flag",  "rate_limited_flag",
                                "infeasible_status"};
    if (field_double(setup, "period", &period) < 0 ||
        field_double(setup, "duration", &duration) < 0 ||
        field_double(setup, "x_final", &x_final) < 0 ||
        field_double(setup, "lead_time", &lead_time) < 0)
        goto fail;
    PyObject *lo = field(setup, "lead");
    if (lo == NULL)
        goto fail;
    int has_lead = lo != Py_None;
    if (has_lead)
        lead = PyFloat_AsDouble(lo);
    Py_DECREF(lo);
    if (has_lead && lead == -1.0 && PyErr_Occurred())
        goto fail;
    for (int i = 0; i < 7; i++)
        if (field_long(setup, bit_names[i], &bits[i]) < 0)
            goto fail;
    vecs = PyMem_Calloc(4 * (size_t)n, sizeof(double));
    if (vecs == NULL) {
        PyErr_NoMemory();
        goto fail;
    }
    if (field_vec(setup, "position_low", vecs, n) < 0 ||
        field_vec(setup, "position_high", vecs + n, n) < 0 ||
        field_vec(setup, "start_tolerance", vecs + 2 * n, n) < 0 ||
        field_vec(setup, "v_floor", vecs + 3 * n, n) < 0)
        goto fail;
    /* All read: the core takes them. */
    PyObject **slots = &f->screen;
    for (int i = 0; i < FOLLOW_OBJECTS; i++)
        Py_XSETREF(slots[i], o[i]);
    PyMem_Free(f->low);
    f->low = vecs;
    f->high = vecs + n;
    f->start_tol = vecs + 2 * n;
    f->v_floor = vecs + 3 * n;
    f->n = n;
    f->period = period;
    f->duration = duration;
    f->x_final = x_final;
    f->lead = lead;
    f->lead_time = lead_time;
    f->has_lead = has_lead;
    f->f_offset = bits[0];
    f->f_saturated = bits[1];
    f->f_infeasible = bits[2];
    f->f_mismatch = bits[3];
    f->f_finished = bits[4];
    f->f_rate = bits[5];
    f->infeasible = bits[6];
    return 0;
fail:
    for (int i = 0; i < FOLLOW_OBJECTS; i++)
        Py_XDECREF(o[i]);
    PyMem_Free(vecs);
    return -1;
}

static int
get_double(PyObject *obj, PyObject *name, double *out)
{
    PyObject *v = PyObject_GetAttr(obj, name);
    if (v == NULL)
        return -1;
    *out = PyFloat_AsDouble(v);
    Py_DECREF(v);
    return (*out == -1.0 && PyErr_Occurred()) ? -1 : 0;
}

/* The leg's time_law.r(t) as a double (looked up as Leg.reference does). */
static int
law_at(PyObject *law, double t, double *out)
{
    PyObject *to = PyFloat_FromDouble(t);
    if (to == NULL)
        return -1;
    PyObject *args[2] = {law, to};
    PyObject *r = PyObject_VectorcallMethod(s_r, args, 2, NULL);
    Py_DECREF(to);
    if (r == NULL)
        return -1;
    *out = PyFloat_AsDouble(r);
    Py_DECREF(r);
    return (*out == -1.0 && PyErr_Occurred()) ? -1 : 0;
}

/* OnlineScaler._finished after the step: the leg done, the arm at rest
 * there; `stopped`: the paper filter's exact stop at x_end is due (the
 * caller makes it), so the filter is read as it will be, at (x_end, 0). */
static int
finished(Follow *f, Screen *s, Estimator *e, double t_k, double t_origin, int stopped,
         double x_end, int *out)
{
    double x, xd, u;
    *out = 0;
    if (get_double(f->filter, s_x_dot, &xd) < 0 || get_double(f->filter, s_u, &u) < 0 ||
        get_double(f->filter, s_x, &x) < 0)
        return -1;
    if (stopped) {
        x = x_end;
        xd = 0.0;
    }
    if (!(xd == 0.0 && u == 0.0 && t_k - t_origin >= f->duration && x >= f->x_final))
        return 0;
    const double *g = e->c_work; /* Gamma(x) of the period's terms */
    for (Py_ssize_t i = 0; i < f->n; i++)
        if (!(fabs(g[i] - s->ql[i]) <= f->start_tol[i]))
            return 0;
    for (Py_ssize_t i = 0; i < f->n; i++)
        if (!(fabs(s->vl[i]) <= py_max(f->v_floor[i], 4.0 * s->nv.mean[i])))
            return 0;
    *out = 1;
    return 0;
}

/* legs.lead_cap on the period's terms (Gamma, Gamma' in e->c_work) and the
 * screened readings, the sums in the same order: the filter's velocity
 * ceiling, INFINITY where there is none or the leg has no governor. */
static double
lead_cap(Follow *f, Screen *s, Estimator *e)
{
    if (!f->has_lead)
        return INFINITY;
    const double *g = e->c_work, *dg = g + f->n;
    double num = 0.0, vel = 0.0, den = 0.0;
    for (Py_ssize_t i = 0; i < f->n; i++) {
        num += dg[i] * (g[i] - s->ql[i]);
        vel += dg[i] * s->vl[i];
        den += dg[i] * dg[i];
    }
    if (!(den > 1e-300))
        return INFINITY;
    double ahead = num / den, room = f->lead / sqrt(den);
    if (!(ahead > 0.5 * room))
        return INFINITY;
    return py_max(vel / den + (room - ahead) / f->lead_time, 0.05 * room / f->lead_time);
}

/* run(q, q_dot, k, t_origin, x_end, finished) -> Command, or (bad, jump,
 * step) for Python: the readings, the period's count, and the main leg's
 * Leg.t_origin [s], Leg.x_end [path units] and Leg.finished. */
static PyObject *
follow_run(Follow *f, PyObject *const *args, Py_ssize_t nargs)
{
    if (nargs != 6) {
        PyErr_SetString(PyExc_TypeError, "run(q, q_dot, k, t_origin, x_end, finished)");
        return NULL;
    }
    if (f->screen == NULL) {
        PyErr_SetString(PyExc_RuntimeError, "FollowCore: not set up (FollowCore(setup))");
        return NULL;
    }
    long long k = PyLong_AsLongLong(args[2]);
    if (k == -1 && PyErr_Occurred())
        return NULL;
    double t_origin = PyFloat_AsDouble(args[3]);
    if (t_origin == -1.0 && PyErr_Occurred())
        return NULL;
    double x_end = PyFloat_AsDouble(args[4]);
    if (x_end == -1.0 && PyErr_Occurred())
        return NULL;
    int done_here = PyObject_IsTrue(args[5]); /* FINISHED latched on the leg */
    if (done_here < 0)
        return NULL;
    Screen *s = (Screen *)f->screen;
    Estimator *e = (Estimator *)f->estimator;
    Py_ssize_t n = f->n;
    int bad, jump, step;
    if (screen_run(s, args[0], args[1], k, &bad, &jump, &step) < 0)
        return NULL;
    int clean = !(bad || jump || step || s->position_run || s->velocity_run);
    if (clean) /* LimitMonitor.tripped */
        for (Py_ssize_t i = 0; i < n; i++) {
            double x = s->ql[i], v = s->vl[i];
            if ((x < f->low[i] && v <= 0.0) || (x > f->high[i] && v >= 0.0)) {
                clean = 0;
                break;
            }
        }
    if (!clean)
        return PyTuple_Pack(3, bad ? Py_True : Py_False, jump ? Py_True : Py_False,
                            step ? Py_True : Py_False);
    long flags = s->offset_set ? f->f_offset : 0;
    PyObject *q = s->q, *qd = s->q_dot;
    Py_INCREF(q);
    Py_INCREF(qd);
    PyObject *result = NULL, *bounds = NULL, *r_o = NULL, *rd_o = NULL, *u_o = NULL;
    PyObject *st_o = NULL, *tc = NULL, *ta = NULL, *x_o = NULL, *xd_o = NULL;
    PyObject *fl_o = NULL, *jerk = NULL, *b2ff = NULL;
    PyObject *law = f->time_law;
    double T = f->period, x, xd, r, r_next, fx, jerk_v = 0.0;
    int stopped = 0; /* the exact stop at x_end due (second order) */
    double stackbuf[7 * 16];
    double *corr = n <= 16 ? stackbuf : PyMem_Malloc(7 * (size_t)n * sizeof(double));
    if (corr == NULL) {
        PyErr_NoMemory();
        goto done;
    }
    double *model = corr + n, *qfb = corr + 2 * n, *vfb = corr + 3 * n;
    double *comp = corr + 4 * n, *b2x = corr + 5 * n, *raw = corr + 6 * n;
    Loop *lp = (Loop *)f->loop;
    int has_comp = 0;
    if (lp != NULL) { /* the positions and velocities the feedback uses */
        if (vec_need(q, raw, n, "q") < 0 || vec_need(qd, vfb, n, "q_dot") < 0)
            goto done;
        if (lp->state) {
            loop_feedback_c(lp, raw, vfb, s->nq.mean, qfb, vfb);
            PyObject *qn = vec_new(qfb, n), *vn = vec_new(vfb, n);
            if (qn == NULL || vn == NULL) {
                Py_XDECREF(qn);
                Py_XDECREF(vn);
                goto done;
            }
            Py_SETREF(q, qn);
            Py_SETREF(qd, vn);
        }
    }
    /* Leg.step: the bounds at the filter's state, the reference, the step. */
    if (get_double(f->filter, s_x, &x) < 0 || get_double(f->filter, s_x_dot, &xd) < 0)
        goto done;
    double t_k = (double)k * T;
    if (f->jerk_limits == NULL) {
        bounds = estimator_run(e, x, xd, q, qd);
        if (bounds == NULL)
            goto done;
    }
    else if (estimator_terms_run(e, x, xd, q, qd) < 0)
        goto done;
    if (lp != NULL && lp->bandwidth > 0.0) { /* the compensation, in the bounds */
        const double *vp = PyArray_DATA((PyArrayObject *)e->v_path);
        has_comp = loop_disturbance_c(lp, e->c_work + 3 * n, vp, vfb, comp);
        if (has_comp && f->jerk_limits == NULL) {
            double lo, hi, vmax;
            estimator_path_acc_bounds(e, xd, comp, b2x, &lo, &hi);
            if (get_double(bounds, s_vel_max, &vmax) < 0)
                goto done;
            PyObject *nums[4] = {PyFloat_FromDouble(lo), PyFloat_FromDouble(hi),
                                 PyFloat_FromDouble(0.0), PyFloat_FromDouble(vmax)};
            PyObject *nb = NULL;
            if (nums[0] && nums[1] && nums[2] && nums[3])
                nb = PyObject_Vectorcall(e->new_bounds, nums, 4, NULL);
            for (int i = 0; i < 4; i++)
                Py_XDECREF(nums[i]);
            if (nb == NULL)
                goto done;
            Py_SETREF(bounds, nb);
        }
    }
    double t = t_k - t_origin;
    double u;
    if (f->jerk_limits == NULL) {
        if (law_at(law, t, &r) < 0 || law_at(law, t + T, &r_next) < 0)
            goto done;
        r = py_min(r, x_end);
        r_next = py_min(r_next, x_end);
        r_o = PyFloat_FromDouble(r);
        rd_o = PyFloat_FromDouble((r_next - r) / T);
        if (r_o == NULL || rd_o == NULL)
            goto done;
        PyObject *sargs[4] = {f->filter, r_o, rd_o, bounds};
        u_o = PyObject_VectorcallMethod(s_step, sargs, 4, NULL);
        if (u_o == NULL)
            goto done;
        u = PyFloat_AsDouble(u_o);
        if (u == -1.0 && PyErr_Occurred())
            goto done;
        if (get_double(f->filter, s_x, &fx) < 0)
            goto done;
        stopped = fx >= x_end; /* the exact stop at the path end: the caller's */
    }
    else {
        /* Leg.reference3, then the jerk filter's step on the nominal terms. */
        PyObject *eargs[2] = {law, NULL};
        PyObject *to = PyFloat_FromDouble(t);
        if (to == NULL)
            goto done;
        eargs[1] = to;
        PyObject *call = PyObject_VectorcallMethod(s_evaluate, eargs, 2, NULL);
        Py_DECREF(to);
        if (call == NULL)
            goto done;
        PyObject *ref = seq3(call, "time_law.evaluate(t)");
        Py_DECREF(call);
        if (ref == NULL)
            goto done;
        double rv[3];
        int ok = 1;
        for (int i = 0; ok && i < 3; i++) {
            rv[i] = PyFloat_AsDouble(PySequence_Fast_GET_ITEM(ref, i));
            if (rv[i] == -1.0 && PyErr_Occurred())
                ok = 0;
        }
        Py_DECREF(ref);
        if (!ok)
            goto done;
        if (rv[0] >= x_end) {
            rv[0] = x_end;
            rv[1] = rv[2] = 0.0;
        }
        r = rv[0];
        r_o = PyFloat_FromDouble(rv[0]);
        rd_o = PyFloat_FromDouble(rv[1]);
        PyObject *rdd_o = PyFloat_FromDouble(rv[2]);
        if (r_o == NULL || rd_o == NULL || rdd_o == NULL) {
            Py_XDECREF(rdd_o);
            goto done;
        }
        PyObject *cap_o = PyFloat_FromDouble(lead_cap(f, s, e));
        if (cap_o == NULL) {
            Py_DECREF(rdd_o);
            goto done;
        }
        PyObject *sargs[6] = {f->filter, r_o, rd_o, rdd_o, f->jerk_limits, cap_o};
        PyObject *jo = PyObject_VectorcallMethod(s_step, sargs, 5, k_v_cap);
        Py_DECREF(rdd_o);
        Py_DECREF(cap_o);
        if (jo == NULL)
            goto done;
        jerk_v = PyFloat_AsDouble(jo); /* Leg.jerk: returned, in the Command */
        Py_DECREF(jo);
        if (jerk_v == -1.0 && PyErr_Occurred())
            goto done;
        PyObject *fb = PyObject_GetAttr(f->filter, s_bounds3);
        if (fb == NULL)
            goto done;
        PyObject *fbs = seq3(fb, "JerkFilter.bounds");
        Py_DECREF(fb);
        if (fbs == NULL)
            goto done;
        double b[3];
        for (int i = 0; ok && i < 3; i++) {
            b[i] = PyFloat_AsDouble(PySequence_Fast_GET_ITEM(fbs, i));
            if (b[i] == -1.0 && PyErr_Occurred())
                ok = 0;
        }
        Py_DECREF(fbs);
        if (!ok)
            goto done;
        PyObject *nums[4] = {PyFloat_FromDouble(b[0]), PyFloat_FromDouble(b[1]),
                             PyFloat_FromDouble(0.0), PyFloat_FromDouble(b[2])};
        if (nums[0] && nums[1] && nums[2] && nums[3])
            bounds = PyObject_Vectorcall(e->new_bounds, nums, 4, NULL);
        for (int i = 0; i < 4; i++)
            Py_XDECREF(nums[i]);
        if (bounds == NULL)
            goto done;
        u_o = PyObject_GetAttr(f->filter, s_a_mean);
        if (u_o == NULL)
            goto done;
        u = PyFloat_AsDouble(u_o);
        if (u == -1.0 && PyErr_Occurred())
            goto done;
    }
    st_o = PyObject_GetAttr(f->filter, s_status_code);
    if (st_o == NULL)
        goto done;
    long status = PyLong_AsLong(st_o);
    if (status == -1 && PyErr_Occurred())
        goto done;
    /* _py_follow: the torque, the flags, the residual (the bounds kept by the
     * caller from the Command). */
    int saturated;
    if (estimator_torque(e, u, &tc, &ta, &saturated, corr, model) < 0)
        goto done;
    double *tcd = PyArray_DATA((PyArrayObject *)tc);
    double *tad = PyArray_DATA((PyArrayObject *)ta);
    if (has_comp) { /* fed forward, saturated at the actuator's limit */
        saturated = 0;
        for (Py_ssize_t i = 0; i < n; i++) {
            tcd[i] = tcd[i] + comp[i];
            corr[i] = corr[i] + comp[i];
        }
        for (Py_ssize_t i = 0; i < n; i++)
            if (!isfinite(tcd[i])) {
                PyErr_SetString(PyExc_FloatingPointError, "non-finite torque");
                goto done;
            }
        for (Py_ssize_t i = 0; i < n; i++) {
            double m = e->actuator[i];
            tad[i] = py_min(py_max(tcd[i], -m), m);
            if (fabs(tcd[i]) > m)
                saturated = 1;
        }
    }
    if (saturated)
        flags |= f->f_saturated;
    if (status & f->infeasible)
        flags |= f->f_infeasible;
    if (f->stage != NULL && stage_apply_c((Stage *)f->stage, tad))
        flags |= f->f_rate;
    if (lp != NULL)
        loop_predict_c(lp, e->c_work + n, e->c_work + 2 * n, xd, u, tad, model,
                       has_comp ? comp : NULL, e->c_work + 3 * n);
    if (residual_run((Residual *)f->residual, corr, model))
        flags |= f->f_mismatch;
    /* FINISHED (the caller latches it on the leg: until a resume or a new leg). */
    if (!done_here && finished(f, s, e, t_k, t_origin, stopped, x_end, &done_here) < 0)
        goto done;
    if (done_here)
        flags |= f->f_finished;
    x_o = PyFloat_FromDouble(x);
    xd_o = PyFloat_FromDouble(xd);
    fl_o = PyLong_FromLong(flags);
    jerk = PyFloat_FromDouble(jerk_v);
    if (x_o == NULL || xd_o == NULL || fl_o == NULL || jerk == NULL)
        goto done;
    PyObject *ff = e->b2_ff;
    /* start_friction(u): in tau_cmd (estimator_torque), so in the b2_ff */
    int start = e->coulomb && e->at_rest && u > 0.0;
    if (has_comp || start) {
        for (Py_ssize_t i = 0; i < n; i++)
            b2x[i] = has_comp ? e->c_b2ff[i] + comp[i] : e->c_b2ff[i];
        if (start)
            add_coulomb(b2x, e->friction, e->c_work + n, n);
        if ((b2ff = vec_new(b2x, n)) == NULL)
            goto done;
        ff = b2ff;
    }
    PyObject *cargs[16] = {e->q_path, e->v_path, tc, ta, x_o, xd_o, u_o, r_o, bounds,
                           st_o, fl_o, e->dq_path, e->ddq_path, e->b1, ff, jerk};
    result = PyObject_Vectorcall(f->command, cargs, 16, NULL);
done:
    if (corr != stackbuf)
        PyMem_Free(corr);
    Py_DECREF(q);
    Py_DECREF(qd);
    PyObject *tmp[] = {bounds, r_o, rd_o, u_o, st_o, tc, ta, x_o, xd_o, fl_o, jerk, b2ff};
    for (size_t i = 0; i < sizeof(tmp) / sizeof(tmp[0]); i++)
        Py_XDECREF(tmp[i]);
    return result;
}

static PyMethodDef follow_methods[] = {
    {"run", (PyCFunction)(void (*)(void))follow_run, METH_FASTCALL,
     "run(q, q_dot, k, t_origin, x_end, finished) -> Command, or (bad, jump, step) "
     "for Python."},
    {NULL},
};

PyTypeObject FollowType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "trajscale._period.FollowCore",
    .tp_basicsize = sizeof(Follow),
    .tp_flags = Py_TPFLAGS_DEFAULT | Py_TPFLAGS_HAVE_GC,
    .tp_doc = "FollowCore(setup): the online period's common case (see "
              "trajscale.follow.FollowSetup).",
    .tp_new = PyType_GenericNew,
    .tp_init = (initproc)follow_init,
    .tp_dealloc = (destructor)follow_dealloc,
    .tp_traverse = (traverseproc)follow_traverse,
    .tp_clear = (inquiry)follow_clear,
    .tp_methods = follow_methods,
};

int
follow_intern(void)
{
    struct {
        PyObject **slot;
        const char *name;
    } names[] = {{&s_vel_max, "vel_max"},         {&s_x, "x"},
                 {&s_x_dot, "x_dot"},             {&s_u, "u"},
                 {&s_status_code, "status_code"}, {&s_step, "step"},
                 {&s_r, "r"},                     {&s_evaluate, "evaluate"},
                 {&s_bounds3, "bounds"},          {&s_a_mean, "a_mean"}};
    for (size_t i = 0; i < sizeof(names) / sizeof(names[0]); i++)
        if ((*names[i].slot = PyUnicode_InternFromString(names[i].name)) == NULL)
            return -1;
    PyObject *v_cap = PyUnicode_InternFromString("v_cap");
    if (v_cap == NULL)
        return -1;
    k_v_cap = PyTuple_Pack(1, v_cap);
    Py_DECREF(v_cap);
    return k_v_cap == NULL ? -1 : 0;
}
