/*
 * Tricycle plant, native edition: maps the FMI variables to tricycle_plant.c, as ../slave.py
 * maps them to model.py (same checks, same messages, same substep limit). The variable table
 * and the VR_* value references come from tricycle_plant_vars.h, generated at build time from
 * the Port table of ../slave.py.
 */
#include <math.h>
#include <stdio.h>

#include "tricycle_plant.h"
#include "tricycle_plant_vars.h"
#include "wmr_core.h"

/* Most integrator substeps one communication step may take (slave.py: MAX_SUBSTEPS). */
#define MAX_SUBSTEPS 400000.0

typedef struct {
    PlantParameters p;
    DerivedConstants c;
    double h_sub;
    double state[TP_N_STATES];
    int contact; /* Model Exchange: the end-stop contact mode held between events */
    EtdCoefficients w_drive, w_steer; /* the last ETDRK4 weights (Python: lru_cache) */
} PlantState;

static void read_parameters(const wmr_instance *w, PlantParameters *p) {
#define TP_READ(name) p->name = w->v[VR_##name];
    PLANT_PARAMETER_FIELDS(TP_READ)
#undef TP_READ
}

static int plant_setup(wmr_instance *w) {
    PlantState *s = (PlantState *)w->state;
    PlantParameters params;
    char why[512];
    read_parameters(w, &params);
    if (plant_check(&params, why, sizeof why) != 0)
        return wmr_fail(w, "TricyclePlant: parameter %s", why);
    if (fabs(w->v[VR_alpha0]) >= 1.4)
        return wmr_fail(w, "TricyclePlant: parameter alpha0 = %.17g: |alpha0| < 1.4",
                        w->v[VR_alpha0]);
    s->p = params;
    s->c = derived_constants(&params);
    s->h_sub = max_stable_substep(&params, &s->c);
    initial_state(&params, w->v[VR_x0], w->v[VR_y0], w->v[VR_theta0], w->v[VR_alpha0],
                  w->v[VR_v0], s->state);
    s->contact = stop_contact(s->state[IALPHA], 0.0, &params);
    s->w_drive.rate = s->w_steer.rate = -1.0; /* no weights yet */
    return 0;
}

static void plant_outputs(wmr_instance *w) {
    const PlantState *s = (const PlantState *)w->state;
    PlantOutputs o;
    outputs(s->state, &s->p, &o);
    w->v[VR_x] = o.x;
    w->v[VR_y] = o.y;
    w->v[VR_theta] = o.theta;
    w->v[VR_alpha] = o.alpha;
    w->v[VR_v] = o.v;
    w->v[VR_alpha_dot] = o.alpha_dot;
    w->v[VR_yaw_rate] = o.yaw_rate;
    w->v[VR_omega_drive] = o.omega_drive;
    w->v[VR_omega_steer] = o.omega_steer;
    w->v[VR_i_drive] = o.i_drive;
    w->v[VR_i_steer] = o.i_steer;
    w->v[VR_beta_1] = o.beta_1;
    w->v[VR_beta_2] = o.beta_2;
    w->v[VR_beta_3] = o.beta_3;
}

static int plant_step(wmr_instance *w, double t, double step_size) {
    PlantState *s = (PlantState *)w->state;
    double substeps = step_size / s->h_sub; /* advance() takes ceil() of this */
    (void)t;
    if (!(substeps <= MAX_SUBSTEPS))
        return wmr_fail(w,
                        "TricyclePlant: communication step size %.17g s needs %.3g integrator "
                        "substeps of %.3g s (set by the fastest mode of the parameters), more "
                        "than the %.0f allowed; use a smaller step",
                        step_size, isfinite(substeps) ? ceil(substeps) : substeps, s->h_sub,
                        MAX_SUBSTEPS);
    advance(s->state, w->v[VR_u_drive], w->v[VR_u_steer], step_size, &s->p, &s->c, s->h_sub,
            w->v[VR_load_force], &s->w_drive, &s->w_steer);
    return 0;
}

/* -- Model Exchange: the 11 states of model.STATE_NAMES, which are outputs of the same names */
static const unsigned STATE_VRS[TP_N_STATES] = {
    VR_x, VR_y, VR_theta, VR_alpha, VR_v, VR_alpha_dot, VR_i_drive, VR_i_steer,
    VR_beta_1, VR_beta_2, VR_beta_3};
static const unsigned DERIVATIVE_VRS[TP_N_STATES] = {
    VR_der_x, VR_der_y, VR_der_theta, VR_der_alpha, VR_der_v, VR_der_alpha_dot,
    VR_der_i_drive, VR_der_i_steer, VR_der_beta_1, VR_der_beta_2, VR_der_beta_3};

static const unsigned EVENT_INDICATOR_VRS[2] = {VR_stop_gap_upper, VR_stop_gap_lower};

static void plant_get_states(const wmr_instance *w, double *x) {
    const PlantState *s = (const PlantState *)w->state;
    int i;
    for (i = 0; i < TP_N_STATES; i++) x[i] = s->state[i];
}

static void plant_set_states(wmr_instance *w, const double *x) {
    PlantState *s = (PlantState *)w->state;
    int i;
    for (i = 0; i < TP_N_STATES; i++) s->state[i] = x[i];
}

static void plant_derivatives(wmr_instance *w, double *dx) {
    const PlantState *s = (const PlantState *)w->state;
    derivatives(s->state, w->v[VR_u_drive], w->v[VR_u_steer], &s->p, &s->c, w->v[VR_load_force],
                s->contact, dx);
}

/* The end stops' event indicators (model.stop_event_indicators): zero at a contact. */
static void plant_event_indicators(wmr_instance *w, double *z) {
    const PlantState *s = (const PlantState *)w->state;
    stop_event_indicators(s->state[IALPHA], &s->p, &z[0], &z[1]);
}

/* At an event: the contact mode from the located state (slave.py: _update_discrete_states). */
static void plant_update_discrete_states(wmr_instance *w) {
    PlantState *s = (PlantState *)w->state;
    s->contact = stop_contact(s->state[IALPHA], s->state[IALPHA_DOT], &s->p);
}

const wmr_component WMR_COMPONENT = {
    .model_name = "TricyclePlant",
    .token = WMR_TOKEN,
    .n_vars = WMR_N_VARS,
    .vars = WMR_VARIABLES,
    .state_size = sizeof(PlantState),
    .setup = plant_setup,
    .outputs = plant_outputs,
    .step = plant_step,
    .n_states = TP_N_STATES,
    .n_event_indicators = 2,
    .state_vrs = STATE_VRS,
    .derivative_vrs = DERIVATIVE_VRS,
    .event_indicator_vrs = EVENT_INDICATOR_VRS,
    .get_states = plant_get_states,
    .set_states = plant_set_states,
    .derivatives = plant_derivatives,
    .event_indicators = plant_event_indicators,
    .update_discrete_states = plant_update_discrete_states,
};
