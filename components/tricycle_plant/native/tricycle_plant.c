/* Tricycle plant, native edition: see tricycle_plant.h; each function mirrors model.py. */
#include "tricycle_plant.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#define TP_NAME(name) #name,
static const char *const FIELD_NAMES[] = {PLANT_PARAMETER_FIELDS(TP_NAME)};
#undef TP_NAME
#define N_FIELDS (sizeof FIELD_NAMES / sizeof FIELD_NAMES[0])

static const char *const POSITIVE[] = {
    "wheelbase", "wheel_radius", "mass_platform", "inertia_platform", "mass_front",
    "inertia_front", "gear_drive", "resistance_drive", "inductance_drive",
    "torque_constant_drive", "inertia_rotor_drive", "gear_steer", "resistance_steer",
    "inductance_steer", "torque_constant_steer", "inertia_rotor_steer", "voltage_limit",
    "steer_limit", "friction_smoothing", "rolling_smoothing"};

int plant_check(const PlantParameters *p, char *msg, unsigned long size) {
#define TP_VALUE(name) p->name,
    const double values[] = {PLANT_PARAMETER_FIELDS(TP_VALUE)};
#undef TP_VALUE
    size_t i, j;
    for (i = 0; i < N_FIELDS; i++) {
        double value = values[i];
        int positive = 0;
        for (j = 0; j < sizeof POSITIVE / sizeof POSITIVE[0]; j++)
            if (strcmp(POSITIVE[j], FIELD_NAMES[i]) == 0) positive = 1;
        if (!isfinite(value)) {
            snprintf(msg, size, "%s = %.17g: must be finite", FIELD_NAMES[i], value);
            return -1;
        }
        if (positive && value <= 0.0) {
            snprintf(msg, size, "%s = %.17g: must be > 0", FIELD_NAMES[i], value);
            return -1;
        }
        if (value < 0.0) {
            snprintf(msg, size, "%s = %.17g: must be >= 0", FIELD_NAMES[i], value);
            return -1;
        }
    }
    if (p->com_offset >= p->wheelbase) {
        snprintf(msg, size, "com_offset = %.17g: must be less than wheelbase = %.17g",
                 p->com_offset, p->wheelbase);
        return -1;
    }
    if (p->steer_limit >= 1.4) {
        snprintf(msg, size, "steer_limit = %.17g: must be < 1.4 rad (tan blows up)",
                 p->steer_limit);
        return -1;
    }
    return 0;
}

DerivedConstants derived_constants(const PlantParameters *p) {
    DerivedConstants c;
    double r2 = pow(p->wheel_radius, 2);
    double share_front;
    c.m_rear = p->mass_platform + 2.0 * p->inertia_wheel_rear / r2;
    c.m_front =
        p->mass_front + (p->inertia_wheel_front + pow(p->gear_drive, 2) * p->inertia_rotor_drive) / r2;
    c.yaw_inertia = p->inertia_platform + p->mass_platform * pow(p->com_offset, 2) +
                    2.0 * p->inertia_wheel_rear * pow(p->rear_half_track, 2) / r2 +
                    p->inertia_front + p->inertia_rotor_steer;
    c.steer_inertia = p->inertia_front + pow(p->gear_steer, 2) * p->inertia_rotor_steer;
    c.steer_coupling = p->inertia_front + p->gear_steer * p->inertia_rotor_steer;
    /* static loads: platform mass at com_offset, front mass on the steering axis */
    share_front = p->com_offset / p->wheelbase;
    c.normal_front = TP_GRAVITY * (p->mass_front + p->mass_platform * share_front);
    c.normal_rear = TP_GRAVITY * p->mass_platform * (1.0 - share_front);
    return c;
}

void mass_matrix(double alpha, const PlantParameters *p, const DerivedConstants *c, double *m11,
                 double *m12, double *m22) {
    double tau = tan(alpha) / p->wheelbase; /* yaw rate per unit speed, 1/m */
    double sec2 = 1.0 + pow(tan(alpha), 2);
    *m11 = c->m_rear + c->m_front * sec2 + c->yaw_inertia * tau * tau;
    *m12 = c->steer_coupling * tau;
    *m22 = c->steer_inertia;
}

void coriolis(double alpha, double v, double alpha_dot, const PlantParameters *p,
              const DerivedConstants *c, double *c1, double *c2) {
    double ta = tan(alpha);
    double sec2 = 1.0 + ta * ta;
    double tau = ta / p->wheelbase;
    double dtau = sec2 / p->wheelbase; /* d tau / d alpha */
    *c1 = (c->yaw_inertia * tau * dtau + c->m_front * sec2 * ta) * v * alpha_dot;
    *c2 = c->steer_coupling * dtau * v * alpha_dot;
}

void shaft_speeds(double alpha, double v, double alpha_dot, const PlantParameters *p,
                  double *omega_drive, double *omega_steer) {
    *omega_drive = p->gear_drive * v / (p->wheel_radius * cos(alpha));
    *omega_steer = p->gear_steer * alpha_dot;
}

double saturate(double u, double limit) {
    return u > limit ? limit : (u < -limit ? -limit : u);
}

double stop_torque(double alpha, double alpha_dot, const PlantParameters *p, int contact) {
    double over, side, torque;
    if (contact == TP_CONTACT_FROM_ALPHA) {
        over = fabs(alpha) - p->steer_limit;
        if (over <= 0.0) return 0.0;
        side = alpha > 0.0 ? 1.0 : -1.0;
    } else if (contact == 0) {
        return 0.0;
    } else {
        side = contact > 0 ? 1.0 : -1.0;
        over = side * alpha - p->steer_limit;
    }
    torque = -side * p->stop_stiffness * over - p->stop_damping * alpha_dot;
    /* a stop pushes, it never pulls the wheel into the stop (Python's min/max) */
    if (side > 0.0) return torque < 0.0 ? torque : 0.0;
    return torque > 0.0 ? torque : 0.0;
}

int stop_contact(double alpha, double alpha_dot, const PlantParameters *p) {
    int side;
    for (side = 1; side >= -1; side -= 2) {
        double over = side * alpha - p->steer_limit;
        if (over > 0.0 || (over > -TP_CONTACT_TOLERANCE && side * alpha_dot > 0.0)) return side;
    }
    return 0;
}

void stop_event_indicators(double alpha, const PlantParameters *p, double *upper, double *lower) {
    *upper = p->steer_limit - alpha;
    *lower = alpha + p->steer_limit;
}

void generalized_forces(const double *state, double u_drive, double u_steer,
                        const PlantParameters *p, const DerivedConstants *c, double load_force,
                        int contact, double *q1, double *q2) {
    double alpha = state[IALPHA], v = state[IV], alpha_dot = state[IALPHA_DOT];
    double omega_d, omega_s, eps, torque_d, torque_s, sec, rolling;
    (void)u_drive; /* the voltages only enter through the currents (state) */
    (void)u_steer;
    shaft_speeds(alpha, v, alpha_dot, p, &omega_d, &omega_s);
    eps = p->friction_smoothing;
    /* motor shaft torques: electromagnetic - viscous - Coulomb (regularised) */
    torque_d = p->torque_constant_drive * state[II_DRIVE] - p->viscous_drive * omega_d -
               p->coulomb_drive * tanh(omega_d / eps);
    torque_s = p->torque_constant_steer * state[II_STEER] - p->viscous_steer * omega_s -
               p->coulomb_steer * tanh(omega_s / eps);
    sec = 1.0 / cos(alpha);
    /* partial velocity of the drive shaft w.r.t. v is n_d sec(alpha) / r */
    *q1 = torque_d * p->gear_drive * sec / p->wheel_radius;
    /* rolling resistance at each wheel, opposing its rolling speed (rear: ~v, front: v sec) */
    rolling = p->rolling_resistance * (c->normal_rear + c->normal_front * sec);
    *q1 -= rolling * tanh(v / p->rolling_smoothing);
    if (load_force != 0.0) *q1 -= load_force * tanh(v / p->rolling_smoothing);
    *q2 = torque_s * p->gear_steer + stop_torque(alpha, alpha_dot, p, contact);
}

void derivatives(const double *state, double u_drive, double u_steer, const PlantParameters *p,
                 const DerivedConstants *c, double load_force, int contact, double *out) {
    double theta = state[ITHETA], alpha = state[IALPHA], v = state[IV];
    double alpha_dot = state[IALPHA_DOT];
    double ud = saturate(u_drive, p->voltage_limit);
    double us = saturate(u_steer, p->voltage_limit);
    double ta = tan(alpha);
    double tau = ta / p->wheelbase;
    double omega = v * tau; /* yaw rate */
    double omega_d, omega_s, m11, m12, m22, c1, c2, q1, q2, r1, r2, det, v_dot, alpha_ddot;
    double di_d, di_s, rr;
    shaft_speeds(alpha, v, alpha_dot, p, &omega_d, &omega_s);
    mass_matrix(alpha, p, c, &m11, &m12, &m22);
    coriolis(alpha, v, alpha_dot, p, c, &c1, &c2);
    generalized_forces(state, ud, us, p, c, load_force, contact, &q1, &q2);
    r1 = q1 - c1;
    r2 = q2 - c2;
    det = m11 * m22 - m12 * m12;
    v_dot = (m22 * r1 - m12 * r2) / det;
    alpha_ddot = (m11 * r2 - m12 * r1) / det;
    di_d = (ud - p->resistance_drive * state[II_DRIVE] - p->torque_constant_drive * omega_d) /
           (p->inductance_drive);
    di_s = (us - p->resistance_steer * state[II_STEER] - p->torque_constant_steer * omega_s) /
           (p->inductance_steer);
    rr = p->wheel_radius;
    out[IX] = v * cos(theta);
    out[IY] = v * sin(theta);
    out[ITHETA] = omega;
    out[IALPHA] = alpha_dot;
    out[IV] = v_dot;
    out[IALPHA_DOT] = alpha_ddot;
    out[II_DRIVE] = di_d;
    out[II_STEER] = di_s;
    out[IB1] = (v - omega * p->rear_half_track) / rr; /* left rear wheel */
    out[IB2] = (v + omega * p->rear_half_track) / rr; /* right rear wheel */
    out[IB3] = v / (rr * cos(alpha));                 /* front wheel */
}

void initial_state(const PlantParameters *p, double x0, double y0, double theta0, double alpha0,
                   double v0, double *state) {
    int i;
    (void)p;
    for (i = 0; i < TP_N_STATES; i++) state[i] = 0.0;
    state[IX] = x0;
    state[IY] = y0;
    state[ITHETA] = theta0;
    state[IALPHA] = alpha0;
    state[IV] = v0;
}

double max_stable_substep(const PlantParameters *p, const DerivedConstants *c) {
    double j_drive = (c->m_rear + c->m_front) * pow(p->wheel_radius, 2) / pow(p->gear_drive, 2);
    double rates[9];
    double fastest;
    int i;
    rates[0] = sqrt(p->stop_stiffness / c->steer_inertia);
    rates[1] = p->stop_damping / c->steer_inertia;
    rates[2] = p->coulomb_steer * pow(p->gear_steer, 2) / (p->friction_smoothing * c->steer_inertia);
    rates[3] = p->coulomb_drive * pow(p->gear_drive, 2) /
               (p->friction_smoothing * c->m_rear * pow(p->wheel_radius, 2));
    rates[4] = p->rolling_resistance * (c->normal_rear + c->normal_front) /
               (p->rolling_smoothing * c->m_rear);
    /* current <-> speed coupling through kt and ke (treated explicitly) */
    rates[5] = sqrt(pow(p->torque_constant_drive, 2) / (p->inductance_drive * j_drive));
    rates[6] = sqrt(pow(p->torque_constant_steer, 2) * pow(p->gear_steer, 2) /
                    (p->inductance_steer * c->steer_inertia));
    rates[7] = p->viscous_steer * pow(p->gear_steer, 2) / c->steer_inertia;
    rates[8] = p->viscous_drive / j_drive;
    fastest = rates[0];
    for (i = 1; i < 9; i++)
        if (rates[i] > fastest) fastest = rates[i]; /* Python's max(): first of equals */
    return 0.25 / fastest;
}

void etd_coefficients(double rate, double h, EtdCoefficients *w) {
    double z = -rate * h;
    double z3;
    w->rate = rate;
    w->h = h;
    w->e_half = exp(0.5 * z);
    w->e_full = exp(z);
    w->q = z == 0.0 ? h * 0.5 : h * expm1(0.5 * z) / z;
    if (fabs(z) < 0.2) {
        /* g_i / z^3 = sum over n >= 3 of a_n z^(n-3); 12 terms reach double precision here */
        double g1 = 0.0, g2 = 0.0, g3 = 0.0, zk = 1.0;
        double fact[15];
        int n;
        fact[0] = 1.0;
        for (n = 1; n < 15; n++) fact[n] = fact[n - 1] * n; /* exact up to 14! */
        for (n = 3; n < 15; n++) {
            double fn = fact[n], fn1 = fact[n - 1], fn2 = fact[n - 2];
            g1 += (4.0 / fn - 3.0 / fn1 + 1.0 / fn2) * zk;
            g2 += (2.0 / fn1 - 4.0 / fn) * zk;
            g3 += (4.0 / fn - 1.0 / fn1) * zk;
            zk *= z;
        }
        w->f1 = h * g1;
        w->f2 = h * g2;
        w->f3 = h * g3;
        return;
    }
    z3 = pow(z, 3);
    w->f1 = h * (-4.0 - z + w->e_full * (4.0 - 3.0 * z + z * z)) / z3;
    w->f2 = h * 2.0 * (2.0 + z + w->e_full * (z - 2.0)) / z3;
    w->f3 = h * (-4.0 - 3.0 * z - z * z + w->e_full * (4.0 - z)) / z3;
}

/* The derivative without the stiff linear part -(R/L) i (etd_rk4_step's rest()). */
static void rest(const double *y, double u_drive, double u_steer, const PlantParameters *p,
                 const DerivedConstants *c, double load_force, double rate_d, double rate_s,
                 double *d) {
    derivatives(y, u_drive, u_steer, p, c, load_force, TP_CONTACT_FROM_ALPHA, d);
    d[II_DRIVE] += rate_d * y[II_DRIVE];
    d[II_STEER] += rate_s * y[II_STEER];
}

void etd_rk4_step(double *state, double u_drive, double u_steer, double h,
                  const PlantParameters *p, const DerivedConstants *c, double load_force,
                  EtdCoefficients *w_d, EtdCoefficients *w_s) {
    double rate_d = p->resistance_drive / p->inductance_drive;
    double rate_s = p->resistance_steer / p->inductance_steer;
    double n1[TP_N_STATES], n2[TP_N_STATES], n3[TP_N_STATES], n4[TP_N_STATES];
    double a[TP_N_STATES], b[TP_N_STATES], cc[TP_N_STATES];
    double half = 0.5 * h;
    const EtdCoefficients *w[2];
    const int index[2] = {II_DRIVE, II_STEER};
    int i, k;
    /* Python memoizes the weights per (rate, h); here the last pair is kept */
    if (w_d->rate != rate_d || w_d->h != h) etd_coefficients(rate_d, h, w_d);
    if (w_s->rate != rate_s || w_s->h != h) etd_coefficients(rate_s, h, w_s);
    w[0] = w_d;
    w[1] = w_s;

    rest(state, u_drive, u_steer, p, c, load_force, rate_d, rate_s, n1);
    for (i = 0; i < TP_N_STATES; i++) a[i] = state[i] + half * n1[i];
    for (k = 0; k < 2; k++) a[index[k]] = w[k]->e_half * state[index[k]] + w[k]->q * n1[index[k]];
    rest(a, u_drive, u_steer, p, c, load_force, rate_d, rate_s, n2);
    for (i = 0; i < TP_N_STATES; i++) b[i] = state[i] + half * n2[i];
    for (k = 0; k < 2; k++) b[index[k]] = w[k]->e_half * state[index[k]] + w[k]->q * n2[index[k]];
    rest(b, u_drive, u_steer, p, c, load_force, rate_d, rate_s, n3);
    for (i = 0; i < TP_N_STATES; i++) cc[i] = state[i] + h * n3[i];
    for (k = 0; k < 2; k++)
        cc[index[k]] = w[k]->e_half * a[index[k]] + w[k]->q * (2.0 * n3[index[k]] - n1[index[k]]);
    rest(cc, u_drive, u_steer, p, c, load_force, rate_d, rate_s, n4);
    for (k = 0; k < 2; k++) {
        int j = index[k];
        /* the currents: exact for the linear part (computed before state is overwritten) */
        double out = w[k]->e_full * state[j] + w[k]->f1 * n1[j] + w[k]->f2 * (n2[j] + n3[j]) +
                     w[k]->f3 * n4[j];
        n4[j] = out; /* parked here; written back below */
    }
    for (i = 0; i < TP_N_STATES; i++) {
        if (i == II_DRIVE || i == II_STEER) continue;
        state[i] = state[i] + h / 6.0 * (n1[i] + 2.0 * (n2[i] + n3[i]) + n4[i]);
    }
    state[II_DRIVE] = n4[II_DRIVE];
    state[II_STEER] = n4[II_STEER];
}

long substep_count(double step, double max_substep) {
    double n = ceil(step / max_substep - 1e-9);
    return n < 1.0 ? 1 : (long)n;
}

long advance(double *state, double u_drive, double u_steer, double step, const PlantParameters *p,
             const DerivedConstants *c, double max_substep, double load_force,
             EtdCoefficients *w_drive, EtdCoefficients *w_steer) {
    long n = substep_count(step, max_substep);
    double h = step / (double)n;
    long k;
    for (k = 0; k < n; k++)
        etd_rk4_step(state, u_drive, u_steer, h, p, c, load_force, w_drive, w_steer);
    return n;
}

void outputs(const double *state, const PlantParameters *p, PlantOutputs *out) {
    double alpha = state[IALPHA], v = state[IV], alpha_dot = state[IALPHA_DOT];
    shaft_speeds(alpha, v, alpha_dot, p, &out->omega_drive, &out->omega_steer);
    out->x = state[IX];
    out->y = state[IY];
    out->theta = state[ITHETA];
    out->alpha = alpha;
    out->v = v;
    out->alpha_dot = alpha_dot;
    out->yaw_rate = v * tan(alpha) / p->wheelbase;
    out->i_drive = state[II_DRIVE];
    out->i_steer = state[II_STEER];
    out->beta_1 = state[IB1];
    out->beta_2 = state[IB2];
    out->beta_3 = state[IB3];
}
