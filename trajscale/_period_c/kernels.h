/* The kernels' state, shared with follow.c (the period's common case). */
#ifndef TRAJSCALE_PERIOD_KERNELS_H
#define TRAJSCALE_PERIOD_KERNELS_H

#include "common.h"

/* screen.c */
typedef struct {
    PyObject_HEAD
    Py_ssize_t n;
    double period, kappa;
    long long confirm, warmup;
    double *base, *vmax, *vplaus, *qlo, *qhi;
    Noise nq, nv;
    double *offset;
    int offset_set;
    PyObject *q, *q_dot; /* float64 arrays, or None */
    long long position_run, velocity_run;
    int run_jumped;
    long long k0;       /* period of q */
    int have_raw;       /* the last valid readings (raw_q, raw_v, raw_k) */
    double *raw_q, *raw_v;
    long long raw_k;
    int have_cand;      /* a candidate step: its sum and count */
    double *cand;
    long long cand_n;
    int rebase;
    long long wait;
    int have_last;      /* ql, vl: q and q_dot as used */
    double *ql, *vl;
    double *work;       /* scratch: 6 n */
    double *block;      /* one allocation for all the arrays */
} Screen;

/* screen(q, q_dot, k) into bad, jump, step: 0, or -1 with an error set. */
int screen_run(Screen *s, PyObject *q, PyObject *q_dot, long long k, int *bad,
               int *jump, int *step);

/* residual.c */
typedef struct {
    PyObject_HEAD
    Py_ssize_t n;
    double alpha, noise_gain, tolerance, level;
    long long persist, above;
    double *limit, *floor, *value, *model, *last, *before, *work;
    int have_last, have_before;
    Noise noise;
    double *block;
} Residual;

/* update(correction, model_torque) on vectors of n: 1 a mismatch, 0 not. */
int residual_run(Residual *r, const double *c, const double *f);

/* estimator.c */
enum { WEIGHT_NONE = 0, WEIGHT_ALL = 1, WEIGHT_SOME = 2 };

typedef struct {
    PyObject_HEAD
    Py_ssize_t n;
    PyObject *model, *data, *crba, *rnea, *evaluate, *new_bounds;
    /* The terms of the period (arrays), as the reference's attributes. */
    PyObject *q_path, *dq_path, *ddq_path, *b1, *b2, *b2_ff, *v_path;
    int torque_joint, velocity_joint;
    int weighting;
    double *kp, *kv, *damping, *friction, *tau_max, *vel_max, *acc_lim, *actuator;
    int coulomb; /* any friction > 0 */
    Py_ssize_t *acc_idx;
    Py_ssize_t n_acc;
    char *mask;
    /* The guard's table (trajscale.guard.VelocityGuard.__call__). */
    double *gs;
    Py_ssize_t g_n;
    double g_inv_dx, g_x_final, period;
    /* The numbers of the terms, kept for _command_c. */
    double *c_b1, *c_b2, *c_b2ff, *c_b2bound, *c_work;
    int have_terms;
    int at_rest; /* the terms' x_dot not > 0: the torque's start from rest */
    double *block;
} Estimator;

/* _update_c(x, x_dot, q, q_dot): the Bounds (a new reference), or NULL. */
PyObject *estimator_run(Estimator *e, double x, double xd, PyObject *q,
                        PyObject *q_dot);
/* _terms_c(x, x_dot, q, q_dot): 0, or -1 with an error set. */
int estimator_terms_run(Estimator *e, double x, double xd, PyObject *q,
                        PyObject *q_dot);
/* out += friction * sign(v), dynamics.coulomb (estimator.c). */
void add_coulomb(double *out, const double *friction, const double *v, Py_ssize_t n);
/* _command_c(u): the torque arrays, or -1 with an error set. */
int estimator_torque(Estimator *e, double u, PyObject **tau_cmd, PyObject **tau,
                     int *saturated, double *correction, double *model);

/* loop.c: trajscale.estimates.PyLoopEstimates, trajscale.command.PyCommandStage */
typedef struct {
    PyObject_HEAD
    Py_ssize_t n;
    double period, bandwidth, acc_noise;
    int state;
    long long refresh, count;
    double *v_hold, *hold, *alpha, *beta;
    Noise nv;
    double *q, *v, *v1, *v2, *acc, *p0, *integral, *w, *corr, *work, *work2, *vd_pred,
        *chol;
    int have_q, have_v1, have_v2, have_acc, have_p0, have_corr, have_vd_pred;
    double *block;
} Loop;

typedef struct {
    PyObject_HEAD
    Py_ssize_t n;
    double *limit, *step, *last;
    int have_last;
    double *block;
} Stage;

extern PyTypeObject LoopType;
extern PyTypeObject StageType;
void loop_reset_c(Loop *l);
/* The state estimate: the positions and velocities for the feedback. */
void loop_feedback_c(Loop *l, const double *q, const double *vm, const double *noise_q,
                     double *q_out, double *v_out);
/* The compensation into comp: 1, or 0 without a disturbance estimate. */
int loop_disturbance_c(Loop *l, const double *h, const double *v_path,
                       const double *v_fb, double *comp);
void loop_predict_c(Loop *l, const double *dq, const double *ddq, double xd, double u,
                    const double *tau, const double *model, const double *comp,
                    const double *h);
/* The torque-rate stage on tau in place: 1 where it acted. */
int stage_apply_c(Stage *s, double *tau);
/* estimator.c: acceleration_bounds(b1, b2) (sets torque_joint). */
void estimator_torque_bounds(Estimator *e, const double *b2, double *lo, double *hi);
/* The reference's bounds_b2(x_dot) and path_acceleration_bounds(x_dot,
 * extra): extra (or NULL) is summed into buf. */
/* An (n, n) float64 matrix into out (estimator.c): 0, or -1 naming what. */
int read_square(PyObject *obj, double *out, Py_ssize_t n, const char *what);
const double *estimator_bounds_b2(Estimator *e, double xd);
void estimator_path_acc_bounds(Estimator *e, double xd, const double *extra, double *buf,
                               double *lo, double *hi);

/* follow.c */
extern PyTypeObject FollowType;
int follow_intern(void);

#endif
