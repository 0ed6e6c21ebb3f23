/* Path-error controller, native edition: see path_controller.h. */
#include "path_controller.h"

#include <math.h>
#include <stdio.h>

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
void path_line(Path *path, double x0, double y0, double heading) {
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

PathPoint path_point(const Path *path, double s) {
    PathPoint p;
    p.s = s;
    if (path->type == PATH_CIRCLE) {
        double phi = path->phi0 + path->direction * s / path->radius;
        p.x = path->cx + path->radius * cos(phi);
        p.y = path->cy + path->radius * sin(phi);
        p.theta = phi + path->direction * PI / 2.0;
        p.k = path->direction / path->radius;
    } else {
        p.x = path->x0 + s * path->c;
        p.y = path->y0 + s * path->sn;
        p.theta = path->heading;
        p.k = 0.0;
    }
    return p;
}

PathPoint path_project(const Path *path, double x, double y, int has_guess, double s_guess) {
    double s;
    if (path->type == PATH_CIRCLE) {
        /* closed form: the polar angle about the centre, unwrapped to lie nearest s_guess */
        double phi = atan2(y - path->cy, x - path->cx);
        double ref;
        s = path->direction * (phi - path->phi0) * path->radius;
        ref = has_guess ? s_guess : 0.5 * path->length;
        s += path->length * nearbyint((ref - s) / path->length); /* round half to even */
        if (!has_guess) {
            double r = fmod(s, path->length);
            if (r < 0.0) r += path->length;
            s = r;
        }
        return path_point(path, s);
    }
    s = path->c * (x - path->x0) + path->sn * (y - path->y0);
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
