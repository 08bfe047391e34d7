/* The online period's common case, compiled: OnlineScaler._update and
 * _follow (trajscale/online.py, the reference) with Leg.step, for a tracking
 * period whose readings pass the screen, in second order (the paper's
 * filter) or third (the jerk filter, its step called as Leg.step does).
 *
 * FollowCore.run(scaler, q, q_dot, k) screens the readings; where they are
 * not clean (bad, jumped, a sensor step, a run of unusable ones) or a joint
 * trips its position limit, it returns the screen's (bad, jump, step) and
 * the period goes on in Python from there, as if it had screened them
 * itself. Otherwise it runs the period as _follow does, in its order, with
 * the same kernels (the estimator, the filter's step, the torque, the
 * residual, FINISHED's test and latch), and returns the Command. In the third
 * order the leg's lead governor (legs.lead_cap) gives the step its v_cap. The caller checks
 * the rest of the common case first (tracking the main leg, no start check
 * pending, no observer, no clock event: see OnlineScaler._fast_period).
 *
 * With _set_loop(loop, stage, rate_bit) it runs the loop's estimates
 * (loop.c) as _follow does: the state estimate on the screened readings
 * before the terms, the disturbance estimate after them (counted in the
 * bounds, fed forward), the torque-rate stage on the saturated torque, and
 * the prediction for the next period.
 */
#include "kernels.h"

typedef struct {
    PyObject_HEAD
    PyObject *screen, *estimator, *residual, *filter, *leg, *command, *jerk_limits;
    double period, duration, x_final;
    Py_ssize_t n;
    double *low, *high, *start_tol, *v_floor;
    long f_offset, f_saturated, f_infeasible, f_mismatch, f_finished, infeasible;
    PyObject *loop, *stage; /* LoopCore, StageCore, or NULL */
    long f_rate;
} Follow;

static PyObject *s_vel_max, *s_x, *s_x_dot, *s_u, *s_status_code, *s_t_origin, *s_x_end,
    *s_jerk, *s_step, *s_bounds, *s_r, *s_time_law, *s_evaluate, *s_bounds3, *s_a_mean,
    *s_lead, *s_lead_time, *s_finished, *k_v_cap;

static int
follow_traverse(Follow *f, visitproc visit, void *arg)
{
    PyObject **o = &f->screen;
    for (int i = 0; i < 7; i++)
        Py_VISIT(o[i]);
    Py_VISIT(f->loop);
    Py_VISIT(f->stage);
    return 0;
}

static int
follow_clear(Follow *f)
{
    PyObject **o = &f->screen;
    for (int i = 0; i < 7; i++)
        Py_CLEAR(o[i]);
    Py_CLEAR(f->loop);
    Py_CLEAR(f->stage);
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

/* _setup(screen, estimator, residual, filter, leg, command, jerk_limits,
 *        period, duration, x_final, low, high, start_tolerance, v_floor,
 *        (offset, saturated, infeasible, mismatch, finished), infeasible_mask):
 * jerk_limits None for the second order (the paper's filter), else the
 * third order's limits (the filter a JerkFilter). */
static PyObject *
follow_setup(Follow *f, PyObject *args)
{
    PyObject *objs[7], *low, *high, *tol, *vfl;
    double period, duration, x_final;
    long bits[5], mask;
    if (!PyArg_ParseTuple(args, "O!O!O!OOOOdddOOOO(lllll)l", &ScreenType, &objs[0],
                          &EstimatorType, &objs[1], &ResidualType, &objs[2], &objs[3],
                          &objs[4], &objs[5], &objs[6], &period, &duration, &x_final,
                          &low, &high, &tol, &vfl, &bits[0], &bits[1], &bits[2],
                          &bits[3], &bits[4], &mask))
        return NULL;
    Py_ssize_t n = ((Screen *)objs[0])->n;
    if (n <= 0 || ((Estimator *)objs[1])->n != n || ((Residual *)objs[2])->n != n) {
        PyErr_SetString(PyExc_ValueError,
                        "FollowCore: the screen, estimator and residual of one robot");
        return NULL;
    }
    PyMem_Free(f->low);
    f->low = PyMem_Calloc(4 * (size_t)n, sizeof(double));
    if (f->low == NULL)
        return PyErr_NoMemory();
    f->high = f->low + n;
    f->start_tol = f->low + 2 * n;
    f->v_floor = f->low + 3 * n;
    f->n = n;
    if (vec_need(low, f->low, n, "low") < 0 || vec_need(high, f->high, n, "high") < 0 ||
        vec_need(tol, f->start_tol, n, "start_tolerance") < 0 ||
        vec_need(vfl, f->v_floor, n, "v_floor") < 0)
        return NULL;
    if (objs[6] == Py_None)
        objs[6] = NULL;
    PyObject **slots = &f->screen;
    for (int i = 0; i < 7; i++) {
        Py_XINCREF(objs[i]);
        Py_XSETREF(slots[i], objs[i]);
    }
    f->period = period;
    f->duration = duration;
    f->x_final = x_final;
    f->f_offset = bits[0];
    f->f_saturated = bits[1];
    f->f_infeasible = bits[2];
    f->f_mismatch = bits[3];
    f->f_finished = bits[4];
    f->infeasible = mask;
    Py_RETURN_NONE;
}

/* _set_loop(loop, stage, rate_bit): the loop's estimates and the torque-rate
 * stage (each None: none). */
static PyObject *
follow_set_loop(Follow *f, PyObject *args)
{
    PyObject *loop, *stage;
    long bit;
    if (!PyArg_ParseTuple(args, "OOl", &loop, &stage, &bit))
        return NULL;
    if ((loop != Py_None && !PyObject_TypeCheck(loop, &LoopType)) ||
        (stage != Py_None && !PyObject_TypeCheck(stage, &StageType))) {
        PyErr_SetString(PyExc_TypeError,
                        "_set_loop(LoopCore | None, StageCore | None, bit)");
        return NULL;
    }
    if ((loop != Py_None &&
         (((Loop *)loop)->block == NULL || ((Loop *)loop)->n != f->n)) ||
        (stage != Py_None &&
         (((Stage *)stage)->block == NULL || ((Stage *)stage)->n != f->n))) {
        PyErr_SetString(PyExc_ValueError,
                        "_set_loop: set up, and of this robot (after _setup)");
        return NULL;
    }
    loop = loop == Py_None ? NULL : loop;
    stage = stage == Py_None ? NULL : stage;
    Py_XINCREF(loop);
    Py_XSETREF(f->loop, loop);
    Py_XINCREF(stage);
    Py_XSETREF(f->stage, stage);
    f->f_rate = bit;
    Py_RETURN_NONE;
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

/* OnlineScaler._finished after the step: the leg done, the arm at rest there. */
static int
finished(Follow *f, Screen *s, Estimator *e, double t_k, double t_origin, int *out)
{
    double x, xd, u;
    *out = 0;
    if (get_double(f->filter, s_x_dot, &xd) < 0 || get_double(f->filter, s_u, &u) < 0 ||
        get_double(f->filter, s_x, &x) < 0)
        return -1;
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
static int
lead_cap(Follow *f, Screen *s, Estimator *e, double *out)
{
    *out = INFINITY;
    PyObject *lo = PyObject_GetAttr(f->leg, s_lead);
    if (lo == NULL)
        return -1;
    if (lo == Py_None) {
        Py_DECREF(lo);
        return 0;
    }
    double lead = PyFloat_AsDouble(lo), lead_time;
    Py_DECREF(lo);
    if ((lead == -1.0 && PyErr_Occurred()) || get_double(f->leg, s_lead_time, &lead_time) < 0)
        return -1;
    const double *g = e->c_work, *dg = g + f->n;
    double num = 0.0, vel = 0.0, den = 0.0;
    for (Py_ssize_t i = 0; i < f->n; i++) {
        num += dg[i] * (g[i] - s->ql[i]);
        vel += dg[i] * s->vl[i];
        den += dg[i] * dg[i];
    }
    if (!(den > 1e-300))
        return 0;
    double ahead = num / den, room = lead / sqrt(den);
    if (!(ahead > 0.5 * room))
        return 0;
    *out = py_max(vel / den + (room - ahead) / lead_time, 0.05 * room / lead_time);
    return 0;
}

/* run(scaler, q, q_dot, k) -> Command, or (bad, jump, step) for Python. */
static PyObject *
follow_run(Follow *f, PyObject *const *args, Py_ssize_t nargs)
{
    if (nargs != 4) {
        PyErr_SetString(PyExc_TypeError, "run(scaler, q, q_dot, k)");
        return NULL;
    }
    if (f->screen == NULL) {
        PyErr_SetString(PyExc_RuntimeError, "FollowCore: _setup() not called");
        return NULL;
    }
    long long k = PyLong_AsLongLong(args[3]);
    if (k == -1 && PyErr_Occurred())
        return NULL;
    Screen *s = (Screen *)f->screen;
    Estimator *e = (Estimator *)f->estimator;
    Py_ssize_t n = f->n;
    int bad, jump, step;
    if (screen_run(s, args[1], args[2], k, &bad, &jump, &step) < 0)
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
    PyObject *fl_o = NULL, *jerk = NULL, *law = NULL, *b2ff = NULL;
    double T = f->period, x, xd, t_origin, x_end, r, r_next, fx;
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
    if (get_double(f->leg, s_t_origin, &t_origin) < 0 ||
        get_double(f->leg, s_x_end, &x_end) < 0)
        goto done;
    double t = t_k - t_origin;
    law = PyObject_GetAttr(f->leg, s_time_law);
    if (law == NULL)
        goto done;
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
        if (fx >= x_end) { /* the exact stop at the path end */
            PyObject *xe = PyFloat_FromDouble(x_end), *zero = PyFloat_FromDouble(0.0);
            int bad_set = xe == NULL || zero == NULL ||
                          PyObject_SetAttr(f->filter, s_x, xe) < 0 ||
                          PyObject_SetAttr(f->filter, s_x_dot, zero) < 0;
            Py_XDECREF(xe);
            Py_XDECREF(zero);
            if (bad_set)
                goto done;
        }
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
        double v_cap;
        PyObject *cap_o = NULL;
        if (lead_cap(f, s, e, &v_cap) < 0 || (cap_o = PyFloat_FromDouble(v_cap)) == NULL) {
            Py_DECREF(rdd_o);
            goto done;
        }
        PyObject *sargs[6] = {f->filter, r_o, rd_o, rdd_o, f->jerk_limits, cap_o};
        PyObject *jo = PyObject_VectorcallMethod(s_step, sargs, 5, k_v_cap);
        Py_DECREF(rdd_o);
        Py_DECREF(cap_o);
        if (jo == NULL)
            goto done;
        int set = PyObject_SetAttr(f->leg, s_jerk, jo);
        Py_DECREF(jo);
        if (set < 0)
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
    /* _follow: the bounds kept, the torque, the flags, the residual. */
    if (PyObject_SetAttr(args[0], s_bounds, bounds) < 0)
        goto done;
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
    /* FINISHED latched on the leg (until a resume or a new leg). */
    PyObject *latch = PyObject_GetAttr(f->leg, s_finished);
    if (latch == NULL)
        goto done;
    int done_here = PyObject_IsTrue(latch);
    Py_DECREF(latch);
    if (done_here < 0)
        goto done;
    if (!done_here) {
        if (finished(f, s, e, t_k, t_origin, &done_here) < 0)
            goto done;
        if (done_here && PyObject_SetAttr(f->leg, s_finished, Py_True) < 0)
            goto done;
    }
    if (done_here)
        flags |= f->f_finished;
    x_o = PyFloat_FromDouble(x);
    xd_o = PyFloat_FromDouble(xd);
    fl_o = PyLong_FromLong(flags);
    jerk = PyObject_GetAttr(f->leg, s_jerk);
    if (x_o == NULL || xd_o == NULL || fl_o == NULL || jerk == NULL)
        goto done;
    PyObject *ff = e->b2_ff;
    if (has_comp) {
        for (Py_ssize_t i = 0; i < n; i++)
            b2x[i] = e->c_b2ff[i] + comp[i];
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
    PyObject *tmp[] = {bounds, r_o, rd_o, u_o, st_o, tc,  ta,
                       x_o,    xd_o, fl_o, jerk, law,  b2ff};
    for (size_t i = 0; i < sizeof(tmp) / sizeof(tmp[0]); i++)
        Py_XDECREF(tmp[i]);
    return result;
}

static PyMethodDef follow_methods[] = {
    {"_setup", (PyCFunction)follow_setup, METH_VARARGS, "The period's parts."},
    {"_set_loop", (PyCFunction)follow_set_loop, METH_VARARGS,
     "_set_loop(loop, stage, rate_bit): the loop's estimates and stage (or None)."},
    {"run", (PyCFunction)(void (*)(void))follow_run, METH_FASTCALL,
     "run(scaler, q, q_dot, k) -> Command, or (bad, jump, step) for Python."},
    {NULL},
};

PyTypeObject FollowType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "trajscale._period.FollowCore",
    .tp_basicsize = sizeof(Follow),
    .tp_flags = Py_TPFLAGS_DEFAULT | Py_TPFLAGS_HAVE_GC,
    .tp_doc = "The online period's common case (see trajscale.online).",
    .tp_new = PyType_GenericNew,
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
    } names[] = {{&s_vel_max, "vel_max"}, {&s_x, "x"},           {&s_x_dot, "x_dot"},   {&s_u, "u"},
                 {&s_status_code, "status_code"}, {&s_t_origin, "t_origin"},
                 {&s_x_end, "x_end"},   {&s_jerk, "jerk"},     {&s_step, "step"},
                 {&s_bounds, "_bounds"}, {&s_r, "r"},       {&s_time_law, "time_law"},
                 {&s_evaluate, "evaluate"}, {&s_bounds3, "bounds"}, {&s_a_mean, "a_mean"},
                 {&s_lead, "lead"}, {&s_lead_time, "lead_time"}, {&s_finished, "finished"}};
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
