/* wmr_core: see wmr_core.h. */
#include "wmr_core.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static char *copy_string(const char *s) {
    size_t n = strlen(s ? s : "") + 1;
    char *out = (char *)malloc(n);
    if (out) memcpy(out, s ? s : "", n);
    return out;
}

void wmr_log(wmr_instance *w, int status, const char *category, const char *fmt, ...) {
    char text[2048];
    va_list ap;
    if (!w->log) return;
    /* errors always reach the logger (the importer needs the reason); the rest only when
       logging is on */
    if (!w->logging_on && status < WMR_ERROR) return;
    va_start(ap, fmt);
    vsnprintf(text, sizeof text, fmt, ap);
    va_end(ap);
    w->log(w->log_env, w->name, status, category, text);
}

int wmr_fail(wmr_instance *w, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(w->message, sizeof w->message, fmt, ap);
    va_end(ap);
    return -1;
}

static int error_status(wmr_instance *w) {
    wmr_log(w, WMR_ERROR, "logStatusError", "%s", w->message);
    return WMR_ERROR;
}

int wmr_require_positive(wmr_instance *w, unsigned vr) {
    if (!(w->v[vr] > 0.0))
        return wmr_fail(w, "%s: parameter %s = %.17g: must be > 0", w->comp->model_name,
                        w->comp->vars[vr].name, w->v[vr]);
    return 0;
}

int wmr_require_nonnegative(wmr_instance *w, unsigned vr) {
    if (!(w->v[vr] >= 0.0))
        return wmr_fail(w, "%s: parameter %s = %.17g: must be >= 0", w->comp->model_name,
                        w->comp->vars[vr].name, w->v[vr]);
    return 0;
}

int wmr_require_choice(wmr_instance *w, unsigned vr, int lo, int hi) {
    double value = w->v[vr];
    if (!(value >= lo && value <= hi && value == floor(value))) {
        if (hi == lo + 1) /* Python's _require_choice: "must be 0 or 1" */
            return wmr_fail(w, "%s: parameter %s = %.17g: must be %d or %d", w->comp->model_name,
                            w->comp->vars[vr].name, value, lo, hi);
        return wmr_fail(w, "%s: parameter %s = %.17g: must be an integer from %d to %d",
                        w->comp->model_name, w->comp->vars[vr].name, value, lo, hi);
    }
    return 0;
}

double wmr_py_mod(double a, double b) {
    double r = fmod(a, b);
    if (r != 0.0) {
        if ((r < 0.0) != (b < 0.0)) r += b;
    } else {
        r = copysign(0.0, b);
    }
    return r;
}

static void load_start_values(wmr_instance *w) {
    size_t i;
    for (i = 0; i < w->comp->n_vars; i++) {
        const wmr_variable *var = &w->comp->vars[i];
        w->v[i] = var->start;
        if (var->type == WMR_STRING) {
            free(w->str[i]);
            w->str[i] = copy_string(var->start_string);
        }
    }
    memset(w->state, 0, w->comp->state_size ? w->comp->state_size : 1);
    w->initialized = 0;
    w->outputs_valid = 0;
    w->failed = 0;
    w->time = 0.0;
    w->message[0] = '\0';
    /* every component's state follows from its parameters' start values (as in Python) */
    if (w->comp->setup(w) != 0)
        wmr_log(w, WMR_WARNING, "logStatusWarning", "start values: %s", w->message);
}

wmr_instance *wmr_new(const char *name, wmr_logger log, void *env, int logging_on) {
    const wmr_component *comp = &WMR_COMPONENT;
    wmr_instance *w = (wmr_instance *)calloc(1, sizeof *w);
    if (!w) return NULL;
    w->comp = comp;
    w->name = copy_string(name);
    w->log = log;
    w->log_env = env;
    w->logging_on = logging_on;
    w->v = (double *)calloc(comp->n_vars, sizeof(double));
    w->str = (char **)calloc(comp->n_vars, sizeof(char *));
    w->state = calloc(1, comp->state_size ? comp->state_size : 1);
    if (!w->name || !w->v || !w->str || !w->state) {
        wmr_free(w);
        return NULL;
    }
    load_start_values(w);
    return w;
}

void wmr_free(wmr_instance *w) {
    size_t i;
    if (!w) return;
    if (w->comp->release) w->comp->release(w);
    if (w->str)
        for (i = 0; i < w->comp->n_vars; i++) free(w->str[i]);
    free(w->str);
    free(w->v);
    free(w->state);
    free(w->name);
    free(w);
}

int wmr_reset(wmr_instance *w) {
    load_start_values(w);
    return WMR_OK;
}

/* The outputs, computed from the current state and inputs if stale (Python: _outputs_now). */
static void refresh_outputs(wmr_instance *w) {
    if (w->outputs_valid) return;
    if (!w->initialized) {
        /* initialization mode: outputs follow the start values and parameters set so far; a
           half-set parameter combination may not check yet, it is checked on exit */
        char saved[sizeof w->message];
        memcpy(saved, w->message, sizeof saved);
        (void)w->comp->setup(w);
        memcpy(w->message, saved, sizeof saved);
    }
    w->comp->outputs(w);
    w->outputs_valid = 1;
}

static int check_vr(wmr_instance *w, unsigned vr, wmr_type type, const char *function) {
    if (vr >= w->comp->n_vars) {
        wmr_fail(w, "%s: %s: unknown value reference %u", w->comp->model_name, function, vr);
        return -1;
    }
    if (w->comp->vars[vr].type != type) {
        wmr_fail(w, "%s: %s: variable %s (value reference %u) has another type",
                 w->comp->model_name, function, w->comp->vars[vr].name, vr);
        return -1;
    }
    return 0;
}

static int index_of(const unsigned *vrs, size_t n, unsigned vr) {
    size_t i;
    for (i = 0; i < n; i++)
        if (vrs[i] == vr) return (int)i;
    return -1;
}

static int get_values(wmr_instance *w, const unsigned *vr, size_t n, double *value, wmr_type type,
                      const char *function) {
    size_t i;
    double dx[64], z[64];
    int have_dx = 0, have_z = 0;
    const wmr_component *comp = w->comp;
    for (i = 0; i < n; i++) {
        const wmr_variable *var;
        if (check_vr(w, vr[i], type, function)) return error_status(w);
        var = &w->comp->vars[vr[i]];
        if (var->causality == WMR_OUTPUT) {
            refresh_outputs(w);
        } else if (var->causality == WMR_INDEPENDENT) {
            w->v[vr[i]] = w->time;
        } else if (var->causality == WMR_LOCAL && comp->n_states <= 64 &&
                   comp->n_event_indicators <= 64) {
            /* Model Exchange: the derivatives and event indicators at the current state */
            int k = index_of(comp->derivative_vrs, comp->n_states, vr[i]);
            int e = index_of(comp->event_indicator_vrs, comp->n_event_indicators, vr[i]);
            if (k >= 0) {
                if (!have_dx) comp->derivatives(w, dx);
                have_dx = 1;
                w->v[vr[i]] = dx[k];
            } else if (e >= 0) {
                if (!have_z) comp->event_indicators(w, z);
                have_z = 1;
                w->v[vr[i]] = z[e];
            }
        }
        value[i] = w->v[vr[i]];
    }
    return WMR_OK;
}

int wmr_get_real(wmr_instance *w, const unsigned *vr, size_t n, double *value) {
    return get_values(w, vr, n, value, WMR_REAL, "get Real");
}

static int set_values(wmr_instance *w, const unsigned *vr, size_t n, const double *value,
                      wmr_type type, const char *function) {
    size_t i;
    for (i = 0; i < n; i++) {
        const wmr_variable *var;
        if (check_vr(w, vr[i], type, function)) return error_status(w);
        var = &w->comp->vars[vr[i]];
        if (var->causality == WMR_OUTPUT || var->causality == WMR_LOCAL ||
            var->causality == WMR_INDEPENDENT) {
            wmr_fail(w, "%s: %s: variable %s is an output and cannot be set", w->comp->model_name,
                     function, var->name);
            return error_status(w);
        }
        if (var->causality == WMR_PARAMETER && w->initialized) {
            wmr_fail(w, "%s: %s: parameter %s is fixed after initialization",
                     w->comp->model_name, function, var->name);
            return error_status(w);
        }
    }
    for (i = 0; i < n; i++) w->v[vr[i]] = value[i];
    w->outputs_valid = 0; /* outputs may depend directly on these values */
    return WMR_OK;
}

int wmr_set_real(wmr_instance *w, const unsigned *vr, size_t n, const double *value) {
    return set_values(w, vr, n, value, WMR_REAL, "set Real");
}

int wmr_get_integer(wmr_instance *w, const unsigned *vr, size_t n, int *value) {
    size_t i;
    for (i = 0; i < n; i++) {
        double d;
        int status = get_values(w, vr + i, 1, &d, WMR_INTEGER, "get Integer");
        if (status != WMR_OK) return status;
        value[i] = (int)d;
    }
    return WMR_OK;
}

int wmr_set_integer(wmr_instance *w, const unsigned *vr, size_t n, const int *value) {
    size_t i;
    for (i = 0; i < n; i++) {
        double d = (double)value[i];
        int status = set_values(w, vr + i, 1, &d, WMR_INTEGER, "set Integer");
        if (status != WMR_OK) return status;
    }
    return WMR_OK;
}

int wmr_get_string(wmr_instance *w, const unsigned *vr, size_t n, const char **value) {
    size_t i;
    for (i = 0; i < n; i++) {
        if (check_vr(w, vr[i], WMR_STRING, "get String")) return error_status(w);
        value[i] = w->str[vr[i]];
    }
    return WMR_OK;
}

int wmr_set_string(wmr_instance *w, const unsigned *vr, size_t n, const char *const *value) {
    size_t i;
    for (i = 0; i < n; i++) {
        double unused = 0.0;
        char *copy;
        if (check_vr(w, vr[i], WMR_STRING, "set String")) return error_status(w);
        if (set_values(w, vr + i, 1, &unused, WMR_STRING, "set String") != WMR_OK)
            return WMR_ERROR;
        copy = copy_string(value[i]);
        if (!copy) {
            wmr_fail(w, "%s: out of memory", w->comp->model_name);
            return error_status(w);
        }
        free(w->str[vr[i]]);
        w->str[vr[i]] = copy;
    }
    return WMR_OK;
}

/* Python: _check_finite over the given causalities. */
static int check_finite(wmr_instance *w, int with_parameters) {
    size_t i;
    for (i = 0; i < w->comp->n_vars; i++) {
        const wmr_variable *var = &w->comp->vars[i];
        if (var->type == WMR_STRING) continue;
        if (var->causality == WMR_INPUT || (with_parameters && var->causality == WMR_PARAMETER)) {
            if (!isfinite(w->v[i]))
                return wmr_fail(w, "%s: variable %s = %g is not finite", w->comp->model_name,
                                var->name, w->v[i]);
        }
    }
    return 0;
}

int wmr_exit_initialization(wmr_instance *w) {
    if (check_finite(w, 1) != 0 || w->comp->setup(w) != 0) return error_status(w);
    w->initialized = 1;
    w->outputs_valid = 0;
    return WMR_OK;
}

int wmr_do_step(wmr_instance *w, double t, double h) {
    size_t i;
    if (w->failed) {
        wmr_fail(w, "%s: an earlier step failed; reset the instance first", w->comp->model_name);
        return error_status(w);
    }
    if (!w->initialized && wmr_exit_initialization(w) != WMR_OK) return WMR_ERROR;
    if (!(h > 0.0 && isfinite(h))) {
        wmr_fail(w, "%s: communication step size %.17g: must be > 0 and finite",
                 w->comp->model_name, h);
        return error_status(w);
    }
    if (check_finite(w, 0) != 0 || w->comp->step(w, t, h) != 0) {
        w->failed = 1;
        return error_status(w);
    }
    w->comp->outputs(w);
    w->outputs_valid = 1;
    /* a state that overflowed is reported, naming the output, instead of handed on as NaN */
    for (i = 0; i < w->comp->n_vars; i++) {
        const wmr_variable *var = &w->comp->vars[i];
        if (var->causality == WMR_OUTPUT && var->type != WMR_STRING && !isfinite(w->v[i])) {
            w->outputs_valid = 0;
            w->failed = 1;
            wmr_fail(w,
                     "%s: output %s = %g is not finite after the step from t = %.17g s (step "
                     "size %.17g s)",
                     w->comp->model_name, var->name, w->v[i], t, h);
            return error_status(w);
        }
    }
    w->time = t + h;
    return WMR_OK;
}

int wmr_unsupported(wmr_instance *w, const char *function) {
    wmr_fail(w, "%s: %s is not supported by this FMU", w->comp->model_name, function);
    return error_status(w);
}

/* -- snapshots: the values, the strings, the flags and the internal state ----------------- */
struct wmr_snapshot {
    size_t n_vars, state_size;
    int initialized, outputs_valid, failed;
    double time;
    double *v;
    char **str;
    unsigned char *state;
};

void wmr_snapshot_free(wmr_snapshot *s) {
    size_t i;
    if (!s) return;
    if (s->str)
        for (i = 0; i < s->n_vars; i++) free(s->str[i]);
    free(s->str);
    free(s->v);
    free(s->state);
    free(s);
}

static wmr_snapshot *snapshot_alloc(size_t n_vars, size_t state_size) {
    wmr_snapshot *s = (wmr_snapshot *)calloc(1, sizeof *s);
    if (!s) return NULL;
    s->n_vars = n_vars;
    s->state_size = state_size;
    s->v = (double *)calloc(n_vars ? n_vars : 1, sizeof(double));
    s->str = (char **)calloc(n_vars ? n_vars : 1, sizeof(char *));
    s->state = (unsigned char *)calloc(1, state_size ? state_size : 1);
    if (!s->v || !s->str || !s->state) {
        wmr_snapshot_free(s);
        return NULL;
    }
    return s;
}

wmr_snapshot *wmr_snapshot_take(wmr_instance *w) {
    size_t i;
    wmr_snapshot *s = snapshot_alloc(w->comp->n_vars, w->comp->state_size);
    if (!s) return NULL;
    memcpy(s->v, w->v, w->comp->n_vars * sizeof(double));
    for (i = 0; i < w->comp->n_vars; i++)
        if (w->str[i]) {
            s->str[i] = copy_string(w->str[i]);
            if (!s->str[i]) {
                wmr_snapshot_free(s);
                return NULL;
            }
        }
    memcpy(s->state, w->state, w->comp->state_size);
    s->initialized = w->initialized;
    s->outputs_valid = w->outputs_valid;
    s->failed = w->failed;
    s->time = w->time;
    return s;
}

int wmr_snapshot_restore(wmr_instance *w, const wmr_snapshot *s) {
    size_t i;
    if (s->n_vars != w->comp->n_vars || s->state_size != w->comp->state_size) {
        wmr_fail(w, "%s: the FMU state was saved by another model", w->comp->model_name);
        return error_status(w);
    }
    memcpy(w->v, s->v, s->n_vars * sizeof(double));
    for (i = 0; i < s->n_vars; i++)
        if (s->str[i]) {
            char *copy = copy_string(s->str[i]);
            if (!copy) {
                wmr_fail(w, "%s: out of memory", w->comp->model_name);
                return error_status(w);
            }
            free(w->str[i]);
            w->str[i] = copy;
        }
    memcpy(w->state, s->state, s->state_size);
    w->initialized = s->initialized;
    w->outputs_valid = s->outputs_valid;
    w->failed = s->failed;
    w->time = s->time;
    if (w->comp->restored) w->comp->restored(w);
    return WMR_OK;
}

/* Serialized layout: magic, n_vars, state_size, flags, time, values, state, then per String
   variable its length and bytes. Native byte order (a state moves between instances of the
   same binary, as FMI intends). */
static const char MAGIC[8] = {'W', 'M', 'R', 'S', 'T', 'A', 'T', '1'};

size_t wmr_snapshot_size(const wmr_snapshot *s) {
    size_t i, size = sizeof MAGIC + 2 * sizeof(size_t) + 3 * sizeof(int) + sizeof(double) +
                     s->n_vars * sizeof(double) + s->state_size;
    for (i = 0; i < s->n_vars; i++)
        if (s->str[i]) size += sizeof(size_t) + strlen(s->str[i]);
    return size;
}

#define PUT(ptr, value)                          \
    do {                                         \
        memcpy((ptr), &(value), sizeof(value));  \
        (ptr) += sizeof(value);                  \
    } while (0)

void wmr_snapshot_serialize(const wmr_snapshot *s, unsigned char *out) {
    size_t i;
    memcpy(out, MAGIC, sizeof MAGIC);
    out += sizeof MAGIC;
    PUT(out, s->n_vars);
    PUT(out, s->state_size);
    PUT(out, s->initialized);
    PUT(out, s->outputs_valid);
    PUT(out, s->failed);
    PUT(out, s->time);
    memcpy(out, s->v, s->n_vars * sizeof(double));
    out += s->n_vars * sizeof(double);
    memcpy(out, s->state, s->state_size);
    out += s->state_size;
    for (i = 0; i < s->n_vars; i++)
        if (s->str[i]) {
            size_t len = strlen(s->str[i]);
            PUT(out, len);
            memcpy(out, s->str[i], len);
            out += len;
        }
}

wmr_snapshot *wmr_snapshot_deserialize(wmr_instance *w, const unsigned char *in, size_t size) {
    const unsigned char *end = in + size;
    size_t n_vars, state_size, i;
    wmr_snapshot *s;
    size_t fixed = sizeof MAGIC + 2 * sizeof(size_t);
    if (size < fixed || memcmp(in, MAGIC, sizeof MAGIC) != 0) goto bad;
    in += sizeof MAGIC;
    memcpy(&n_vars, in, sizeof n_vars);
    in += sizeof n_vars;
    memcpy(&state_size, in, sizeof state_size);
    in += sizeof state_size;
    if (n_vars != w->comp->n_vars || state_size != w->comp->state_size) goto bad;
    if ((size_t)(end - in) < 3 * sizeof(int) + sizeof(double) + n_vars * sizeof(double) +
                                 state_size)
        goto bad;
    s = snapshot_alloc(n_vars, state_size);
    if (!s) goto bad;
    memcpy(&s->initialized, in, sizeof(int));
    in += sizeof(int);
    memcpy(&s->outputs_valid, in, sizeof(int));
    in += sizeof(int);
    memcpy(&s->failed, in, sizeof(int));
    in += sizeof(int);
    memcpy(&s->time, in, sizeof(double));
    in += sizeof(double);
    memcpy(s->v, in, n_vars * sizeof(double));
    in += n_vars * sizeof(double);
    memcpy(s->state, in, state_size);
    in += state_size;
    for (i = 0; i < n_vars; i++) {
        size_t len;
        if (w->comp->vars[i].type != WMR_STRING) continue;
        if ((size_t)(end - in) < sizeof len) break;
        memcpy(&len, in, sizeof len);
        in += sizeof len;
        if ((size_t)(end - in) < len) break;
        s->str[i] = (char *)malloc(len + 1);
        if (!s->str[i]) break;
        memcpy(s->str[i], in, len);
        s->str[i][len] = '\0';
        in += len;
    }
    if (i != n_vars || in != end) {
        wmr_snapshot_free(s);
        goto bad;
    }
    return s;
bad:
    wmr_fail(w, "%s: the serialized FMU state is not one of this model's (%zu bytes)",
             w->comp->model_name, size);
    wmr_log(w, WMR_ERROR, "logStatusError", "%s", w->message);
    return NULL;
}

/* -- Model Exchange ----------------------------------------------------------------------- */
static int me_count(wmr_instance *w, size_t n, size_t expected, const char *what) {
    if (n != expected) {
        wmr_fail(w, "%s: %s: %zu values given, the model has %zu", w->comp->model_name, what, n,
                 expected);
        return error_status(w);
    }
    return WMR_OK;
}

int wmr_me_set_time(wmr_instance *w, double t) {
    w->time = t;
    return WMR_OK;
}

int wmr_me_set_states(wmr_instance *w, const double *x, size_t n) {
    if (me_count(w, n, w->comp->n_states, "continuous states") != WMR_OK) return WMR_ERROR;
    w->comp->set_states(w, x);
    w->outputs_valid = 0;
    return WMR_OK;
}

int wmr_me_get_states(wmr_instance *w, double *x, size_t n) {
    if (me_count(w, n, w->comp->n_states, "continuous states") != WMR_OK) return WMR_ERROR;
    w->comp->get_states(w, x);
    return WMR_OK;
}

int wmr_me_get_derivatives(wmr_instance *w, double *dx, size_t n) {
    size_t i;
    if (me_count(w, n, w->comp->n_states, "derivatives") != WMR_OK) return WMR_ERROR;
    if (check_finite(w, 0) != 0) return error_status(w);
    w->comp->derivatives(w, dx);
    for (i = 0; i < n; i++)
        if (!isfinite(dx[i])) {
            wmr_fail(w, "%s: derivative %s = %g is not finite at t = %.17g s",
                     w->comp->model_name, w->comp->vars[w->comp->derivative_vrs[i]].name, dx[i],
                     w->time);
            return error_status(w);
        }
    return WMR_OK;
}

int wmr_me_get_event_indicators(wmr_instance *w, double *z, size_t n) {
    if (me_count(w, n, w->comp->n_event_indicators, "event indicators") != WMR_OK)
        return WMR_ERROR;
    if (n) w->comp->event_indicators(w, z);
    return WMR_OK;
}

int wmr_me_update_discrete_states(wmr_instance *w) {
    if (w->comp->update_discrete_states) w->comp->update_discrete_states(w);
    w->outputs_valid = 0;
    return WMR_OK;
}
