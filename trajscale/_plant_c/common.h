/* The plant's integrators over one control period (trajscale/plant.py),
 * compiled.
 *
 * A transcription of the pure-Python reference in trajscale/plant.py, in
 * the same order of operations, built without floating-point contraction
 * (setup.py passes -ffp-contract=off):
 *
 * Dynamics(aba, model, data, damping, q_buf, v_buf, tau_buf, tolerance,
 *          friction=None, friction_velocity=None),
 * the integrators of any robot, calling Pinocchio's forward dynamics back
 * (the Coulomb friction f_i tanh(v_i / friction_velocity), plant.py's
 * regularised sign, only where friction is given and not all zero):
 *   period(q, v, tau, T, steps, sub, vlim, vgrid, q_out, v_out) -> int
 *     a whole period of _DormandPrince.__call__ (the search for the step
 *     count, the steps of _DormandPrince._run: stage sums, error estimate,
 *     _clear_of_limits, _grid_clear and its dense output; _steps_for);
 *   rk4(q, v, tau, h, steps, vmax, q_out, v_out) -> None
 *     the fixed-step RK4 of _rk4, its velocity saturation included.
 * pinocchio.aba is called back through the Python C API on three
 * preallocated float64 arrays (q, v, tau - F v [- f tanh(v / v_s)]) that this module writes in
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
 *
 * One concept per file here:
 *   dynamics.c   Dynamics: the Dormand-Prince and RK4 periods
 *   linear.c     Linear: the exact period of constant inertia
 *   kinematics.c frame_positions: the tool error's forward kinematics
 *   recorder.c   Recorder: simulate's per-period recording
 *   module.c     the module.
 */
#ifndef TRAJSCALE_PLANT_COMMON_H
#define TRAJSCALE_PLANT_COMMON_H

#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <string.h>

/* Codes of dopri, as _DormandPrince._run's in plant.py. */
#define DP_OK 0
#define DP_SPLIT 1 /* an error estimate above the tolerance */
#define DP_LIMIT 2 /* the velocity saturation could act */

/* A C-contiguous buffer of n doubles (writable if asked). */
static inline int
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

/* plant.py's _clear_of_limits, on the velocities and accelerations at the
 * two ends of a step of h [s]. */
static inline int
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

/* Buffers of the arguments: inputs (read) then outputs (written). */
typedef struct {
    Py_buffer b[7];
    int held;
} Views;

static inline void
views_release(Views *vs)
{
    for (int i = 0; i < vs->held; i++)
        PyBuffer_Release(&vs->b[i]);
    vs->held = 0;
}

static inline int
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

/* dynamics.c */
extern PyTypeObject DynType;
/* Fill DP_A and DP_E (once, before any Dynamics runs). */
void dp_tables(void);

/* linear.c */
extern PyTypeObject LinType;

/* kinematics.c */
PyObject *frame_positions(PyObject *module, PyObject *const *args,
                          Py_ssize_t nargs);

/* recorder.c */
extern PyTypeObject RecType;
/* Intern Recorder's attribute names: 0, or -1 with an error set. */
int rec_intern(void);

#endif
