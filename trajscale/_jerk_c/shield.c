/* The step's admissibility test and its shield (PyJerkFilter._viable,
 * _admissible and _shield). */
#include "jerk.h"

/* _viable(limits, x1, v1, a1, tol), over a Limits or a Const (the zone). */
int
viable_state(const Limits *L, const Const *c, double x1, double v1, double a1,
             double tol, int *out)
{
    double top, lo, hi;
    if ((c ? const_top(c, x1, &top) : lim_top(L, x1, &top)) < 0)
        return -1;
    if (v1 > top * (1.0 + 1e-6)) {
        *out = 0;
        return 0;
    }
    if ((c ? const_viable(c, x1, v1, &lo, &hi) : lim_viable(L, x1, v1, &lo, &hi)) < 0)
        return -1;
    *out = lo - tol <= a1 && a1 <= hi + tol;
    return 0;
}

/* _admissible(state, there, limits, soft). */
int
admissible(const Jerk *f, const double *s, const Local *there, const Limits *L,
           int soft, int *out)
{
    double x1 = s[0], v1 = s[1], a1 = s[2], je_lo, je_hi, a_lo, a_hi;
    jerk_bounds(there, v1, a1, &je_lo, &je_hi);
    double j = (a1 - f->x_ddot) / f->dt;
    *out = 0;
    if (!(je_lo - 1e-9 * fabs(je_lo) <= j && j <= je_hi + 1e-9 * fabs(je_hi)))
        return 0;
    if (v1 < 0.0 || v1 > there->velocity_bound * (1.0 + 1e-9))
        return 0;
    acceleration_bounds(there, v1, &a_lo, &a_hi);
    double tol = 1e-9 * (fabs(a_lo) + fabs(a_hi)) + 1e-12;
    if (!(a_lo - tol <= a1 && a1 <= a_hi + tol))
        return 0;
    if (!soft) {
        *out = 1;
        return 0;
    }
    return viable_state(L, NULL, x1, v1, a1, tol, out);
}

/* _shield(j_nom, j_lo, j_hi, there, limits, buffer, soft) into *j_out, *ok_out. */
int
shield(Jerk *f, double j_nom, double j_lo, double j_hi, const Local *there,
       const Limits *L, double buffer, int soft, double *j_out, int *ok_out)
{
    double T = f->dt, v = f->x_dot, a = f->x_ddot;
    double inv_t = 1.0 / T, inv_t2 = 2.0 / (T * T);
    double room = L->x_final - f->x - T * (v + 0.5 * T * a);
    double past_end = 6.0 * room / (T * T * T);
    double cap = there->velocity_bound;
    double s[3], acc_lo, acc_hi, je_lo, je_hi;
    advance(f, j_nom, s);
    acceleration_bounds(there, s[1], &acc_lo, &acc_hi);
    jerk_bounds(there, s[1], s[2], &je_lo, &je_hi);
    if (je_lo <= je_hi) {
        j_lo = py_max(j_lo, je_lo);
        j_hi = py_min(j_hi, je_hi);
        if (j_lo > j_hi)
            j_lo = j_hi = 0.5 * (j_lo + j_hi);
    }
    double hard_lo = py_max(py_max(j_lo, (acc_lo - a) * inv_t), -(v + T * a) * inv_t2);
    double hard_hi = py_min(py_min(j_hi, (acc_hi - a) * inv_t), (cap - v - T * a) * inv_t2);
    hard_hi = py_min(hard_hi, past_end);
    double top = 0.0, top2 = 0.0;
    if (soft) {
        if (lim_top(L, s[0], &top) < 0)
            return -1;
        top = top * (1.0 - 1e-10) - buffer * T;
        if (lim_top(L, s[0] + T * s[1], &top2) < 0)
            return -1;
        top2 = top2 * (1.0 - 1e-10);
    }
    f->conflict = hard_lo > hard_hi;
    if (f->conflict)
        hard_lo = hard_hi = py_min(py_max(0.5 * (hard_lo + hard_hi), j_lo), j_hi);
    double j = j_nom;
    double tiny = 1e-9 * (fabs(j_lo) + fabs(j_hi) + fabs(a) * inv_t);
    int ok = 0;
    for (int it = 0; it < 8; it++) {
        double want;
        advance(f, j, s);
        if (soft) {
            double soft_hi = (top - v - T * a) * inv_t2, soft_lo, lo, hi;
            if (lim_viable(L, s[0], s[1], &lo, &hi) < 0)
                return -1;
            double floor_ = lo <= hi ? py_max(acc_lo, lo) : acc_lo;
            double by_jerk = (top2 - v - 2.0 * T * a - 0.5 * T * T * j_lo) / (1.5 * T * T);
            double by_floor = (top2 - v - 1.5 * T * a - 0.5 * T * floor_) / (T * T);
            soft_hi = py_min(py_min(soft_hi, by_jerk), by_floor);
            if (lo <= hi) {
                if (buffer > 0.0) { /* one period further (the reference's) */
                    double lo2, hi2;
                    if (lim_viable(L, s[0] + T * s[1], s[1] + T * s[2], &lo2, &hi2) < 0)
                        return -1;
                    double b = py_min(buffer, 0.1 * (hi - lo));
                    if (lo2 <= hi2) { /* the buffer where the boundary moves more */
                        double b_lo = lo2 - lo > buffer ? b : 0.0;
                        double b_hi = hi - hi2 > buffer ? b : 0.0;
                        lo = py_max(lo + b_lo, lo2 - T * j_hi);
                        hi = py_min(hi - b_hi, hi2 - T * j_lo);
                    }
                    else {
                        lo = lo + b;
                        hi = hi - b;
                    }
                }
                soft_lo = (lo - a) * inv_t;
                soft_hi = py_min(soft_hi, (hi - a) * inv_t);
            }
            else
                soft_lo = -INFINITY;
            ok = soft_lo <= soft_hi && soft_lo <= hard_hi && soft_hi >= hard_lo;
            want = soft_lo <= soft_hi ? py_min(py_max(j_nom, soft_lo), soft_hi) : soft_hi;
        }
        else {
            ok = 1;
            want = j_nom;
        }
        double j_new = py_min(py_max(want, hard_lo), hard_hi);
        if (fabs(j_new - j) <= tiny) {
            j = j_new;
            break;
        }
        j = j_new;
    }
    *j_out = j;
    *ok_out = ok;
    return 0;
}
