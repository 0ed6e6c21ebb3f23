/*
 * wmr_core: the FMI plumbing shared by the native editions of the components (written once).
 *
 * A component (components/<name>/native/<name>.c) defines one `const wmr_component
 * WMR_COMPONENT`: its variable table (generated at build time from the Port table in
 * components/<name>/slave.py, so C and Python cannot drift), the size of its internal state and
 * its hooks. This core then does what components/fmi_support.py does for the Python editions:
 *
 * - holds every variable's value by value reference (Real and Integer as double, String as
 *   a copied string), with the start values of the table;
 * - computes outputs lazily, so an output with direct feedthrough reflects inputs set at the
 *   current communication point (get-after-set);
 * - refuses NaN/infinite inputs and parameters, non-physical parameters (the component's
 *   setup hook) and outputs that are not finite after a step, with a message naming the
 *   variable, sent through the importer's logger;
 * - saves, restores and serializes the whole state (variables + the component's internal
 *   state, a plain struct without pointers).
 *
 * wmr_fmi2.c and wmr_fmi3.c map the FMI 2.0 and FMI 3.0 functions onto this core.
 * C99, libc and libm only.
 */
#ifndef WMR_CORE_H
#define WMR_CORE_H

/* Only the FMI functions are exported (they are declared visibility("default") by the FMI
   headers); everything declared here stays inside the shared library, so a host that has
   symbols of the same names (plain names such as derivatives or outputs) cannot interpose. */
#if defined(__GNUC__) && !defined(_WIN32)
#pragma GCC visibility push(hidden)
#endif


#include <stddef.h>

/* statuses, numbered as fmi2Status and fmi3Status (OK, Warning, Discard, Error, Fatal) */
enum { WMR_OK = 0, WMR_WARNING = 1, WMR_DISCARD = 2, WMR_ERROR = 3, WMR_FATAL = 4 };

typedef enum { WMR_REAL = 0, WMR_INTEGER = 1, WMR_STRING = 2 } wmr_type;
typedef enum {
    WMR_INPUT = 0,
    WMR_OUTPUT = 1,
    WMR_PARAMETER = 2,
    WMR_LOCAL = 3,      /* Model Exchange derivatives and event indicators */
    WMR_INDEPENDENT = 4 /* FMI 3.0 time */
} wmr_causality;

typedef struct {
    const char *name;
    wmr_type type;
    wmr_causality causality;
    double start;             /* Real and Integer */
    const char *start_string; /* String */
} wmr_variable;

struct wmr_instance;

typedef struct {
    const char *model_name;
    const char *token; /* FMI 2.0 guid, FMI 3.0 instantiationToken (generated) */
    size_t n_vars;
    const wmr_variable *vars;
    size_t state_size; /* bytes of the component's internal state (no pointers inside) */
    /* Check the parameters and rebuild the internal state from them (Python: _setup).
       Returns 0, or wmr_fail(...)'s -1 with the message naming the parameter. */
    int (*setup)(struct wmr_instance *w);
    /* Outputs from the internal state and the current inputs (Python: _compute_outputs). */
    void (*outputs)(struct wmr_instance *w);
    /* Advance the internal state over one communication step (Python: _step). */
    int (*step)(struct wmr_instance *w, double t, double h);
    /* Optional (NULL: none). After a saved FMU state was restored into the instance: rebuild
       what is derived from the parameters and kept outside the state (Python:
       _restore_internal_state). On wmr_free: release that (the instance's aux). */
    void (*restored)(struct wmr_instance *w);
    void (*release)(struct wmr_instance *w);
    /* Model Exchange (n_states == 0: co-simulation only) */
    size_t n_states;
    size_t n_event_indicators;
    const unsigned *state_vrs;      /* the outputs that are the continuous states */
    const unsigned *derivative_vrs; /* their derivatives (WMR_LOCAL variables) */
    const unsigned *event_indicator_vrs; /* the event indicators (WMR_LOCAL variables) */
    void (*get_states)(const struct wmr_instance *w, double *x);
    void (*set_states)(struct wmr_instance *w, const double *x);
    void (*derivatives)(struct wmr_instance *w, double *dx);
    void (*event_indicators)(struct wmr_instance *w, double *z);
    /* at an event (fmi2NewDiscreteStates, fmi3UpdateDiscreteStates); NULL: nothing */
    void (*update_discrete_states)(struct wmr_instance *w);
} wmr_component;

extern const wmr_component WMR_COMPONENT;

/* logger: (environment, instance name, status, category, message) */
typedef void (*wmr_logger)(void *env, const char *instance, int status, const char *category,
                           const char *message);

typedef struct wmr_instance {
    const wmr_component *comp;
    char *name;
    wmr_logger log;
    void *log_env;
    int logging_on;
    double *v;   /* values by value reference (Real and Integer) */
    char **str;  /* String values by value reference (NULL for other types) */
    void *state; /* the component's internal state, comp->state_size bytes */
    void *aux;   /* the component's data derived from parameters (not in FMU states) */
    int initialized;
    int outputs_valid;
    int failed; /* an error in doStep: the instance refuses further steps until reset */
    double time;
    char message[1024];
} wmr_instance;

/* -- for the components ----------------------------------------------------------------- */
/* Format the error message (printf-style) and return -1. */
int wmr_fail(wmr_instance *w, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 2, 3)))
#endif
    ;
/* Parameter checks of components/fmi_support.py (_require_positive, ...): 0 or -1. */
int wmr_require_positive(wmr_instance *w, unsigned vr);
int wmr_require_nonnegative(wmr_instance *w, unsigned vr);
int wmr_require_choice(wmr_instance *w, unsigned vr, int lo, int hi);
/* Python float modulo (result has the sign of the divisor), for angle wrapping. */
double wmr_py_mod(double a, double b);

/* -- for the FMI wrappers --------------------------------------------------------------- */
wmr_instance *wmr_new(const char *name, wmr_logger log, void *env, int logging_on);
void wmr_free(wmr_instance *w);
int wmr_reset(wmr_instance *w);
void wmr_log(wmr_instance *w, int status, const char *category, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 4, 5)))
#endif
    ;
int wmr_get_real(wmr_instance *w, const unsigned *vr, size_t n, double *value);
int wmr_set_real(wmr_instance *w, const unsigned *vr, size_t n, const double *value);
int wmr_get_integer(wmr_instance *w, const unsigned *vr, size_t n, int *value);
int wmr_set_integer(wmr_instance *w, const unsigned *vr, size_t n, const int *value);
int wmr_get_string(wmr_instance *w, const unsigned *vr, size_t n, const char **value);
int wmr_set_string(wmr_instance *w, const unsigned *vr, size_t n, const char *const *value);
int wmr_exit_initialization(wmr_instance *w);
int wmr_do_step(wmr_instance *w, double t, double h);
int wmr_unsupported(wmr_instance *w, const char *function);

/* whole-state snapshots */
typedef struct wmr_snapshot wmr_snapshot;
wmr_snapshot *wmr_snapshot_take(wmr_instance *w);
int wmr_snapshot_restore(wmr_instance *w, const wmr_snapshot *s);
void wmr_snapshot_free(wmr_snapshot *s);
size_t wmr_snapshot_size(const wmr_snapshot *s);
void wmr_snapshot_serialize(const wmr_snapshot *s, unsigned char *out);
wmr_snapshot *wmr_snapshot_deserialize(wmr_instance *w, const unsigned char *in, size_t size);

/* Model Exchange */
int wmr_me_set_time(wmr_instance *w, double t);
int wmr_me_set_states(wmr_instance *w, const double *x, size_t n);
int wmr_me_get_states(wmr_instance *w, double *x, size_t n);
int wmr_me_get_derivatives(wmr_instance *w, double *dx, size_t n);
int wmr_me_get_event_indicators(wmr_instance *w, double *z, size_t n);
int wmr_me_update_discrete_states(wmr_instance *w);


#if defined(__GNUC__) && !defined(_WIN32)
#pragma GCC visibility pop
#endif

#endif
