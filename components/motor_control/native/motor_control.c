/* Motor-control loops, native edition: see motor_control.h; each function mirrors model.py. */
#include "motor_control.h"

#include <math.h>

double velocity_loop_voltage(const VelocityLoop *loop, double omega, double ka, double kv) {
    return ka * (kv * loop->integral + loop->omega_initial - omega);
}

void velocity_loop_update(VelocityLoop *loop, double omega_ref, double omega, double ka,
                          double kv, double u_max, double h) {
    double u = velocity_loop_voltage(loop, omega, ka, kv);
    if (fabs(u) > u_max) {
        /* Anti-windup: put the integral where eq. (7) gives the clipped voltage that is being
           applied, before adding this step's error (eq. (7) in incremental form). */
        loop->integral = (copysign(u_max, u) / ka - loop->omega_initial + omega) / kv;
    }
    loop->integral += h * (omega_ref - omega);
}

double clip(double value, double limit) {
    return value > limit ? limit : (value < -limit ? -limit : value);
}

double steering_velocity_reference(double alpha_ref, double alpha, double kp, double gear_steer) {
    return gear_steer * kp * (alpha_ref - alpha);
}

double drive_velocity_reference(double v_ref, double alpha, double wheel_radius,
                                double gear_drive) {
    return gear_drive * v_ref / (wheel_radius * cos(alpha));
}

double first_order_step(double y, double target, double rate, double h) {
    return target + (y - target) * exp(-rate * h);
}

double velocity_loop_closed_form(double t, double step, double kv, double accel_pole) {
    double p = accel_pole;
    double disc = p * p - 4.0 * p * kv;
    double s1, s2, a, b;
    if (disc <= 0.0) return NAN;
    s1 = (-p + sqrt(disc)) / 2.0;
    s2 = (-p - sqrt(disc)) / 2.0;
    a = s2 / (s1 - s2);
    b = -s1 / (s1 - s2);
    return step * (1.0 + a * exp(s1 * t) + b * exp(s2 * t));
}
