/*
 * Path-error controller, native edition: maps the FMI variables to path_controller.c, as
 * ../slave.py (and ../tracking.py's make_path and Tracker) map them to model.py and paths.py.
 * VR_* and the variable table: path_controller_vars.h, generated at build time from the Port
 * table of ../slave.py.
 *
 * All four paths of the Python edition: 0 the paper's line, 1 circle, 2 figure-eight, 3 spline
 * through waypoints (inline or from a file).
 */
#include <ctype.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "path_controller.h"
#include "path_controller_vars.h"
#include "wmr_core.h"

#define PI 3.14159265358979323846

/* Python's text.strip() != "" */
static int has_text(const char *text) {
    if (!text) return 0;
    for (; *text; text++)
        if (!isspace((unsigned char)*text)) return 1;
    return 0;
}

/* Python's text.strip(), malloc'ed */
static char *strip_copy(const char *text) {
    const char *end;
    char *out;
    while (*text && isspace((unsigned char)*text)) text++;
    end = text + strlen(text);
    while (end > text && isspace((unsigned char)end[-1])) end--;
    out = (char *)malloc((size_t)(end - text) + 1);
    if (!out) return NULL;
    memcpy(out, text, (size_t)(end - text));
    out[end - text] = '\0';
    return out;
}

typedef struct {
    PathGains gains;
    Path path;
    int has_s; /* Tracker.s is not None */
    double s;  /* arc length of the last committed projection */
} PathState;

/* The path's tables live in the instance's aux (derived from the parameters, rebuilt with
   them, not part of a saved FMU state). */
static PathTables *tables_of(wmr_instance *w) {
    if (!w->aux) w->aux = calloc(1, sizeof(PathTables));
    return (PathTables *)w->aux;
}

static int spline_from_parameters(wmr_instance *w, Path *path, PathTables *tables, char *why,
                                  unsigned long size) {
    const char *inline_points = w->str[VR_waypoints], *file = w->str[VR_waypoints_file];
    double *xy = NULL;
    long n = 0;
    int status;
    char *trimmed = NULL;
    if (has_text(inline_points)) {
        status = parse_waypoints(inline_points, &xy, &n, why, size);
    } else if (has_text(file)) {
        trimmed = strip_copy(file);
        status = trimmed ? read_waypoints(trimmed, &xy, &n, why, size) : -1;
        free(trimmed);
    } else {
        snprintf(why, size, "path_type 3 (spline) needs waypoints or waypoints_file");
        return -1;
    }
    if (status == 0) status = path_spline(path, tables, xy, n, why, size);
    free(xy);
    return status;
}

/* tracking.make_path: the path described by the parameters, errors naming the FMU */
static int make_path(wmr_instance *w, Path *path) {
    const double *v = w->v;
    double type = v[VR_path_type];
    PathTables *tables = tables_of(w);
    char why[1024];
    int status;
    if (!tables) return wmr_fail(w, "PathController: out of memory");
    if (!isfinite(v[VR_stop_deceleration]) || v[VR_stop_deceleration] <= 0.0)
        return wmr_fail(w, "PathController: parameter stop_deceleration = %.17g: must be > 0",
                        v[VR_stop_deceleration]);
    if (type == PATH_LINE) {
        path_line(path, v[VR_line_x], v[VR_line_y], v[VR_line_heading]);
        return 0;
    }
    if (type == PATH_CIRCLE)
        status = path_circle(path, v[VR_center_x], v[VR_center_y], v[VR_radius],
                             (int)v[VR_direction], why, sizeof why);
    else if (type == PATH_FIGURE_EIGHT)
        status = path_lemniscate(path, tables, v[VR_lemniscate_a], v[VR_center_x],
                                 v[VR_center_y], (int)v[VR_direction], why, sizeof why);
    else if (type == PATH_SPLINE)
        status = spline_from_parameters(w, path, tables, why, sizeof why);
    else
        return wmr_fail(w,
                        "PathController: parameter path_type = %g: expected one of [0, 1, 2, 3]",
                        type);
    if (status != 0) return wmr_fail(w, "PathController: parameter %s", why);
    return 0;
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
    return path_project(&st->path, w->v[VR_x], w->v[VR_y], st->has_s, st->s, w->v[VR_theta]);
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

/* _restore_internal_state: the path again from the restored parameters, the tracker kept */
static void path_restored(wmr_instance *w) {
    PathState *st = (PathState *)w->state;
    int has_s = st->has_s;
    double s = st->s;
    if (path_setup(w) == 0) {
        st->has_s = has_s;
        st->s = s;
    }
}

static void path_release(wmr_instance *w) {
    if (w->aux) path_tables_free((PathTables *)w->aux);
    free(w->aux);
    w->aux = NULL;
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
    .restored = path_restored,
    .release = path_release,
};
