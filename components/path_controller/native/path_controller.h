/*
 * Path-error controller, native edition: the equations of ../model.py (eqs. (4)-(13)) and the
 * paths of ../paths.py (line, circle, figure-eight, waypoint spline), in C99 (libm only).
 * Every function mirrors the one of the same name in model.py / paths.py (methods as
 * path_<method>). The Python model is the reference.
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

/* -- paths.py ------------------------------------------------------------------------------ */
enum { PATH_LINE = 0, PATH_CIRCLE = 1, PATH_FIGURE_EIGHT = 2, PATH_SPLINE = 3 };

#define SEARCH_WINDOW 1.0    /* m, half-width of the local projection search */
#define SEARCH_SPACING 0.01  /* m, sample spacing of the search before Newton */
#define HEADING_WEIGHT 0.05  /* m, weight of the heading mismatch in the first projection */
#define TABLE_SPACING 0.002  /* m of chord, largest parameter step of the spline's table */

typedef struct {
    double s, x, y, theta, k;
} PathPoint;

/* The tables of a parametric path (_ParametricPath._tabulate, and the spline's knots): built
   from the parameters, on the heap; a Path points at them. */
typedef struct {
    long n;                  /* table nodes */
    double *u, *s, *duds;    /* curve parameter, cumulative arc length, 1 / |c'(u)| */
    long n_knots;            /* spline */
    double *knots, *px, *py, *mx, *my;
} PathTables;

typedef struct {
    int type;
    int closed;
    double length; /* INFINITY for the line */
    /* Line */
    double x0, y0, heading, c, sn;
    /* Circle (cx, cy also the figure-eight's centre), direction also the figure-eight's */
    double cx, cy, radius, phi0;
    int direction;
    /* Lemniscate */
    double a;
    /* parametric paths: the end headings and (spline) end points */
    double end_theta[2], end_x[2], end_y[2];
    const PathTables *tables;
} Path;

void path_line(Path *path, double x0, double y0, double heading);
/* 0, or -1 with the message naming the bad parameter in msg */
int path_circle(Path *path, double cx, double cy, double radius, int direction, char *msg,
                unsigned long size);
int path_lemniscate(Path *path, PathTables *tables, double a, double cx, double cy,
                    int direction, char *msg, unsigned long size);
/* waypoints: n (x, y) pairs */
int path_spline(Path *path, PathTables *tables, const double *xy, long n, char *msg,
                unsigned long size);
void path_tables_free(PathTables *tables);
/* parse_waypoints: the pairs into *xy (malloc'ed, n pairs); 0 or -1 with the message */
int parse_waypoints(const char *text, double **xy, long *n, char *msg, unsigned long size);
int read_waypoints(const char *file, double **xy, long *n, char *msg, unsigned long size);
PathPoint path_point(const Path *path, double s);
/* project(): has_guess 0 for Python's s_guess None; heading used then (ties) */
PathPoint path_project(const Path *path, double x, double y, int has_guess, double s_guess,
                       double heading);
double stop_speed(const Path *path, double s, double v_cruise, double deceleration);
double lateral_error(const PathPoint *point, double x, double y);

#if defined(__GNUC__) && !defined(_WIN32)
#pragma GCC visibility pop
#endif

#endif
