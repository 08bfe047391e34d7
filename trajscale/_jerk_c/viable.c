/* viable_layer: one layer of the viable-set programme, compiled.
 *
 * Transcribes trajscale.viability.ViableSet._layer (the reference) with the
 * node bounds it evaluates (trajscale.pathlimits._Node.acceleration and
 * .jerk_bounds) and its helpers _next_interval, _stays_forward and
 * _stops_within, element for element, with NumPy's semantics where they
 * differ from C's: maximum, minimum and clip propagate NaN, nan_to_num maps
 * the infinities to the largest floats. Every candidate's value is the
 * reference's; the row's result reads only the lowest and highest viable
 * candidates and their neighbours, so where the candidates are finite (and
 * hence increasing) the row is scanned from both ends and stops at the first
 * viable one each way, which gives the same (lo, hi).
 *
 * The nodes arrive packed by trajscale.viability.pack_nodes: per joint 19
 * numbers, four families (torque, acceleration, jerk, torque rate), each a
 * kind (0 no limit, 1 live: then the bound L = limit / |coef| and the ratios
 * drift / coef; 2 dead: then the limit and the raw drifts).
 */
#include <float.h>

#include "jerk.h"

enum { NODE_W = 19, F_TAU = 0, F_ACC = 5, F_JERK = 8, F_RATE = 12 };

static const double BIG = 1e300;

static inline double
np_max(double a, double b)
{
    return (a >= b || a != a) ? a : b;
}

static inline double
np_min(double a, double b)
{
    return (a <= b || a != a) ? a : b;
}

/* np.clip(x, lo, hi) for floats: min(max(x, lo), hi), NaN first. */
static inline double
np_clip(double x, double lo, double hi)
{
    double m = x != x ? x : (x > lo ? x : lo);
    return m != m ? m : (m < hi ? m : hi);
}

/* np.nan_to_num(x, nan=nan_value). */
static inline double
nan_to_num(double x, double nan_value)
{
    if (x != x)
        return nan_value;
    if (x == INFINITY)
        return DBL_MAX;
    if (x == -INFINITY)
        return -DBL_MAX;
    return x;
}

typedef struct {
    const double *p; /* (n, NODE_W) */
    Py_ssize_t n;
} Node;

/* _Node.acceleration(v). */
static void
node_acceleration(const Node *c, double v, double *lo_out, double *hi_out)
{
    double s = v * v, lo = -INFINITY, hi = INFINITY;
    int bad = 0;
    for (Py_ssize_t k = 0; k < c->n; k++) {
        const double *r = c->p + NODE_W * k + F_TAU;
        if (r[0] == 1.0) {
            double t = r[2] * s + r[3] + r[4] * v;
            lo = np_max(lo, -r[1] - t);
            hi = np_min(hi, r[1] - t);
        }
        else if (r[0] == 2.0)
            bad |= fabs(r[2] * s + r[3] + r[4] * v) > r[1];
    }
    if (bad) {
        lo = INFINITY;
        hi = -INFINITY;
    }
    bad = 0;
    for (Py_ssize_t k = 0; k < c->n; k++) {
        const double *r = c->p + NODE_W * k + F_ACC;
        if (r[0] == 1.0) {
            double t = r[2] * s;
            lo = np_max(lo, -r[1] - t);
            hi = np_min(hi, r[1] - t);
        }
        else if (r[0] == 2.0)
            bad |= fabs(r[2] * s) > r[1];
    }
    if (bad) {
        lo = INFINITY;
        hi = -INFINITY;
    }
    *lo_out = lo;
    *hi_out = hi;
}

/* _Node.jerk_bounds(v, a). */
static void
node_jerk(const Node *c, double v, double a, double *lo_out, double *hi_out)
{
    double lo = -INFINITY, hi = INFINITY;
    int bad = 0;
    for (Py_ssize_t k = 0; k < c->n; k++) {
        const double *r = c->p + NODE_W * k + F_JERK;
        if (r[0] == 1.0) {
            double t = (r[2] * a + r[3] * (v * v)) * v;
            lo = np_max(lo, -r[1] - t);
            hi = np_min(hi, r[1] - t);
        }
        else if (r[0] == 2.0)
            bad |= fabs((r[2] * a + r[3] * v * v) * v) > r[1];
    }
    if (bad) {
        lo = INFINITY;
        hi = -INFINITY;
    }
    bad = 0;
    for (Py_ssize_t k = 0; k < c->n; k++) {
        const double *r = c->p + NODE_W * k + F_RATE;
        if (r[0] == 0.0)
            continue;
        double t = (r[2] * v + r[3]) * a + ((r[4] * v + r[5]) * v + r[6]) * v;
        if (r[0] == 1.0) {
            lo = np_max(lo, -r[1] - t);
            hi = np_min(hi, r[1] - t);
        }
        else
            bad |= fabs(t) > r[1];
    }
    if (bad) {
        lo = INFINITY;
        hi = -INFINITY;
    }
    *lo_out = lo;
    *hi_out = hi;
}

/* The next grid point's (v_top, lo, hi) rows. */
typedef struct {
    double top;
    const double *lo, *hi;
    Py_ssize_t rows; /* lo and hi hold rows + 1 */
} Next;

/* _next_interval(vp, nxt). */
static void
next_interval(const Next *nx, double vp, double *lo_out, double *hi_out)
{
    if (nx->top <= 0.0) {
        int zero = vp <= 1e-12;
        *lo_out = zero ? 0.0 : BIG;
        *hi_out = zero ? 0.0 : -BIG;
        return;
    }
    double r = (double)nx->rows * (1.0 - sqrt(np_clip(1.0 - vp / nx->top, 0.0, 1.0)));
    /* r.astype(int) clipped to [0, rows - 1]: r is in [0, rows] or NaN (whose
     * conversion is clipped to 0). */
    Py_ssize_t k = r == r ? (Py_ssize_t)r : 0;
    if (k > nx->rows - 1)
        k = nx->rows - 1;
    if (k < 0)
        k = 0;
    double u = r - (double)k;
    double lo_v = nx->lo[k] + u * (nx->lo[k + 1] - nx->lo[k]);
    double hi_v = nx->hi[k] + u * (nx->hi[k + 1] - nx->hi[k]);
    int above = vp > nx->top * (1.0 + 1e-12);
    *lo_out = above ? BIG : lo_v;
    *hi_out = above ? -BIG : hi_v;
}

/* _stays_forward(s, a, ap, dx). */
static inline int
stays_forward(double s, double a, double ap, double dx)
{
    double w = (ap - a) / dx;
    double xi = w > 0.0 ? -a / w : -1.0;
    int inside = xi > 0.0 && xi < dx;
    return !inside || s + a * xi >= -1e-12 * (s + 1.0);
}

/* _stops_within(v, a, j_lo, j_hi, a_floor, dx). */
static int
stops_within(double v, double a, double j_lo, double j_hi, double a_floor, double dx)
{
    double jd = np_max(-j_lo, 1e-300), ju = np_max(j_hi, 1e-300);
    double a_min = -sqrt((v + a * a / (2.0 * jd)) / (0.5 / jd + 0.5 / ju));
    if (!(a_min <= a && a_min >= a_floor && j_lo < 0.0 && j_hi > 0.0))
        return 0;
    double t1 = (a - a_min) / jd;
    double d1 = v * t1 + 0.5 * a * t1 * t1 - jd * pow(t1, 3.0) / 6.0;
    double v1 = v + 0.5 * (a + a_min) * t1;
    double t2 = -a_min / ju;
    double d2 = v1 * t2 + 0.5 * a_min * t2 * t2 + ju * pow(t2, 3.0) / 6.0;
    return d1 + d2 <= dx && v >= 0.0;
}

/* One candidate (v, a) of a row: whether it is viable, and its room
 * (nan_to_num(upper - lower)). */
static void
candidate(const Node *c0, const Node *c1, const Next *nx, double v, double a,
          double a_floor, double dx, int *ok_out, double *room_out)
{
    double ss = v * v, j_lo, j_hi;
    node_jerk(c0, v, a, &j_lo, &j_hi);
    double start_lo = v > 0.0 ? a + j_lo * dx / v : -INFINITY;
    double start_hi = v > 0.0 ? a + j_hi * dx / v : INFINITY;
    double ap = a, sp = 0.0, lower = 0.0, upper = 0.0;
    for (int it = 0; it < 2; it++) {
        sp = ss + 2.0 * dx * 0.5 * (a + ap);
        double vp = sqrt(np_max(sp, 0.0)), n_lo, n_hi, e_lo, e_hi;
        next_interval(nx, vp, &n_lo, &n_hi);
        node_jerk(c1, vp, ap, &e_lo, &e_hi);
        double end_lo = vp > 0.0 ? a + e_lo * dx / vp : -INFINITY;
        double end_hi = vp > 0.0 ? a + e_hi * dx / vp : INFINITY;
        lower = np_max(np_max(start_lo, end_lo), n_lo);
        upper = np_min(np_min(start_hi, end_hi), n_hi);
        ap = np_clip(a, lower, np_max(lower, upper));
    }
    double tol = 1e-9 * (fabs(a) + fabs(ap) + 1.0);
    int ok = lower <= upper + tol && sp >= -1e-12 * (ss + 1.0) &&
             stays_forward(ss, a, ap, dx);
    if (!ok)
        ok = stops_within(v, a, j_lo, j_hi, a_floor, dx);
    *ok_out = ok;
    double room = upper - lower;
    *room_out = room != room ? -1.0
                : room == INFINITY ? 1e300
                : room == -INFINITY ? -1e300
                                    : room;
}

/* The edge interpolation of the reference, at k and its neighbour nk. */
static inline double
edge(const double *a, const int *ok, const double *room, Py_ssize_t k, Py_ssize_t nk,
     double value)
{
    if (!(ok[k] && !ok[nk] && nk != k))
        return value;
    double r0 = room[k], r1 = room[nk];
    if (!(r0 >= 0.0 && r1 < 0.0 && r0 < 1e299 && r1 > -1e299))
        return value;
    double w = r0 / (r0 - r1);
    return a[k] + w * (a[nk] - a[k]);
}

/* One row: (lo, hi) at velocity v. scratch: 2 K doubles and K ints. */
static void
row(const Node *c0, const Node *c1, const Next *nx, double v, double cap, double dx,
    const double *frac, Py_ssize_t K, double *a, double *room, int *ok, double *lo_out,
    double *hi_out)
{
    double a_lo, a_hi, j0_lo, j0_hi;
    node_acceleration(c0, v, &a_lo, &a_hi);
    int rows_ok = a_lo <= a_hi;
    if (!rows_ok) {
        *lo_out = BIG; /* every candidate is refused */
        *hi_out = -BIG;
        return;
    }
    node_jerk(c0, v, 0.0, &j0_lo, &j0_hi);
    double room_up = sqrt(8.0 * np_max(-j0_lo, 0.0) * np_max(cap - v, 0.0));
    double room_down = sqrt(8.0 * np_max(j0_hi, 0.0) * np_max(v, 0.0));
    double span_lo = np_max(a_lo, nan_to_num(-room_down, -INFINITY));
    double span_hi = np_min(a_hi, nan_to_num(room_up, INFINITY));
    if (span_lo <= span_hi) {
        a_lo = span_lo;
        a_hi = span_hi;
    }
    for (Py_ssize_t k = 0; k < K; k++)
        a[k] = a_lo + (a_hi - a_lo) * frac[k];
    Py_ssize_t last = K - 1, k_hi = -1, k_lo = -1;
    double lo, hi;
    if (isfinite(a_lo) && isfinite(a_hi)) {
        /* Increasing candidates: the viable ones' extremes, scanned for. */
        for (Py_ssize_t k = last; k >= 0 && k_hi < 0; k--) {
            candidate(c0, c1, nx, v, a[k], a_lo, dx, &ok[k], &room[k]);
            if (ok[k])
                k_hi = k;
        }
        for (Py_ssize_t k = 0; k_hi >= 0 && k <= k_hi && k_lo < 0; k++) {
            if (k < k_hi)
                candidate(c0, c1, nx, v, a[k], a_lo, dx, &ok[k], &room[k]);
            if (ok[k])
                k_lo = k;
        }
        lo = k_lo < 0 ? BIG : a[k_lo];
        hi = k_hi < 0 ? -BIG : a[k_hi];
    }
    else {
        lo = BIG;
        hi = -BIG;
        for (Py_ssize_t k = 0; k < K; k++) {
            candidate(c0, c1, nx, v, a[k], a_lo, dx, &ok[k], &room[k]);
            lo = np_min(lo, ok[k] ? a[k] : BIG);
            hi = np_max(hi, ok[k] ? a[k] : -BIG);
            if (ok[k]) {
                if (k_lo < 0)
                    k_lo = k;
                k_hi = k;
            }
        }
    }
    if (k_hi < 0) { /* nothing viable: no edge either */
        *lo_out = lo;
        *hi_out = hi;
        return;
    }
    *hi_out = edge(a, ok, room, k_hi, k_hi + 1 > last ? last : k_hi + 1, hi);
    *lo_out = edge(a, ok, room, k_lo, k_lo - 1 < 0 ? 0 : k_lo - 1, lo);
}

/* A C-contiguous float64 buffer of ndim dimensions, or -1 with a TypeError. */
static int
get_table(PyObject *obj, int ndim, Py_buffer *view, const char *what)
{
    if (PyObject_GetBuffer(obj, view, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) < 0)
        return -1;
    int ok = view->ndim == ndim && view->itemsize == 8 && view->format != NULL &&
             (strcmp(view->format, "d") == 0 || strcmp(view->format, "<d") == 0 ||
              strcmp(view->format, "=d") == 0);
    if (ok && ndim == 2)
        ok = view->shape[1] == NODE_W;
    if (!ok) {
        PyBuffer_Release(view);
        PyErr_Format(PyExc_TypeError,
                     "viable_layer: %s: expected a C-contiguous float64 array "
                     "(nodes of shape (n, %d))",
                     what, (int)NODE_W);
        return -1;
    }
    return 0;
}

/* viable_layer(node, node_next, v, next_lo, next_hi, frac, next_top, cap, dx)
 * -> (lo, hi) as lists of floats. */
PyObject *
viable_layer(PyObject *mod, PyObject *const *args, Py_ssize_t nargs)
{
    if (nargs != 9) {
        PyErr_SetString(PyExc_TypeError, "viable_layer: expected 9 arguments");
        return NULL;
    }
    double top = PyFloat_AsDouble(args[6]), cap = PyFloat_AsDouble(args[7]),
           dx = PyFloat_AsDouble(args[8]);
    if (PyErr_Occurred())
        return NULL;
    static const char *names[6] = {"node", "node_next", "v", "next_lo", "next_hi",
                                   "frac"};
    static const int dims[6] = {2, 2, 1, 1, 1, 1};
    Py_buffer views[6];
    int got = 0;
    for (; got < 6; got++)
        if (get_table(args[got], dims[got], &views[got], names[got]) < 0)
            break;
    PyObject *result = NULL;
    if (got < 6)
        goto done;
    Py_ssize_t R = views[2].shape[0], K = views[5].shape[0];
    Py_ssize_t nr = views[3].shape[0];
    if (views[0].shape[0] != views[1].shape[0] || views[4].shape[0] != nr || nr < 2 ||
        K < 1) {
        PyErr_SetString(PyExc_ValueError, "viable_layer: array sizes");
        goto done;
    }
    Node c0 = {views[0].buf, views[0].shape[0]}, c1 = {views[1].buf, views[1].shape[0]};
    Next nx = {top, views[3].buf, views[4].buf, nr - 1};
    const double *v = views[2].buf, *frac = views[5].buf;
    double *scratch = PyMem_Malloc((size_t)K * (2 * sizeof(double) + sizeof(int)));
    PyObject *lo = PyList_New(R), *hi = PyList_New(R);
    if (scratch == NULL || lo == NULL || hi == NULL) {
        if (scratch == NULL)
            PyErr_NoMemory();
        Py_XDECREF(lo);
        Py_XDECREF(hi);
        PyMem_Free(scratch);
        goto done;
    }
    double *a = scratch, *room = scratch + K;
    int *ok = (int *)(scratch + 2 * K);
    for (Py_ssize_t r = 0; r < R; r++) {
        double l, h;
        row(&c0, &c1, &nx, v[r], cap, dx, frac, K, a, room, ok, &l, &h);
        PyObject *fl = PyFloat_FromDouble(l), *fh = PyFloat_FromDouble(h);
        if (fl == NULL || fh == NULL) {
            Py_XDECREF(fl);
            Py_XDECREF(fh);
            Py_DECREF(lo);
            Py_DECREF(hi);
            PyMem_Free(scratch);
            goto done;
        }
        PyList_SET_ITEM(lo, r, fl);
        PyList_SET_ITEM(hi, r, fh);
    }
    PyMem_Free(scratch);
    result = PyTuple_Pack(2, lo, hi);
    Py_DECREF(lo);
    Py_DECREF(hi);
done:
    for (int k = 0; k < got; k++)
        PyBuffer_Release(&views[k]);
    return result;
}
