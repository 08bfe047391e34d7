/* trajscale._jerk: the third-order filter's step, compiled.
 *
 * Transcribes, operation for operation (setup.py builds without
 * floating-point contraction), trajscale.jerkfilter.PyJerkFilter.step and
 * its pieces (_advance, _admissible, _shield, _nominal, _nominal_velocity,
 * _viable, _stops_in), the bounds it reads (trajscale.pathlimits.
 * PyLocalBounds, trajscale.viability.ViableSet.interval and .top, and
 * trajscale.jerklimits.ConstantJerkLimits with its stop_distance), so that
 * every state, jerk and status bit is the reference's, bit for bit. Ruckig
 * is called through its Python objects, as the reference does.
 *
 * LimitsCore is a copy of one limits object's tables (built by
 * trajscale.jerkfilter._compile_limits from the limits' JerkKernelSetup,
 * trajscale.jerklimits, for the types that give one); JerkCore is
 * the filter's state and step. For limits it does not know, or arguments it
 * does not take as plain numbers, the step is the reference's itself.
 *
 * One concept per file:
 *   limits.c   LimitsCore: the limits' copy (PyLocalBounds' interpolation),
 *              the viable set's interval and top, the end zone's
 *              ConstantJerkLimits closed form and its stop_distance
 *   shield.c   _viable, _admissible and _shield
 *   nominal.c  _nominal and _nominal_velocity, through Ruckig's objects
 *   step.c     JerkCore: the filter's state and its step
 *   viable.c   viable_layer: one layer of the viable-set programme
 *              (trajscale.viability.ViableSet._layer), for the pre-pass
 *   module.c   the module: configure, stop_distance, the interned names
 *   floats.h   Python's float semantics (math.sqrt, ** and int()'s errors)
 * and this header the types and functions they share.
 */
#ifndef TRAJSCALE_JERK_H
#define TRAJSCALE_JERK_H

#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <structmember.h>
#include <math.h>
#include "../_period_c/pyfloat.h"
#include "../_period_c/rows.h"
#include "floats.h"

/* limits.c */

/* trajscale.jerklimits.ConstantJerkLimits. */
typedef struct {
    double vel_max, acc_min, acc_max, jerk_min, jerk_max, x_final, jd, ju;
} Const;

enum { KIND_CONSTANT = 1, KIND_PATH = 2 };

typedef struct {
    PyObject_HEAD
    int kind;
    double x_final, jerk_reserve;
    Const c; /* KIND_CONSTANT: the limits themselves */
    /* KIND_PATH: PathLimits' tables (local), ViableSet's (viable, top) */
    Py_ssize_t l_last, n_acc, n_jerk;
    double l_inv_dx, l_x_final;
    double *cap;  /* (l_last + 1,) */
    double *acc;  /* (l_last + 1, n_acc, 5) */
    double *jerk; /* (l_last + 1, n_jerk, 7) */
    Py_ssize_t rows, zone, last;
    double inv_dx;
    double *vt, *lo, *hi; /* (last + 1,), (last + 1, rows + 1) twice */
    int has_end;          /* the end zone's constant bounds */
    double zone_x;
    Const end;
    double *block;
} Limits;

/* limits.local(x): PyLocalBounds (PathLimits.local), or the constant's. */
typedef struct {
    double velocity_bound, velocity_slope;
    const Const *c; /* the constant bounds, or NULL: */
    double *acc, *jerk;
    Py_ssize_t n_acc, n_jerk;
} Local;

/* PyLocalBounds.acceleration_bounds(v). */
static inline void
acceleration_bounds(const Local *l, double v, double *lo_out, double *hi_out)
{
    if (l->c != NULL) {
        *lo_out = l->c->acc_min;
        *hi_out = l->c->acc_max;
        return;
    }
    rows_acceleration(l->acc, l->n_acc, v, lo_out, hi_out);
}

/* PyLocalBounds.jerk_bounds(v, a). */
static inline void
jerk_bounds(const Local *l, double v, double a, double *lo_out, double *hi_out)
{
    if (l->c != NULL) {
        *lo_out = l->c->jerk_min;
        *hi_out = l->c->jerk_max;
        return;
    }
    rows_jerk(l->jerk, l->n_jerk, v, a, lo_out, hi_out);
}

/* The scratch a Local needs (doubles). */
static inline Py_ssize_t
local_size(const Limits *L)
{
    return L->kind == KIND_PATH ? 5 * L->n_acc + 7 * L->n_jerk : 0;
}

/* ConstantJerkLimits.viable_velocity(x) and .viable(x, v) into lo, hi. */
int const_top(const Const *c, double x, double *out);
int const_viable(const Const *c, double x, double v, double *lo_out, double *hi_out);
/* limits.viable(x, v), limits.viable_velocity(x), limits.local(x). */
int lim_viable(const Limits *L, double x, double v, double *lo_out, double *hi_out);
int lim_top(const Limits *L, double x, double *out);
int lim_local(const Limits *L, double x, Local *out);
/* jerklimits.stop_distance(v, a, jd, ju, floor) into out: 0, -1 an error. */
int stop_distance(double v, double a, double jd, double ju, double floor_, double *out);
/* The module function stop_distance(v, a, jd, ju, floor). */
PyObject *limits_stop_distance(PyObject *mod, PyObject *const *args, Py_ssize_t nargs);
extern PyTypeObject LimitsType;

/* step.c */

typedef struct {
    PyObject_HEAD
    double x, x_dot, x_ddot, jerk, a_mean;
    double b_lo, b_hi, b_v; /* bounds */
    int status;
    char conflict;
    double dt;
    PyObject *otg, *inp, *out, *vel_inp; /* Ruckig's objects */
    PyObject *lim_obj, *lim_core;        /* the last limits and their core */
    double *scratch;                     /* two Locals' tables */
    Py_ssize_t scratch_n;
} Jerk;

/* The state after one period at constant jerk j (_advance). */
static inline void
advance(const Jerk *f, double j, double *s)
{
    double T = f->dt, x = f->x, v = f->x_dot, a = f->x_ddot;
    s[0] = x + T * (v + T * (0.5 * a + T * j / 6.0));
    s[1] = v + T * (a + 0.5 * T * j);
    s[2] = a + T * j;
}

extern PyTypeObject JerkType;

/* shield.c */
int viable_state(const Limits *L, const Const *c, double x1, double v1, double a1,
                 double tol, int *out);
int admissible(const Jerk *f, const double *s, const Local *there, const Limits *L,
               int soft, int *out);
int shield(Jerk *f, double j_nom, double j_lo, double j_hi, const Local *there,
           const Limits *L, double buffer, int soft, double *j_out, int *ok_out);

/* nominal.c: 1 a state in s, 0 None, -1 an error. */
int nominal_velocity(Jerk *f, double v_target, double a_target, double a_lo, double a_hi,
                     double j_lo, double j_hi, double *s);
int nominal(Jerk *f, double r, double r_dot, double r_ddot, double v_max, double a_lo,
            double a_hi, double j_lo, double j_hi, double x_end, double *s);

/* viable.c: one layer of the viable-set programme (ViableSet._layer). */
PyObject *viable_layer(PyObject *mod, PyObject *const *args, Py_ssize_t nargs);
/* viable.c: ViableSet._run's loop over the grid points. */
PyObject *viable_run(PyObject *mod, PyObject *const *args, Py_ssize_t nargs);

/* module.c */
extern PyObject *fallback_step; /* PyJerkFilter.step */
extern PyObject *compile_limits; /* limits -> LimitsCore or None */
extern PyObject *s_update, *s_cur_p, *s_cur_v, *s_cur_a, *s_tgt_v, *s_tgt_a, *s_max_a,
    *s_min_a, *s_max_j, *s_max_v, *s_min_v, *s_new_p, *s_new_v, *s_new_a, *s_brake,
    *s_v_cap;

#endif
