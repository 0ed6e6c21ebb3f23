/*
 * Path-error controller, native edition: the equations of ../model.py (eqs. (4)-(13)) and the
 * paths of ../paths.py that this edition implements (the paper's line and the circle), in C99
 * (libm only). Every function mirrors the one of the same name in model.py / paths.py. The
 * Python model is the reference.
 */
#ifndef PATH_CONTROLLER_H
#define PATH_CONTROLLER_H

/* Only the FMI functions are exported (they are declared visibility("default") by the FMI
   headers); everything declared here stays inside the shared library, so a host that has
   symbols of the same names (plain names such as derivatives or outputs) cannot interpose. */
#if defined(__GNUC__) && !defined(_WIN32)
#pragma GCC visibility push(hidden)
#endif


#define APPROACH_ANGLE (3.14159265358979323846 / 3.0) /* model.APPROACH_ANGLE: 60 degrees */

/* -- model.py ------------------------------------------------------------------------------ */
typedef struct {
    double kp, k1, k0;
} PathGains;

PathGains path_gains_triple_pole(double k);
int path_gains_is_stable(const PathGains *g);
double wrap_angle(double angle);
void line_errors(double x, double y, double theta, double line_x, double line_y,
                 double line_heading, double *e_x, double *e_y, double *e_theta);
double cross_track_rate(double v, double e_theta);
double steering_command(double e_y, double e_y_dot, double v, const PathGains *gains,
                        double wheelbase, double v_min, double alpha_max, double approach_angle,
                        double feed_forward);
double curvature_feed_forward(double curvature, double wheelbase);
double triple_pole_solution(double t, double k, double e_y0, double e_y_dot0, double e_y_ddot0);

/* -- paths.py (Line and Circle) ------------------------------------------------------------ */
enum { PATH_LINE = 0, PATH_CIRCLE = 1, PATH_FIGURE_EIGHT = 2, PATH_SPLINE = 3 };

typedef struct {
    double s, x, y, theta, k;
} PathPoint;

typedef struct {
    int type;
    int closed;
    double length; /* INFINITY for the line */
    /* Line */
    double x0, y0, heading, c, sn;
    /* Circle */
    double cx, cy, radius, phi0;
    int direction;
} Path;

void path_line(Path *path, double x0, double y0, double heading);
/* 0, or -1 with the message naming the bad parameter in msg */
int path_circle(Path *path, double cx, double cy, double radius, int direction, char *msg,
                unsigned long size);
PathPoint path_point(const Path *path, double s);
/* project(): has_guess 0 for Python's s_guess None */
PathPoint path_project(const Path *path, double x, double y, int has_guess, double s_guess);
double stop_speed(const Path *path, double s, double v_cruise, double deceleration);
double lateral_error(const PathPoint *point, double x, double y);


#if defined(__GNUC__) && !defined(_WIN32)
#pragma GCC visibility pop
#endif

#endif
