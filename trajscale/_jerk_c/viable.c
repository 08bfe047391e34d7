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
 * viable one each way, which gives the same (lo, hi). Likewise viable_run
 * (the reference's loop over the grid points) computes only the rows the
 * reference reads: a layer's up to its first non-viable row (the rows above
 * are replaced by the top's layer), a fine pass's down to its highest
 * viable row.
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

/* A node's joints, family by family: the live ones' numbers (bound first)
 * and the dead ones' (limit first), in the reference's joint order. */
enum { MAXJ = 64 };
typedef struct {
    Py_ssize_t n_live, n_dead;
    double live[MAXJ][6], dead[MAXJ][6];
} Family;

typedef struct {
    Family tau, acc, jerk, rate;
} Node;

static void
family_read(const double *p, Py_ssize_t n, int col, int width, Family *f)
{
    f->n_live = f->n_dead = 0;
    for (Py_ssize_t k = 0; k < n; k++) {
        const double *r = p + NODE_W * k + col;
        double *dst;
        if (r[0] == 1.0)
            dst = f->live[f->n_live++];
        else if (r[0] == 2.0)
            dst = f->dead[f->n_dead++];
        else
            continue;
        for (int m = 0; m < width - 1; m++)
            dst[m] = r[1 + m];
    }
}

static void
node_read(const double *p, Py_ssize_t n, Node *c)
{
    family_read(p, n, F_TAU, 5, &c->tau);
    family_read(p, n, F_ACC, 3, &c->acc);
    family_read(p, n, F_JERK, 4, &c->jerk);
    family_read(p, n, F_RATE, 7, &c->rate);
}

/* _Node.acceleration(v). */
static void
node_acceleration(const Node *c, double v, double *lo_out, double *hi_out)
{
    double s = v * v, lo = -INFINITY, hi = INFINITY;
    int bad = 0;
    for (Py_ssize_t k = 0; k < c->tau.n_live; k++) {
        const double *r = c->tau.live[k];
        double t = r[1] * s + r[2] + r[3] * v;
        lo = np_max(lo, -r[0] - t);
        hi = np_min(hi, r[0] - t);
    }
    for (Py_ssize_t k = 0; k < c->tau.n_dead; k++) {
        const double *r = c->tau.dead[k];
        bad |= fabs(r[1] * s + r[2] + r[3] * v) > r[0];
    }
    if (bad) {
        lo = INFINITY;
        hi = -INFINITY;
    }
    bad = 0;
    for (Py_ssize_t k = 0; k < c->acc.n_live; k++) {
        const double *r = c->acc.live[k];
        double t = r[1] * s;
        lo = np_max(lo, -r[0] - t);
        hi = np_min(hi, r[0] - t);
    }
    for (Py_ssize_t k = 0; k < c->acc.n_dead; k++) {
        const double *r = c->acc.dead[k];
        bad |= fabs(r[1] * s) > r[0];
    }
    if (bad) {
        lo = INFINITY;
        hi = -INFINITY;
    }
    *lo_out = lo;
    *hi_out = hi;
}

/* A node's jerk bounds at one velocity v, its terms in v computed once:
 * per live jerk joint q (v v), per live rate joint (pa v + pf) and
 * ((pb v + pfp) v + pg) v. */
typedef struct {
    double v, jq[MAXJ], ra[MAXJ], rp[MAXJ];
} AtV;

static void
at_v(const Node *c, double v, AtV *w)
{
    w->v = v;
    for (Py_ssize_t k = 0; k < c->jerk.n_live; k++)
        w->jq[k] = c->jerk.live[k][2] * (v * v);
    for (Py_ssize_t k = 0; k < c->rate.n_live; k++) {
        const double *r = c->rate.live[k];
        w->ra[k] = r[1] * v + r[2];
        w->rp[k] = ((r[3] * v + r[4]) * v + r[5]) * v;
    }
}

/* The dead joints' test of _Node.jerk_bounds(v, a). */
static int
node_jerk_dead(const Node *c, double v, double a, int family)
{
    int bad = 0;
    if (family == 0)
        for (Py_ssize_t k = 0; k < c->jerk.n_dead; k++) {
            const double *r = c->jerk.dead[k];
            bad |= fabs((r[1] * a + r[2] * v * v) * v) > r[0];
        }
    else
        for (Py_ssize_t k = 0; k < c->rate.n_dead; k++) {
            const double *r = c->rate.dead[k];
            double t = (r[1] * v + r[2]) * a + ((r[3] * v + r[4]) * v + r[5]) * v;
            bad |= fabs(t) > r[0];
        }
    return bad;
}

/* _Node.jerk_bounds(w->v, a). */
static void
node_jerk_at(const Node *c, const AtV *w, double a, double *lo_out, double *hi_out)
{
    double v = w->v, lo = -INFINITY, hi = INFINITY;
    for (Py_ssize_t k = 0; k < c->jerk.n_live; k++) {
        const double *r = c->jerk.live[k];
        double t = (r[1] * a + w->jq[k]) * v;
        lo = np_max(lo, -r[0] - t);
        hi = np_min(hi, r[0] - t);
    }
    if (c->jerk.n_dead && node_jerk_dead(c, v, a, 0)) {
        lo = INFINITY;
        hi = -INFINITY;
    }
    for (Py_ssize_t k = 0; k < c->rate.n_live; k++) {
        const double *r = c->rate.live[k];
        double t = w->ra[k] * a + w->rp[k];
        lo = np_max(lo, -r[0] - t);
        hi = np_min(hi, r[0] - t);
    }
    if (c->rate.n_dead && node_jerk_dead(c, v, a, 1)) {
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
    for (Py_ssize_t k = 0; k < c->jerk.n_live; k++) {
        const double *r = c->jerk.live[k];
        double t = (r[1] * a + r[2] * (v * v)) * v;
        lo = np_max(lo, -r[0] - t);
        hi = np_min(hi, r[0] - t);
    }
    if (c->jerk.n_dead && node_jerk_dead(c, v, a, 0)) {
        lo = INFINITY;
        hi = -INFINITY;
    }
    for (Py_ssize_t k = 0; k < c->rate.n_live; k++) {
        const double *r = c->rate.live[k];
        double t = (r[1] * v + r[2]) * a + ((r[3] * v + r[4]) * v + r[5]) * v;
        lo = np_max(lo, -r[0] - t);
        hi = np_min(hi, r[0] - t);
    }
    if (c->rate.n_dead && node_jerk_dead(c, v, a, 1)) {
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
candidate(const Node *c0, const AtV *w0, const Node *c1, const Next *nx, double v,
          double a, double a_floor, double dx, int *ok_out, double *room_out)
{
    double ss = v * v, j_lo, j_hi;
    node_jerk_at(c0, w0, a, &j_lo, &j_hi);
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
    AtV w0;
    at_v(c0, v, &w0);
    Py_ssize_t last = K - 1, k_hi = -1, k_lo = -1;
    double lo, hi;
    if (isfinite(a_hi - a_lo)) { /* a_lo + (a_hi - a_lo) frac: finite, increasing */
        /* Increasing candidates: the viable ones' extremes, scanned for. */
        for (Py_ssize_t k = last; k >= 0 && k_hi < 0; k--) {
            candidate(c0, &w0, c1, nx, v, a[k], a_lo, dx, &ok[k], &room[k]);
            if (ok[k])
                k_hi = k;
        }
        for (Py_ssize_t k = 0; k_hi >= 0 && k <= k_hi && k_lo < 0; k++) {
            if (k < k_hi)
                candidate(c0, &w0, c1, nx, v, a[k], a_lo, dx, &ok[k], &room[k]);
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
            candidate(c0, &w0, c1, nx, v, a[k], a_lo, dx, &ok[k], &room[k]);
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

/* ViableSet._layer: (lo, hi) of R rows at velocities v. scratch: 2 K doubles
 * and K ints. */
static void
layer(const Node *c0, const Node *c1, const Next *nx, const double *v, Py_ssize_t R,
      double cap, double dx, const double *frac, Py_ssize_t K, char *scratch,
      double *lo, double *hi)
{
    double *a = (double *)scratch, *room = a + K;
    int *ok = (int *)(room + K);
    for (Py_ssize_t r = 0; r < R; r++)
        row(c0, c1, nx, v[r], cap, dx, frac, K, a, room, ok, &lo[r], &hi[r]);
}

static inline size_t
scratch_size(Py_ssize_t K)
{
    return (size_t)K * (2 * sizeof(double) + sizeof(int));
}

/* np.interp(x, xp, fp) for n >= 1 increasing xp (NumPy's arr_interp). */
static double
np_interp(double x, const double *xp, const double *fp, Py_ssize_t n)
{
    if (n == 1)
        return fp[0];
    if (x != x)
        return x;
    if (x < xp[0])
        return fp[0];
    if (x > xp[n - 1])
        return fp[n - 1];
    Py_ssize_t j = 0;
    while (j + 1 < n && xp[j + 1] <= x)
        j++;
    if (j == n - 1 || xp[j] == x)
        return fp[j];
    double slope = (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j]);
    double r = slope * (x - xp[j]) + fp[j];
    if (r != r) {
        r = slope * (x - xp[j + 1]) + fp[j + 1];
        if (r != r && fp[j] == fp[j + 1])
            r = fp[j];
    }
    return r;
}

/* np.linspace(start, stop, num) (num >= 2). */
static void
np_linspace(double start, double stop, Py_ssize_t num, double *out)
{
    double div = (double)(num - 1), delta = stop - start, step = delta / div;
    for (Py_ssize_t k = 0; k < num; k++)
        out[k] = (step == 0.0 ? (double)k / div * delta : (double)k * step) + start;
    out[num - 1] = stop;
}

/* ViableSet._run's backward loop over grid points zone - 1 .. 0 (vt, lo, hi
 * hold the end zone's rows from zone on). 0; i + 1 >= 1 where the path
 * cannot be followed at grid point i (lo > hi at rest); -1 on an error. */
static Py_ssize_t
run(const double *packed, Py_ssize_t n, const double *cap, const double *rho,
    Py_ssize_t nr, const double *frac, Py_ssize_t K, Py_ssize_t zone, double dx,
    double *vt, double *lo, double *hi)
{
    enum { FINE = 17 };
    Py_ssize_t R = nr - 1, width = n * NODE_W;
    double *block = PyMem_Malloc(sizeof(double) * (size_t)(6 * nr + 2 * FINE + 2));
    char *scratch = PyMem_Malloc(scratch_size(K));
    Node *nodes = PyMem_Malloc(2 * sizeof(Node));
    Py_ssize_t result = 0;
    if (block == NULL || scratch == NULL || nodes == NULL) {
        PyErr_NoMemory();
        result = -1;
        goto done;
    }
    double *vr = block, *L = vr + nr, *H = L + nr, *L2 = H + nr, *H2 = L2 + nr;
    double *gv = H2 + nr, *fine = gv + nr;
    Node *c0 = &nodes[0], *c1 = &nodes[1];
    for (Py_ssize_t i = zone - 1; i >= 0; i--) {
        node_read(packed + i * width, n, c0);
        node_read(packed + (i + 1) * width, n, c1);
        Next nx = {vt[i + 1], lo + (i + 1) * nr, hi + (i + 1) * nr, R};
        double c = cap[i];
        for (Py_ssize_t r = 0; r < nr; r++)
            vr[r] = rho[r] * c;
        /* The rows up to the first one not viable: those above it are not
         * read (the top's layer replaces them). */
        double *a = (double *)scratch, *room = a + K;
        int *okk = (int *)(room + K);
        Py_ssize_t k = 0;
        for (; k < nr; k++) {
            row(c0, c1, &nx, vr[k], c, dx, frac, K, a, room, okk, &L[k], &H[k]);
            if (!(L[k] <= H[k]))
                break;
        }
        if (k == 0) {
            result = i + 1;
            goto done;
        }
        double top = c;
        if (k < nr) {
            double below = vr[k - 1], above = vr[k];
            double f_lo[FINE], f_hi[FINE];
            for (int pass = 0; pass < 2; pass++) {
                np_linspace(below, above, FINE, fine);
                /* The highest viable row, from the top down. */
                Py_ssize_t j = -1;
                for (Py_ssize_t r = FINE - 1; r >= 0 && j < 0; r--) {
                    row(c0, c1, &nx, fine[r], c, dx, frac, K, a, room, okk, &f_lo[r],
                        &f_hi[r]);
                    if (f_lo[r] <= f_hi[r])
                        j = r;
                }
                if (j < 0) {
                    PyErr_SetString(PyExc_ValueError,
                                    "viable_run: no viable row between two rows");
                    result = -1;
                    goto done;
                }
                below = fine[j];
                above = fine[j + 1 < FINE ? j + 1 : FINE - 1];
            }
            top = below;
            for (Py_ssize_t r = 0; r < nr; r++)
                vr[r] = rho[r] * top;
            layer(c0, c1, &nx, vr, nr, c, dx, frac, K, scratch, L, H);
            Py_ssize_t ng = 0;
            for (Py_ssize_t r = 0; r < nr; r++)
                if (!(L[r] > H[r])) {
                    gv[ng] = vr[r];
                    L2[ng] = L[r];
                    H2[ng] = H[r];
                    ng++;
                }
            if (ng < nr) {
                if (ng == 0) {
                    PyErr_SetString(PyExc_ValueError, "viable_run: no viable row");
                    result = -1;
                    goto done;
                }
                for (Py_ssize_t r = 0; r < nr; r++) {
                    L[r] = np_interp(vr[r], gv, L2, ng);
                    H[r] = np_interp(vr[r], gv, H2, ng);
                }
            }
        }
        vt[i] = top;
        memcpy(lo + i * nr, L, sizeof(double) * (size_t)nr);
        memcpy(hi + i * nr, H, sizeof(double) * (size_t)nr);
    }
done:
    PyMem_Free(block);
    PyMem_Free(scratch);
    PyMem_Free(nodes);
    return result;
}

/* A C-contiguous float64 buffer of ndim dimensions, or -1 with a TypeError. */
static int
get_table(PyObject *obj, int ndim, int nodes, Py_buffer *view, const char *what)
{
    if (PyObject_GetBuffer(obj, view, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) < 0)
        return -1;
    int ok = view->ndim == ndim && view->itemsize == 8 && view->format != NULL &&
             (strcmp(view->format, "d") == 0 || strcmp(view->format, "<d") == 0 ||
              strcmp(view->format, "=d") == 0);
    if (ok && nodes)
        ok = view->shape[ndim - 1] == NODE_W;
    if (!ok) {
        PyBuffer_Release(view);
        PyErr_Format(PyExc_TypeError,
                     "%s: expected a C-contiguous float64 array "
                     "(nodes of shape (n, %d))",
                     what, (int)NODE_W);
        return -1;
    }
    return 0;
}

/* A list of n floats, or NULL with an exception. */
static PyObject *
float_list(const double *p, Py_ssize_t n)
{
    PyObject *list = PyList_New(n);
    for (Py_ssize_t k = 0; list != NULL && k < n; k++) {
        PyObject *f = PyFloat_FromDouble(p[k]);
        if (f == NULL) {
            Py_CLEAR(list);
            break;
        }
        PyList_SET_ITEM(list, k, f);
    }
    return list;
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
        if (get_table(args[got], dims[got], got < 2, &views[got], names[got]) < 0)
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
    if (views[0].shape[0] > MAXJ) {
        PyErr_Format(PyExc_ValueError, "viable_layer: at most %d joints", (int)MAXJ);
        goto done;
    }
    Node c0, c1;
    node_read(views[0].buf, views[0].shape[0], &c0);
    node_read(views[1].buf, views[1].shape[0], &c1);
    Next nx = {top, views[3].buf, views[4].buf, nr - 1};
    const double *v = views[2].buf, *frac = views[5].buf;
    double *out = PyMem_Malloc(sizeof(double) * (size_t)(2 * R + 1));
    char *scratch = PyMem_Malloc(scratch_size(K));
    if (out == NULL || scratch == NULL) {
        PyErr_NoMemory();
        PyMem_Free(out);
        PyMem_Free(scratch);
        goto done;
    }
    layer(&c0, &c1, &nx, v, R, cap, dx, frac, K, scratch, out, out + R);
    PyMem_Free(scratch);
    result = Py_BuildValue("(NN)", float_list(out, R), float_list(out + R, R));
    PyMem_Free(out);
done:
    for (int k = 0; k < got; k++)
        PyBuffer_Release(&views[k]);
    return result;
}

/* viable_run(packed, cap, rho, frac, v_top, lo, hi, zone, dx) -> (v_top, lo,
 * hi) as lists (lo and hi flat), or the int i + 1 where the path cannot be
 * followed at grid point i. */
PyObject *
viable_run(PyObject *mod, PyObject *const *args, Py_ssize_t nargs)
{
    if (nargs != 9) {
        PyErr_SetString(PyExc_TypeError, "viable_run: expected 9 arguments");
        return NULL;
    }
    Py_ssize_t zone = PyLong_AsSsize_t(args[7]);
    double dx = PyFloat_AsDouble(args[8]);
    if (PyErr_Occurred())
        return NULL;
    static const char *names[7] = {"packed", "cap", "rho", "frac", "v_top", "lo", "hi"};
    static const int dims[7] = {3, 1, 1, 1, 1, 2, 2};
    Py_buffer views[7];
    int got = 0;
    for (; got < 7; got++)
        if (get_table(args[got], dims[got], got == 0, &views[got], names[got]) < 0)
            break;
    PyObject *result = NULL;
    double *work = NULL;
    if (got < 7)
        goto done;
    Py_ssize_t m = views[0].shape[0], n = views[0].shape[1], nr = views[2].shape[0];
    Py_ssize_t K = views[3].shape[0];
    int sizes = views[1].shape[0] == m && views[4].shape[0] == m && nr >= 2 && K >= 1 &&
                n <= MAXJ && 1 <= zone && zone < m;
    for (int k = 5; k < 7; k++)
        sizes = sizes && views[k].shape[0] == m && views[k].shape[1] == nr;
    if (!sizes) {
        PyErr_SetString(PyExc_ValueError, "viable_run: array sizes");
        goto done;
    }
    work = PyMem_Malloc(sizeof(double) * (size_t)(m * (2 * nr + 1)));
    if (work == NULL) {
        PyErr_NoMemory();
        goto done;
    }
    double *vt = work, *lo = vt + m, *hi = lo + m * nr;
    memcpy(vt, views[4].buf, sizeof(double) * (size_t)m);
    memcpy(lo, views[5].buf, sizeof(double) * (size_t)(m * nr));
    memcpy(hi, views[6].buf, sizeof(double) * (size_t)(m * nr));
    Py_ssize_t failed = run(views[0].buf, n, views[1].buf, views[2].buf, nr,
                            views[3].buf, K, zone, dx, vt, lo, hi);
    if (failed > 0)
        result = PyLong_FromSsize_t(failed - 1);
    else if (failed == 0)
        result = Py_BuildValue("(NNN)", float_list(vt, m), float_list(lo, m * nr),
                               float_list(hi, m * nr));
done:
    PyMem_Free(work);
    for (int k = 0; k < got; k++)
        PyBuffer_Release(&views[k]);
    return result;
}
