/*
 * Motor-control loops, native edition: the equations of ../model.py in C99 (libm only).
 * Every function mirrors the one of the same name in model.py (VelocityLoop's methods are
 * velocity_loop_voltage / velocity_loop_update). The Python model is the reference.
 */
#ifndef MOTOR_CONTROL_H
#define MOTOR_CONTROL_H

/* Only the FMI functions are exported (they are declared visibility("default") by the FMI
   headers); everything declared here stays inside the shared library, so a host that has
   symbols of the same names (plain names such as derivatives or outputs) cannot interpose. */
#if defined(__GNUC__) && !defined(_WIN32)
#pragma GCC visibility push(hidden)
#endif


/* VelocityLoop: integral(Omega_ref - Omega) dt [rad] and Omega(0) [rad/s] */
typedef struct {
    double integral;
    double omega_initial;
} VelocityLoop;

double velocity_loop_voltage(const VelocityLoop *loop, double omega, double ka, double kv);
void velocity_loop_update(VelocityLoop *loop, double omega_ref, double omega, double ka,
                          double kv, double u_max, double h);
double clip(double value, double limit);
double steering_velocity_reference(double alpha_ref, double alpha, double kp, double gear_steer);
double drive_velocity_reference(double v_ref, double alpha, double wheel_radius,
                                double gear_drive);
double first_order_step(double y, double target, double rate, double h);
/* returns NAN unless accel_pole > 4 kv (model.py raises ValueError) */
double velocity_loop_closed_form(double t, double step, double kv, double accel_pole);


#if defined(__GNUC__) && !defined(_WIN32)
#pragma GCC visibility pop
#endif

#endif
