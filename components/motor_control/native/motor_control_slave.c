/*
 * Motor-control loops, native edition: maps the FMI variables to motor_control.c, as
 * ../slave.py maps them to model.py. VR_* and the variable table: motor_control_vars.h,
 * generated at build time from the Port table of ../slave.py.
 */
#include "motor_control.h"
#include "motor_control_vars.h"
#include "wmr_core.h"

typedef struct {
    VelocityLoop drive, steer;
    int started; /* Omega(0) and the reference models start at the first step */
    double omega_drive_model, omega_steer_model, alpha_model;
} MotorState;

static const unsigned POSITIVE[] = {VR_ka, VR_kv, VR_kp, VR_gear_drive, VR_gear_steer, VR_r,
                                    VR_voltage_limit};

static int motor_setup(wmr_instance *w) {
    MotorState *s = (MotorState *)w->state;
    unsigned i;
    for (i = 0; i < sizeof POSITIVE / sizeof POSITIVE[0]; i++)
        if (wmr_require_positive(w, POSITIVE[i]) != 0) return -1;
    if (wmr_require_choice(w, VR_steer_mode, 0, 1) != 0) return -1;
    s->drive.integral = s->drive.omega_initial = 0.0;
    s->steer.integral = s->steer.omega_initial = 0.0;
    s->started = 0;
    s->omega_drive_model = s->omega_steer_model = s->alpha_model = 0.0;
    return 0;
}

static void targets(const wmr_instance *w, double *drive, double *steer) {
    const double *v = w->v;
    *drive = drive_velocity_reference(v[VR_v_ref], v[VR_alpha], v[VR_r], v[VR_gear_drive]);
    if (v[VR_steer_mode] == 1.0)
        *steer = v[VR_omega_steer_ref];
    else
        *steer = steering_velocity_reference(v[VR_alpha_ref], v[VR_alpha], v[VR_kp],
                                             v[VR_gear_steer]);
}

static void start(wmr_instance *w) {
    MotorState *s = (MotorState *)w->state;
    s->drive.omega_initial = w->v[VR_omega_drive];
    s->steer.omega_initial = w->v[VR_omega_steer];
    s->omega_drive_model = w->v[VR_omega_drive];
    s->omega_steer_model = w->v[VR_omega_steer];
    s->alpha_model = w->v[VR_alpha];
    s->started = 1;
}

static void motor_outputs(wmr_instance *w) {
    const MotorState *s = (const MotorState *)w->state;
    double *v = w->v;
    double drive_target, steer_target, u_drive, u_steer;
    targets(w, &drive_target, &steer_target);
    if (s->started) {
        u_drive = velocity_loop_voltage(&s->drive, v[VR_omega_drive], v[VR_ka], v[VR_kv]);
        u_steer = velocity_loop_voltage(&s->steer, v[VR_omega_steer], v[VR_ka], v[VR_kv]);
        v[VR_omega_steer_model] = s->omega_steer_model;
        v[VR_omega_drive_model] = s->omega_drive_model;
        v[VR_alpha_model] = s->alpha_model;
    } else {
        /* before the first step Omega(0) is the current measurement: eq. (7) gives 0 V */
        u_drive = u_steer = 0.0;
        v[VR_omega_steer_model] = v[VR_omega_steer];
        v[VR_omega_drive_model] = v[VR_omega_drive];
        v[VR_alpha_model] = v[VR_alpha];
    }
    v[VR_u_drive] = clip(u_drive, v[VR_voltage_limit]);
    v[VR_u_steer] = clip(u_steer, v[VR_voltage_limit]);
    v[VR_omega_steer_target] = steer_target;
    v[VR_omega_drive_target] = drive_target;
}

static int motor_step(wmr_instance *w, double t, double step_size) {
    MotorState *s = (MotorState *)w->state;
    const double *v = w->v;
    double drive_target, steer_target, alpha_cmd;
    double h = step_size, ka = v[VR_ka], kv = v[VR_kv], u_max = v[VR_voltage_limit];
    (void)t;
    if (!s->started) start(w);
    targets(w, &drive_target, &steer_target);
    velocity_loop_update(&s->drive, drive_target, v[VR_omega_drive], ka, kv, u_max, h);
    velocity_loop_update(&s->steer, steer_target, v[VR_omega_steer], ka, kv, u_max, h);
    s->omega_drive_model = first_order_step(s->omega_drive_model, drive_target, kv, h);
    s->omega_steer_model = first_order_step(s->omega_steer_model, steer_target, kv, h);
    alpha_cmd = v[VR_steer_mode] == 0.0 ? v[VR_alpha_ref] : s->alpha_model;
    s->alpha_model = first_order_step(s->alpha_model, alpha_cmd, v[VR_kp], h);
    return 0;
}

const wmr_component WMR_COMPONENT = {
    .model_name = "MotorControl",
    .token = WMR_TOKEN,
    .n_vars = WMR_N_VARS,
    .vars = WMR_VARIABLES,
    .state_size = sizeof(MotorState),
    .setup = motor_setup,
    .outputs = motor_outputs,
    .step = motor_step,
};
