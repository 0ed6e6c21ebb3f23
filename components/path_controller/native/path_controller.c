/* Path-error controller, native edition: see path_controller.h. */
#include "path_controller.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define PI 3.14159265358979323846

/* -- model.py ------------------------------------------------------------------------------ */
PathGains path_gains_triple_pole(double k) {
    PathGains g;
    g.kp = 3.0 * k;
    g.k1 = 3.0 * k * k;
    g.k0 = pow(k, 3);
    return g;
}

int path_gains_is_stable(const PathGains *g) {
    return g->kp > 0.0 && g->k1 > 0.0 && g->k0 > 0.0 && g->kp * g->k1 > g->k0;
}

/* Python's (angle + pi) % (2 pi) - pi: the modulo takes the sign of the divisor */
double wrap_angle(double angle) {
    double a = angle + PI, b = 2.0 * PI;
    double r = fmod(a, b);
    if (r != 0.0 && r < 0.0) r += b;
    if (r == 0.0) r = 0.0; /* Python gives +0.0 for a positive divisor */
    return r - PI;
}

void line_errors(double x, double y, double theta, double line_x, double line_y,
                 double line_heading, double *e_x, double *e_y, double *e_theta) {
    double c = cos(line_heading), s = sin(line_heading);
    double dx = x - line_x, dy = y - line_y;
    *e_x = c * dx + s * dy;
    *e_y = -s * dx + c * dy;
    *e_theta = wrap_angle(theta - line_heading);
}

double cross_track_rate(double v, double e_theta) {
    return v * sin(e_theta);
}

double steering_command(double e_y, double e_y_dot, double v, const PathGains *gains,
                        double wheelbase, double v_min, double alpha_max, double approach_angle,
                        double feed_forward) {
    double v_eff = fabs(v) > v_min ? fabs(v) : v_min; /* Python's max(|v|, v_min) */
    double pull = gains->k0 * e_y; /* k1 times the cross-track rate asked for */
    double limit = gains->k1 * v_eff * sin(approach_angle);
    double alpha_ref;
    if (fabs(pull) > limit) pull = copysign(limit, pull);
    alpha_ref = wheelbase / (gains->kp * v_eff * v_eff) * (-gains->k1 * e_y_dot - pull);
    if (feed_forward != 0.0) /* skipped at 0 so that the line's command is eq. (13) exactly */
        alpha_ref += feed_forward;
    /* Python: max(-alpha_max, min(alpha_max, alpha_ref)) */
    {
        double upper = alpha_max < alpha_ref ? alpha_max : alpha_ref;
        if (alpha_ref != alpha_ref) upper = alpha_max; /* min(a, nan) is a in Python */
        return -alpha_max > upper ? -alpha_max : upper;
    }
}

double curvature_feed_forward(double curvature, double wheelbase) {
    return atan(wheelbase * curvature);
}

double triple_pole_solution(double t, double k, double e_y0, double e_y_dot0, double e_y_ddot0) {
    double c0 = e_y0;
    double c1 = e_y_dot0 + k * c0;
    double c2 = 0.5 * (e_y_ddot0 + 2.0 * k * e_y_dot0 + k * k * c0);
    return (c0 + c1 * t + c2 * t * t) * exp(-k * t);
}

/* -- paths.py ------------------------------------------------------------------------------ */
/* 5-point Gauss-Legendre nodes and weights on [-1, 1]: numpy.polynomial.legendre.leggauss(5),
   to the last bit */
static const double GL_X[5] = {-0.906179845938664, -0.5384693101056831, 0.0, 0.5384693101056831,
                               0.906179845938664};
static const double GL_W[5] = {0.23692688505618928, 0.4786286704993663, 0.5688888888888887,
                               0.4786286704993663, 0.23692688505618928};

void path_line(Path *path, double x0, double y0, double heading) {
    memset(path, 0, sizeof *path);
    path->type = PATH_LINE;
    path->closed = 0;
    path->length = INFINITY;
    path->x0 = x0;
    path->y0 = y0;
    path->heading = heading;
    path->c = cos(heading);
    path->sn = sin(heading);
}

int path_circle(Path *path, double cx, double cy, double radius, int direction, char *msg,
                unsigned long size) {
    if (!(radius > 0.0)) {
        snprintf(msg, size, "radius = %.17g: must be > 0", radius);
        return -1;
    }
    if (direction != 1 && direction != -1) {
        snprintf(msg, size, "direction = %d: must be 1 or -1", direction);
        return -1;
    }
    memset(path, 0, sizeof *path);
    path->type = PATH_CIRCLE;
    path->closed = 1;
    path->cx = cx;
    path->cy = cy;
    path->radius = radius;
    path->direction = direction;
    path->length = 2.0 * PI * radius;
    path->phi0 = -direction * PI / 2.0; /* polar angle of s = 0 about the centre */
    return 0;
}

/* (x, y, x', y', x'', y'') of the curve at parameter u: Lemniscate._curve1 / Spline._curve1 */
static void curve1(const Path *path, double u, double *out) {
    if (path->type == PATH_FIGURE_EIGHT) {
        double a = path->a, m = -path->direction;
        double su = sin(u), cu = cos(u);
        double s2 = sin(2.0 * u), c2 = cos(2.0 * u);
        double d = 1.0 + cu * cu, dd = -2.0 * su * cu, ddd = -2.0 * c2;
        double f = su, df = cu, ddf = -su;
        double g = 0.5 * s2, dg = c2, ddg = -2.0 * s2;
        double x = f / d;
        double dx = (df * d - f * dd) / pow(d, 2);
        double ddx = (ddf * d - f * ddd) / pow(d, 2) - 2.0 * dd * (df * d - f * dd) / pow(d, 3);
        double y = g / d;
        double dy = (dg * d - g * dd) / pow(d, 2);
        double ddy = (ddg * d - g * ddd) / pow(d, 2) - 2.0 * dd * (dg * d - g * dd) / pow(d, 3);
        out[0] = path->cx + a * x;
        out[1] = path->cy + m * a * y;
        out[2] = a * dx;
        out[3] = m * a * dy;
        out[4] = a * ddx;
        out[5] = m * a * ddy;
    } else { /* the natural cubic spline, chord-length knots */
        const PathTables *tb = path->tables;
        const double *t = tb->knots;
        long lo = 0, hi = tb->n_knots, j;
        double h, a, b;
        int axis;
        while (lo < hi) { /* bisect_right */
            long mid = (lo + hi) / 2;
            if (u < t[mid])
                hi = mid;
            else
                lo = mid + 1;
        }
        j = lo - 1;
        if (j < 0) j = 0;
        if (j > tb->n_knots - 2) j = tb->n_knots - 2;
        h = t[j + 1] - t[j];
        a = (t[j + 1] - u) / h;
        b = 1.0 - a;
        for (axis = 0; axis < 2; axis++) {
            const double *p = axis == 0 ? tb->px : tb->py, *m = axis == 0 ? tb->mx : tb->my;
            double p0 = p[j], p1 = p[j + 1], m0 = m[j], m1 = m[j + 1];
            double value = a * p0 + b * p1 + ((pow(a, 3) - a) * m0 + (pow(b, 3) - b) * m1) * h * h / 6.0;
            double slope =
                (p1 - p0) / h + (-(3 * a * a - 1) * m0 + (3 * b * b - 1) * m1) * h / 6.0;
            double curv = a * m0 + b * m1;
            out[axis] = value;
            out[2 + axis] = slope;
            out[4 + axis] = curv;
        }
    }
}

static double speed1(const Path *path, double u) {
    double c[6];
    curve1(path, u, c);
    return hypot(c[2], c[3]);
}

/* _ParametricPath._tabulate: cumulative arc length on the grid u[0..n-1] (already in tables) */
static void tabulate(Path *path, PathTables *tb) {
    long i;
    double c[6];
    tb->s[0] = 0.0;
    for (i = 0; i + 1 < tb->n; i++) {
        double a = tb->u[i], b = tb->u[i + 1];
        double mid = 0.5 * (a + b), half = 0.5 * (b - a), piece = 0.0;
        int q;
        for (q = 0; q < 5; q++) piece += speed1(path, mid + half * GL_X[q]) * GL_W[q];
        tb->s[i + 1] = tb->s[i] + half * piece; /* numpy's cumsum adds in order */
    }
    path->length = tb->s[tb->n - 1];
    for (i = 0; i < tb->n; i++) tb->duds[i] = 1.0 / speed1(path, tb->u[i]);
    curve1(path, tb->u[0], c);
    path->end_theta[0] = atan2(c[3], c[2]);
    curve1(path, tb->u[tb->n - 1], c);
    path->end_theta[1] = atan2(c[3], c[2]);
}

void path_tables_free(PathTables *tables) {
    free(tables->u);
    free(tables->s);
    free(tables->duds);
    free(tables->knots);
    free(tables->px);
    free(tables->py);
    free(tables->mx);
    free(tables->my);
    memset(tables, 0, sizeof *tables);
}

static int alloc_table(PathTables *tb, long n, char *msg, unsigned long size) {
    tb->n = n;
    tb->u = (double *)calloc((size_t)n, sizeof(double));
    tb->s = (double *)calloc((size_t)n, sizeof(double));
    tb->duds = (double *)calloc((size_t)n, sizeof(double));
    if (!tb->u || !tb->s || !tb->duds) {
        snprintf(msg, size, "path table of %ld points: out of memory", n);
        return -1;
    }
    return 0;
}

int path_lemniscate(Path *path, PathTables *tables, double a, double cx, double cy,
                    int direction, char *msg, unsigned long size) {
    long i, n = 2049;
    double step = 2.0 * PI / (double)(n - 1);
    if (!(a > 0.0)) {
        snprintf(msg, size, "lemniscate_a = %.17g: must be > 0", a);
        return -1;
    }
    if (direction != 1 && direction != -1) {
        snprintf(msg, size, "direction = %d: must be 1 or -1", direction);
        return -1;
    }
    memset(path, 0, sizeof *path);
    path->type = PATH_FIGURE_EIGHT;
    path->closed = 1;
    path->a = a;
    path->cx = cx;
    path->cy = cy;
    path->direction = direction;
    path_tables_free(tables);
    if (alloc_table(tables, n, msg, size) != 0) return -1;
    for (i = 0; i < n; i++) tables->u[i] = (double)i * step; /* np.linspace(0, 2 pi, 2049) */
    tables->u[n - 1] = 2.0 * PI;
    path->tables = tables;
    tabulate(path, tables);
    return 0;
}

/* _natural_second_derivatives: the tridiagonal system by elimination (numpy solves it as a
   dense system with pivoting; both are exact to rounding, the matrix is diagonally dominant) */
static void natural_second_derivatives(const double *t, const double *p, long n, double *m) {
    long i;
    double *diag, *rhs;
    for (i = 0; i < n; i++) m[i] = 0.0;
    if (n < 3) return; /* two points: a straight segment */
    diag = (double *)malloc((size_t)(n - 2) * sizeof(double));
    rhs = (double *)malloc((size_t)(n - 2) * sizeof(double));
    if (!diag || !rhs) {
        free(diag);
        free(rhs);
        return;
    }
    for (i = 0; i < n - 2; i++) {
        double h0 = t[i + 1] - t[i], h1 = t[i + 2] - t[i + 1];
        diag[i] = 2.0 * (h0 + h1);
        rhs[i] = 6.0 * ((p[i + 2] - p[i + 1]) / h1 - (p[i + 1] - p[i]) / h0);
    }
    for (i = 1; i < n - 2; i++) { /* sub-diagonal a[i][i-1] = h[i], super a[i-1][i] = h[i] */
        double h = t[i + 1] - t[i];
        double f = h / diag[i - 1];
        diag[i] -= f * h;
        rhs[i] -= f * rhs[i - 1];
    }
    m[n - 2] = rhs[n - 3] / diag[n - 3];
    for (i = n - 4; i >= 0; i--) {
        double h = t[i + 2] - t[i + 1];
        m[i + 1] = (rhs[i] - h * m[i + 2]) / diag[i];
    }
    free(diag);
    free(rhs);
}

static void on_curve1(const Path *path, double s, double *x, double *y, double *theta,
                      double *k);

int path_spline(Path *path, PathTables *tables, const double *xy, long n, char *msg,
                unsigned long size) {
    long i, total = 0, at = 0;
    long *counts;
    double worst = INFINITY;
    long worst_at = 0;
    double dummy_theta, dummy_k;
    if (n < 2) {
        snprintf(msg, size, "waypoints: need at least two (x, y) points");
        return -1;
    }
    for (i = 0; i < 2 * n; i++)
        if (!isfinite(xy[i])) {
            snprintf(msg, size, "waypoints: all coordinates must be finite");
            return -1;
        }
    for (i = 0; i + 1 < n; i++) {
        double chord = hypot(xy[2 * i + 2] - xy[2 * i], xy[2 * i + 3] - xy[2 * i + 1]);
        if (chord < worst) {
            worst = chord;
            worst_at = i;
        }
    }
    if (worst < 1e-9) {
        snprintf(msg, size, "waypoints %ld and %ld coincide", worst_at + 1, worst_at + 2);
        return -1;
    }
    memset(path, 0, sizeof *path);
    path->type = PATH_SPLINE;
    path->closed = 0;
    path_tables_free(tables);
    tables->n_knots = n;
    tables->knots = (double *)calloc((size_t)n, sizeof(double));
    tables->px = (double *)calloc((size_t)n, sizeof(double));
    tables->py = (double *)calloc((size_t)n, sizeof(double));
    tables->mx = (double *)calloc((size_t)n, sizeof(double));
    tables->my = (double *)calloc((size_t)n, sizeof(double));
    counts = (long *)calloc((size_t)n, sizeof(long));
    if (!tables->knots || !tables->px || !tables->py || !tables->mx || !tables->my || !counts) {
        free(counts);
        snprintf(msg, size, "waypoints: out of memory");
        return -1;
    }
    for (i = 0; i < n; i++) {
        tables->px[i] = xy[2 * i];
        tables->py[i] = xy[2 * i + 1];
    }
    tables->knots[0] = 0.0;
    for (i = 0; i + 1 < n; i++) {
        double chord = hypot(xy[2 * i + 2] - xy[2 * i], xy[2 * i + 3] - xy[2 * i + 1]);
        double cells = ceil(chord / TABLE_SPACING);
        tables->knots[i + 1] = tables->knots[i] + chord; /* cumsum */
        counts[i] = cells > 64.0 ? (long)cells : 64;
        total += counts[i];
    }
    natural_second_derivatives(tables->knots, tables->px, n, tables->mx);
    natural_second_derivatives(tables->knots, tables->py, n, tables->my);
    if (alloc_table(tables, total + 1, msg, size) != 0) {
        free(counts);
        return -1;
    }
    for (i = 0; i + 1 < n; i++) { /* np.linspace(a, b, count, endpoint=False) per segment */
        double a = tables->knots[i], b = tables->knots[i + 1];
        double step = (b - a) / (double)counts[i];
        long j;
        for (j = 0; j < counts[i]; j++) tables->u[at++] = (double)j * step + a;
    }
    tables->u[at] = tables->knots[n - 1];
    free(counts);
    path->tables = tables;
    tabulate(path, tables);
    on_curve1(path, 0.0, &path->end_x[0], &path->end_y[0], &dummy_theta, &dummy_k);
    on_curve1(path, path->length, &path->end_x[1], &path->end_y[1], &dummy_theta, &dummy_k);
    return 0;
}

/* _ParametricPath._on_curve1: s -> u by the table's cubic Hermite interpolation, then the
   exact curve there */
static void on_curve1(const Path *path, double s, double *x, double *y, double *theta,
                      double *k) {
    const PathTables *tb = path->tables;
    long lo = 0, hi = tb->n, j;
    double s0, h, t, t2, t3, u, c[6], speed2;
    while (lo < hi) { /* bisect_right */
        long mid = (lo + hi) / 2;
        if (s < tb->s[mid])
            hi = mid;
        else
            lo = mid + 1;
    }
    j = lo - 1;
    if (j < 0) j = 0;
    if (j > tb->n - 2) j = tb->n - 2;
    s0 = tb->s[j];
    h = tb->s[j + 1] - tb->s[j];
    t = (s - s0) / h;
    t2 = t * t;
    t3 = t * t * t;
    u = (2 * t3 - 3 * t2 + 1) * tb->u[j] + (t3 - 2 * t2 + t) * h * tb->duds[j] +
        (-2 * t3 + 3 * t2) * tb->u[j + 1] + (t3 - t2) * h * tb->duds[j + 1];
    curve1(path, u, c);
    speed2 = c[2] * c[2] + c[3] * c[3];
    *x = c[0];
    *y = c[1];
    *theta = atan2(c[3], c[2]);
    *k = (c[2] * c[5] - c[3] * c[4]) / pow(speed2, 1.5);
}

static double py_mod_positive(double a, double b) { /* Python's a % b for b > 0 */
    double r = fmod(a, b);
    if (r < 0.0) r += b;
    if (r == 0.0) r = 0.0;
    return r;
}

PathPoint path_point(const Path *path, double s) {
    PathPoint p;
    p.s = s;
    if (path->type == PATH_CIRCLE) {
        double phi = path->phi0 + path->direction * s / path->radius;
        p.x = path->cx + path->radius * cos(phi);
        p.y = path->cy + path->radius * sin(phi);
        p.theta = phi + path->direction * PI / 2.0;
        p.k = path->direction / path->radius;
    } else if (path->type == PATH_FIGURE_EIGHT) {
        on_curve1(path, py_mod_positive(s, path->length), &p.x, &p.y, &p.theta, &p.k);
    } else if (path->type == PATH_SPLINE) {
        if (s < 0.0 || s > path->length) { /* straight on beyond the ends */
            int end = s < 0.0 ? 0 : 1;
            double th = path->end_theta[end];
            double over = s < 0.0 ? s : s - path->length;
            p.x = path->end_x[end] + over * cos(th);
            p.y = path->end_y[end] + over * sin(th);
            p.theta = th;
            p.k = 0.0;
        } else {
            on_curve1(path, s, &p.x, &p.y, &p.theta, &p.k);
        }
    } else {
        p.x = path->x0 + s * path->c;
        p.y = path->y0 + s * path->sn;
        p.theta = path->heading;
        p.k = 0.0;
    }
    return p;
}

/* Path._refine: Newton on (P - c(s)) . t(s) = 0 in (lo, hi); returns 0 on success */
static int refine(const Path *path, double x, double y, double *s, double lo, double hi) {
    int it;
    for (it = 0; it < 12; it++) {
        PathPoint p = path_point(path, *s);
        double dx = x - p.x, dy = y - p.y;
        double c = cos(p.theta), sn = sin(p.theta);
        double along = dx * c + dy * sn;
        double slope = 1.0 - p.k * (-dx * sn + dy * c);
        double step;
        if (slope <= 1e-6) return -1;
        step = along / slope;
        *s += step;
        if (!(lo < *s && *s < hi)) return -1;
        if (fabs(step) < 1e-11) return 0;
    }
    return -1;
}

/* Path._evaluate at one arc length, as the vectorized numpy version computes it */
static PathPoint evaluate1(const Path *path, double s) {
    if (path->type == PATH_SPLINE) {
        PathPoint p;
        double inside = s < 0.0 ? 0.0 : (s > path->length ? path->length : s);
        p.s = s;
        on_curve1(path, inside, &p.x, &p.y, &p.theta, &p.k);
        if (s < 0.0 || s > path->length) {
            int end = s < 0.0 ? 0 : 1;
            double th = path->end_theta[end];
            double over = s < 0.0 ? s : s - path->length;
            p.x = p.x + over * cos(th);
            p.y = p.y + over * sin(th);
            p.theta = th;
            p.k = 0.0;
        }
        return p;
    }
    return path_point(path, s);
}

PathPoint path_project(const Path *path, double x, double y, int has_guess, double s_guess,
                       double heading) {
    double s, lo, hi, step, best = 0.0, best_cost = INFINITY;
    long n, i;
    if (path->type == PATH_CIRCLE) {
        /* closed form: the polar angle about the centre, unwrapped to lie nearest s_guess */
        double phi = atan2(y - path->cy, x - path->cx);
        double ref;
        s = path->direction * (phi - path->phi0) * path->radius;
        ref = has_guess ? s_guess : 0.5 * path->length;
        s += path->length * nearbyint((ref - s) / path->length); /* round half to even */
        if (!has_guess) s = py_mod_positive(s, path->length);
        return path_point(path, s);
    }
    if (path->type == PATH_LINE) {
        s = path->c * (x - path->x0) + path->sn * (y - path->y0);
        return path_point(path, s);
    }
    if (has_guess) {
        /* local search: Newton from the previous arc length, sampling the window if it fails */
        lo = s_guess - SEARCH_WINDOW;
        hi = s_guess + SEARCH_WINDOW;
        s = s_guess;
        if (refine(path, x, y, &s, lo, hi) == 0) return path_point(path, s);
    } else if (path->closed) {
        lo = 0.0;
        hi = path->length;
    } else {
        lo = -SEARCH_WINDOW;
        hi = path->length + SEARCH_WINDOW;
    }
    n = (long)ceil((hi - lo) / SEARCH_SPACING);
    if (n < 8) n = 8;
    n += 1;
    step = (hi - lo) / (double)(n - 1);
    for (i = 0; i < n; i++) { /* np.linspace(lo, hi, n), np.argmin of the cost (first) */
        double si = i == n - 1 ? hi : (double)i * step + lo;
        PathPoint p = evaluate1(path, si);
        double cost = pow(p.x - x, 2) + pow(p.y - y, 2);
        if (!has_guess) {
            double mismatch = 1.0 - cos(p.theta - heading); /* 0 when heading along the path */
            cost = cost + pow(HEADING_WEIGHT * mismatch, 2);
        }
        if (cost < best_cost) {
            best_cost = cost;
            best = si;
        }
    }
    s = best;
    if (refine(path, x, y, &s, lo, hi) != 0) s = best;
    return path_point(path, s);
}

double stop_speed(const Path *path, double s, double v_cruise, double deceleration) {
    double remaining, braking;
    if (path->closed || !isfinite(path->length)) return v_cruise;
    remaining = path->length - s;
    if (remaining <= 0.0) return 0.0;
    braking = sqrt(2.0 * deceleration * remaining);
    return v_cruise < braking ? v_cruise : braking;
}

double lateral_error(const PathPoint *point, double x, double y) {
    return -sin(point->theta) * (x - point->x) + cos(point->theta) * (y - point->y);
}

/* -- waypoints ------------------------------------------------------------------------------ */
static int parse_number(const char *text, double *value) {
    char *end;
    *value = strtod(text, &end);
    return end != text && *end == '\0';
}

int parse_waypoints(const char *text, double **xy, long *n, char *msg, unsigned long size) {
    /* "x1 y1; x2 y2; ..." or one "x, y" / "x y" pair per line; '#' comments; a header line */
    size_t len = strlen(text);
    char *copy = (char *)malloc(len + 1), *line, *next_line;
    long capacity = 16, count = 0;
    double *points = (double *)malloc((size_t)capacity * 2 * sizeof(double));
    int first = 1;
    if (!copy || !points) {
        free(copy);
        free(points);
        snprintf(msg, size, "waypoints: out of memory");
        return -1;
    }
    memcpy(copy, text, len + 1);
    for (line = copy; line; line = next_line) {
        char *item, *next_item;
        next_line = strpbrk(line, "\r\n");
        if (next_line) *next_line++ = '\0';
        for (item = line; item; item = next_item) {
            char *hash, *field, text_of_item[256];
            double values[2];
            int k = 0, numeric = 1;
            size_t t0, t1;
            next_item = strchr(item, ';');
            if (next_item) *next_item++ = '\0';
            hash = strchr(item, '#');
            if (hash) *hash = '\0';
            /* the stripped item, for messages (Python: item.strip()) */
            for (t0 = 0; item[t0] == ' ' || item[t0] == '\t'; t0++) continue;
            for (t1 = strlen(item); t1 > t0 && (item[t1 - 1] == ' ' || item[t1 - 1] == '\t');
                 t1--)
                continue;
            snprintf(text_of_item, sizeof text_of_item, "%.*s", (int)(t1 - t0), item + t0);
            for (field = item; *field; field++)
                if (*field == ',') *field = ' ';
            for (field = strtok(item, " \t\f\v"); field; field = strtok(NULL, " \t\f\v")) {
                double v;
                if (!parse_number(field, &v)) numeric = 0;
                if (k < 2) values[k] = v;
                k++;
            }
            if (k == 0) continue;
            if (!numeric) {
                if (first) {
                    first = 0;
                    continue; /* a header line such as "x,y" */
                }
                snprintf(msg, size, "waypoint '%s': expected two numbers 'x y'", text_of_item);
                free(copy);
                free(points);
                return -1;
            }
            first = 0;
            if (k != 2) {
                snprintf(msg, size, "waypoint '%s': expected two numbers 'x y'", text_of_item);
                free(copy);
                free(points);
                return -1;
            }
            if (count == capacity) {
                double *bigger;
                capacity *= 2;
                bigger = (double *)realloc(points, (size_t)capacity * 2 * sizeof(double));
                if (!bigger) {
                    free(copy);
                    free(points);
                    snprintf(msg, size, "waypoints: out of memory");
                    return -1;
                }
                points = bigger;
            }
            points[2 * count] = values[0];
            points[2 * count + 1] = values[1];
            count++;
        }
    }
    free(copy);
    *xy = points;
    *n = count;
    return 0;
}

int read_waypoints(const char *file, double **xy, long *n, char *msg, unsigned long size) {
    FILE *f = fopen(file, "rb");
    char *text;
    long length;
    int status;
    if (!f) {
        snprintf(msg, size, "waypoints_file '%s': cannot read it (%s)", file, strerror(errno));
        return -1;
    }
    fseek(f, 0, SEEK_END);
    length = ftell(f);
    fseek(f, 0, SEEK_SET);
    text = (char *)malloc(length > 0 ? (size_t)length + 1 : 1);
    if (!text) {
        fclose(f);
        snprintf(msg, size, "waypoints_file '%s': out of memory", file);
        return -1;
    }
    length = (long)fread(text, 1, length > 0 ? (size_t)length : 0, f);
    text[length > 0 ? length : 0] = '\0';
    fclose(f);
    status = parse_waypoints(text, xy, n, msg, size);
    free(text);
    return status;
}
