/*
 * Path-error controller, native edition: maps the FMI variables to path_controller.c, as
 * ../slave.py (and ../tracking.py's make_path and Tracker) map them to model.py and paths.py.
 * VR_* and the variable table: path_controller_vars.h, generated at build time from the Port
 * table of ../slave.py.
 *
 * This edition implements path_type 0 (the paper's straight line) and 1 (circle); the
 * figure-eight (2) and the waypoint spline (3) are refused with a message that says so (use
 * the Python edition for them).
 */
#include <math.h>
#include <stdio.h>

#include "path_controller.h"
#include "path_controller_vars.h"
#include "wmr_core.h"

#define PI 3.14159265358979323846

typedef struct {
    PathGains gains;
    Path path;
    int has_s; /* Tracker.s is not None */
    double s;  /* arc length of the last committed projection */
} PathState;

/* tracking.make_path: the path described by the parameters, errors naming the FMU */
static int make_path(wmr_instance *w, Path *path) {
    const double *v = w->v;
    double type = v[VR_path_type];
    char why[512];
    if (!isfinite(v[VR_stop_deceleration]) || v[VR_stop_deceleration] <= 0.0)
        return wmr_fail(w, "PathController: parameter stop_deceleration = %.17g: must be > 0",
                        v[VR_stop_deceleration]);
    if (type == PATH_LINE) {
        path_line(path, v[VR_line_x], v[VR_line_y], v[VR_line_heading]);
        return 0;
    }
    if (type == PATH_CIRCLE) {
        if (path_circle(path, v[VR_center_x], v[VR_center_y], v[VR_radius],
                        (int)v[VR_direction], why, sizeof why) != 0)
            return wmr_fail(w, "PathController: parameter %s", why);
        return 0;
    }
    if (type == PATH_FIGURE_EIGHT || type == PATH_SPLINE)
        return wmr_fail(w,
                        "PathController: parameter path_type = %g: the native edition "
                        "implements 0 (line) and 1 (circle) only; use the python edition for "
                        "the figure-eight and the spline",
                        type);
    return wmr_fail(w, "PathController: parameter path_type = %g: expected one of [0, 1, 2, 3]",
                    type);
}

static int path_setup(wmr_instance *w) {
    PathState *st = (PathState *)w->state;
    const double *v = w->v;
    if (wmr_require_positive(w, VR_l) || wmr_require_positive(w, VR_v_min) ||
        wmr_require_positive(w, VR_alpha_max))
        return -1;
    if (!(0.0 < v[VR_approach_angle] && v[VR_approach_angle] < PI / 2.0))
        return wmr_fail(w,
                        "PathController: parameter approach_angle = %.17g: must be between 0 "
                        "and pi/2 rad (at pi/2 a large offset makes the vehicle circle)",
                        v[VR_approach_angle]);
    if (v[VR_gain_mode] == 0.0) {
        if (!(v[VR_k] > 0.0))
            return wmr_fail(w, "PathController: parameter k = %.17g: must be > 0", v[VR_k]);
        st->gains = path_gains_triple_pole(v[VR_k]);
    } else if (v[VR_gain_mode] == 1.0) {
        st->gains.kp = v[VR_kp];
        st->gains.k1 = v[VR_k1];
        st->gains.k0 = v[VR_k0];
        if (!path_gains_is_stable(&st->gains))
            return wmr_fail(w,
                            "PathController: parameters kp = %.17g, k1 = %.17g, k0 = %.17g: "
                            "eq. (12) needs kp, k1, k0 > 0 and kp k1 > k0",
                            v[VR_kp], v[VR_k1], v[VR_k0]);
    } else {
        return wmr_fail(w, "PathController: parameter gain_mode = %g: must be 0 or 1",
                        v[VR_gain_mode]);
    }
    if (make_path(w, &st->path) != 0) return -1;
    st->has_s = 0;
    st->s = 0.0;
    return 0;
}

/* _locate: the projection on a curved path, a pure function of the inputs and the committed
   arc length (so setting an input back restores the outputs bit for bit) */
static PathPoint locate(const wmr_instance *w) {
    const PathState *st = (const PathState *)w->state;
    return path_project(&st->path, w->v[VR_x], w->v[VR_y], st->has_s, st->s);
}

static void path_outputs(wmr_instance *w) {
    const PathState *st = (const PathState *)w->state;
    double *v = w->v;
    double e_x, e_y, e_theta, e_y_dot, feed_forward, v_ref;
    if (st->path.type == PATH_LINE) { /* the paper's line: eq. (4) in closed form */
        line_errors(v[VR_x], v[VR_y], v[VR_theta], v[VR_line_x], v[VR_line_y],
                    v[VR_line_heading], &e_x, &e_y, &e_theta);
        e_y_dot = cross_track_rate(v[VR_v], e_theta);
        feed_forward = 0.0;
        v_ref = v[VR_v_cruise];
    } else { /* tracking.path_errors on a curved path */
        PathPoint point = locate(w);
        e_x = point.s;
        e_y = lateral_error(&point, v[VR_x], v[VR_y]);
        e_theta = wrap_angle(v[VR_theta] - point.theta);
        e_y_dot = cross_track_rate(v[VR_v], e_theta);
        feed_forward = curvature_feed_forward(point.k, v[VR_l]);
        v_ref = stop_speed(&st->path, point.s, v[VR_v_cruise], v[VR_stop_deceleration]);
    }
    v[VR_alpha_ref] = steering_command(e_y, e_y_dot, v[VR_v], &st->gains, v[VR_l], v[VR_v_min],
                                       v[VR_alpha_max], v[VR_approach_angle], feed_forward);
    v[VR_v_ref] = v_ref;
    v[VR_e_x] = e_x;
    v[VR_e_y] = e_y;
    v[VR_e_theta] = e_theta;
    v[VR_e_y_dot] = e_y_dot;
}

static int path_step(wmr_instance *w, double t, double h) {
    PathState *st = (PathState *)w->state;
    (void)t;
    (void)h;
    /* the law is static; on a curved path the projection at this communication point is
       kept, so that the next one searches near it */
    if (st->path.type != PATH_LINE) {
        PathPoint point = locate(w);
        st->s = point.s;
        st->has_s = 1;
    }
    return 0;
}

const wmr_component WMR_COMPONENT = {
    .model_name = "PathController",
    .token = WMR_TOKEN,
    .n_vars = WMR_N_VARS,
    .vars = WMR_VARIABLES,
    .state_size = sizeof(PathState),
    .setup = path_setup,
    .outputs = path_outputs,
    .step = path_step,
};
