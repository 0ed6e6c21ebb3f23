/*
 * Tricycle plant, native edition: the equations of ../model.py in C99 (libm only).
 *
 * Every function here mirrors the function of the same name in model.py, with the same
 * arguments and the same order of floating-point operations where it matters, so that the
 * two editions agree to rounding (tests/test_native.py checks it). The Python model is the
 * reference: change it first, then this file.
 */
#ifndef TRICYCLE_PLANT_H
#define TRICYCLE_PLANT_H

/* Only the FMI functions are exported (they are declared visibility("default") by the FMI
   headers); everything declared here stays inside the shared library, so a host that has
   symbols of the same names (plain names such as derivatives or outputs) cannot interpose. */
#if defined(__GNUC__) && !defined(_WIN32)
#pragma GCC visibility push(hidden)
#endif


#define TP_GRAVITY 9.80665 /* m/s^2, standard gravity */
#define TP_N_STATES 11
/* stop_torque's contact argument: Python's None (decide from alpha: the co-simulation
   integrator), or a mode held between events: +1 upper stop, -1 lower stop, 0 free */
#define TP_CONTACT_FROM_ALPHA 2
#define TP_CONTACT_TOLERANCE 1e-8 /* rad, model.CONTACT_TOLERANCE */
enum { IX, IY, ITHETA, IALPHA, IV, IALPHA_DOT, II_DRIVE, II_STEER, IB1, IB2, IB3 };

/* PlantParameters (SI units): the fields in the order of model.py, as an X-macro so that the
   struct, the parameter check and the FMI mapping list them once */
#define PLANT_PARAMETER_FIELDS(X)                                                             \
    X(wheelbase) X(wheel_radius) X(rear_half_track) X(com_offset) X(mass_platform)            \
    X(inertia_platform) X(mass_front) X(inertia_front) X(inertia_wheel_front)                 \
    X(inertia_wheel_rear) X(gear_drive) X(resistance_drive) X(inductance_drive)               \
    X(torque_constant_drive) X(inertia_rotor_drive) X(viscous_drive) X(coulomb_drive)         \
    X(gear_steer) X(resistance_steer) X(inductance_steer) X(torque_constant_steer)            \
    X(inertia_rotor_steer) X(viscous_steer) X(coulomb_steer) X(rolling_resistance)            \
    X(voltage_limit) X(steer_limit) X(stop_stiffness) X(stop_damping) X(friction_smoothing)   \
    X(rolling_smoothing)

typedef struct {
#define TP_DECLARE(name) double name;
    PLANT_PARAMETER_FIELDS(TP_DECLARE)
#undef TP_DECLARE
} PlantParameters;

/* DerivedConstants */
typedef struct {
    double m_rear, m_front, yaw_inertia, steer_inertia, steer_coupling;
    double normal_rear, normal_front;
} DerivedConstants;

/* ETDRK4 weights (e_half, q, e_full, f1, f2, f3) of _etd_coefficients, for one (rate, h) */
typedef struct {
    double rate, h;
    double e_half, q, e_full, f1, f2, f3;
} EtdCoefficients;

/* The plant's outputs (model.outputs), in the order of the Port table */
typedef struct {
    double x, y, theta, alpha, v, alpha_dot, yaw_rate, omega_drive, omega_steer;
    double i_drive, i_steer, beta_1, beta_2, beta_3;
} PlantOutputs;

/* check(): 0, or -1 with the message "<field> = <value>: must be ..." in msg */
int plant_check(const PlantParameters *p, char *msg, unsigned long size);
DerivedConstants derived_constants(const PlantParameters *p);
void mass_matrix(double alpha, const PlantParameters *p, const DerivedConstants *c, double *m11,
                 double *m12, double *m22);
void coriolis(double alpha, double v, double alpha_dot, const PlantParameters *p,
              const DerivedConstants *c, double *c1, double *c2);
void shaft_speeds(double alpha, double v, double alpha_dot, const PlantParameters *p,
                  double *omega_drive, double *omega_steer);
double saturate(double u, double limit);
double stop_torque(double alpha, double alpha_dot, const PlantParameters *p, int contact);
int stop_contact(double alpha, double alpha_dot, const PlantParameters *p);
void stop_event_indicators(double alpha, const PlantParameters *p, double *upper, double *lower);
void generalized_forces(const double *state, double u_drive, double u_steer,
                        const PlantParameters *p, const DerivedConstants *c, double load_force,
                        int contact, double *q1, double *q2);
void derivatives(const double *state, double u_drive, double u_steer, const PlantParameters *p,
                 const DerivedConstants *c, double load_force, int contact, double *out);
void initial_state(const PlantParameters *p, double x0, double y0, double theta0, double alpha0,
                   double v0, double *state);
double max_stable_substep(const PlantParameters *p, const DerivedConstants *c);
void etd_coefficients(double rate, double h, EtdCoefficients *w);
void etd_rk4_step(double *state, double u_drive, double u_steer, double h,
                  const PlantParameters *p, const DerivedConstants *c, double load_force,
                  EtdCoefficients *w_drive, EtdCoefficients *w_steer);
/* advance() with max_substep given; the number of substeps is returned */
long advance(double *state, double u_drive, double u_steer, double step, const PlantParameters *p,
             const DerivedConstants *c, double max_substep, double load_force,
             EtdCoefficients *w_drive, EtdCoefficients *w_steer);
long substep_count(double step, double max_substep);
void outputs(const double *state, const PlantParameters *p, PlantOutputs *out);


#if defined(__GNUC__) && !defined(_WIN32)
#pragma GCC visibility pop
#endif

#endif
