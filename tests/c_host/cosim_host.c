/*
 * A minimal FMI 2.0 co-simulation host in C: loads FMUs that were unzipped beforehand, connects
 * Real outputs to Real inputs and steps them with a fixed step, Gauss-Seidel or Jacobi, making
 * the same calls in the same order as wmr_cosim.master (so the numbers can be compared with it
 * exactly). Used by tests/test_importers.py; compiled there with
 *
 *     gcc -std=c99 -O2 -I<fmpy>/c-code cosim_host.c -o cosim_host -ldl
 *
 * against fmpy's copy of the FMI 2.0 headers. pythonfmu FMUs also need the environment that
 * `wmr-cosim host-env` prints (LD_PRELOAD, PYTHONHOME, PYTHONPATH).
 *
 * Usage: cosim_host CONFIG OUTPUT.csv
 *
 * CONFIG is a text file, one directive per line ('#' starts a comment line):
 *
 *   t0 T                       start time [s]
 *   step H                     base communication step [s]
 *   steps N                    number of base steps
 *   algorithm gauss-seidel|jacobi
 *   record_every K             a row every K base steps (and after the last one)
 *   slots S                    size of the value table (slot 0 is time)
 *   instance NAME MULTIPLE GUID MODEL_IDENTIFIER UNZIPDIR RESOURCE_URI
 *                              instances are numbered 0, 1, ... in the order given
 *   param I R|I|B VR VALUE     parameter or start value, set in initialization mode
 *   read I VR SLOT             output VR of instance I is read into SLOT after each of its steps
 *   feed I VR SLOT             input VR of instance I is set from SLOT before each of its steps
 *   const I VR VALUE           input VR of instance I is set to VALUE before each of its steps
 *   stepsource I VR TIME BEFORE AFTER
 *                              input VR of instance I is set to BEFORE for t < TIME, AFTER
 *                              from t >= TIME on (t: the communication point of its step), as
 *                              the master's step source
 *   order I ...                execution order (Gauss-Seidel; also the initial propagation)
 *   record SLOT NAME           a column of the output (time is always the first)
 *
 * The feeds of one instance (feed, const and stepsource lines, in the order given) are set with one
 * fmi2SetReal call, its reads with one fmi2GetReal call, as the master does.
 */
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "fmi2FunctionTypes.h"

#define MAX_INSTANCES 16
#define MAX_PORTS 256
#define MAX_PARAMS 256
#define MAX_RECORD 256
#define MAX_LINE 8192

typedef struct {
    char name[256];
    int multiple;
    char guid[256];
    char model_id[256];
    char unzipdir[4096];
    char resource_uri[4096];
    void *lib;
    fmi2Component c;
    fmi2InstantiateTYPE *instantiate;
    fmi2SetupExperimentTYPE *setup_experiment;
    fmi2EnterInitializationModeTYPE *enter_init;
    fmi2ExitInitializationModeTYPE *exit_init;
    fmi2TerminateTYPE *terminate;
    fmi2FreeInstanceTYPE *free_instance;
    fmi2DoStepTYPE *do_step;
    fmi2SetRealTYPE *set_real;
    fmi2GetRealTYPE *get_real;
    fmi2SetIntegerTYPE *set_integer;
    fmi2SetBooleanTYPE *set_boolean;
    /* inputs: vr, and a slot (>= 0) or a constant (slot -1) */
    int n_in;
    fmi2ValueReference in_vr[MAX_PORTS];
    int in_slot[MAX_PORTS];
    double in_const[MAX_PORTS]; /* the constant, or a step source's value after its time */
    double in_step_time[MAX_PORTS], in_step_before[MAX_PORTS]; /* step sources (slot -2) */
    fmi2Real in_buf[MAX_PORTS];
    /* outputs read into slots */
    int n_out;
    fmi2ValueReference out_vr[MAX_PORTS];
    int out_slot[MAX_PORTS];
    fmi2Real out_buf[MAX_PORTS];
    /* parameters */
    int n_par;
    char par_type[MAX_PARAMS];
    fmi2ValueReference par_vr[MAX_PARAMS];
    double par_value[MAX_PARAMS];
} Instance;

static Instance inst[MAX_INSTANCES];
static int n_inst = 0;
static int order[MAX_INSTANCES];
static int n_order = 0;
static double *state = NULL;
static int n_slots = 1;
static int record_slot[MAX_RECORD];
static char record_name[MAX_RECORD][256];
static int n_record = 0;

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                   fmi2String category, fmi2String message, ...) {
    va_list args;
    (void)env;
    fprintf(stderr, "[%s %d %s] ", name ? name : "?", (int)status, category ? category : "-");
    va_start(args, message);
    vfprintf(stderr, message ? message : "", args);
    va_end(args);
    fputc('\n', stderr);
}

static void die(const char *what, const char *detail) {
    fprintf(stderr, "cosim_host: %s%s%s\n", what, detail ? ": " : "", detail ? detail : "");
    exit(2);
}

static void check(fmi2Status status, const Instance *in, const char *call, double t) {
    if (status > fmi2Warning) {
        fprintf(stderr, "cosim_host: %s returned status %d for instance %s at t=%.17g\n", call,
                (int)status, in->name, t);
        exit(3);
    }
}

static void *symbol(Instance *in, const char *name) {
    void *f = dlsym(in->lib, name);
    if (!f) die("missing FMI function", name);
    return f;
}

static void load(Instance *in, const fmi2CallbackFunctions *callbacks) {
    char path[8192];
    snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", in->unzipdir, in->model_id);
    /* RTLD_LOCAL: each pythonfmu FMU carries its own copy of the same exported names */
    in->lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!in->lib) die("dlopen failed", dlerror());
    in->instantiate = (fmi2InstantiateTYPE *)symbol(in, "fmi2Instantiate");
    in->setup_experiment = (fmi2SetupExperimentTYPE *)symbol(in, "fmi2SetupExperiment");
    in->enter_init = (fmi2EnterInitializationModeTYPE *)symbol(in, "fmi2EnterInitializationMode");
    in->exit_init = (fmi2ExitInitializationModeTYPE *)symbol(in, "fmi2ExitInitializationMode");
    in->terminate = (fmi2TerminateTYPE *)symbol(in, "fmi2Terminate");
    in->free_instance = (fmi2FreeInstanceTYPE *)symbol(in, "fmi2FreeInstance");
    in->do_step = (fmi2DoStepTYPE *)symbol(in, "fmi2DoStep");
    in->set_real = (fmi2SetRealTYPE *)symbol(in, "fmi2SetReal");
    in->get_real = (fmi2GetRealTYPE *)symbol(in, "fmi2GetReal");
    in->set_integer = (fmi2SetIntegerTYPE *)symbol(in, "fmi2SetInteger");
    in->set_boolean = (fmi2SetBooleanTYPE *)symbol(in, "fmi2SetBoolean");
    in->c = in->instantiate(in->name, fmi2CoSimulation, in->guid, in->resource_uri, callbacks,
                            fmi2False, fmi2True);
    if (!in->c) die("fmi2Instantiate returned NULL for", in->name);
}

static void set_inputs(Instance *in, double t) {
    int j;
    if (!in->n_in) return;
    for (j = 0; j < in->n_in; ++j) {
        if (in->in_slot[j] >= 0)
            in->in_buf[j] = state[in->in_slot[j]];
        else if (in->in_slot[j] == -2)
            in->in_buf[j] = t >= in->in_step_time[j] ? in->in_const[j] : in->in_step_before[j];
        else
            in->in_buf[j] = in->in_const[j];
    }
    check(in->set_real(in->c, in->in_vr, (size_t)in->n_in, in->in_buf), in, "fmi2SetReal", t);
}

static void read_outputs(Instance *in, double t) {
    int j;
    if (!in->n_out) return;
    check(in->get_real(in->c, in->out_vr, (size_t)in->n_out, in->out_buf), in, "fmi2GetReal", t);
    for (j = 0; j < in->n_out; ++j) state[in->out_slot[j]] = in->out_buf[j];
}

static void write_row(FILE *out) {
    int k;
    fprintf(out, "%.17g", state[0]);
    for (k = 0; k < n_record; ++k) fprintf(out, ",%.17g", state[record_slot[k]]);
    fputc('\n', out);
}

int main(int argc, char **argv) {
    FILE *cfg, *out;
    char line[MAX_LINE];
    double t0 = 0.0, h = 0.0;
    long steps = 0, record_every = 1, n, next_record;
    int jacobi = 0, i, k;
    fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};

    if (argc != 3) die("usage: cosim_host CONFIG OUTPUT.csv", NULL);
    cfg = fopen(argv[1], "r");
    if (!cfg) die("cannot open", argv[1]);
    while (fgets(line, sizeof line, cfg)) {
        char key[64];
        int used = 0;
        line[strcspn(line, "\r\n")] = '\0';
        if (line[0] == '#' || sscanf(line, "%63s%n", key, &used) != 1) continue;
        const char *rest = line + used;
        if (!strcmp(key, "t0")) {
            t0 = strtod(rest, NULL);
        } else if (!strcmp(key, "step")) {
            h = strtod(rest, NULL);
        } else if (!strcmp(key, "steps")) {
            steps = strtol(rest, NULL, 10);
        } else if (!strcmp(key, "record_every")) {
            record_every = strtol(rest, NULL, 10);
        } else if (!strcmp(key, "slots")) {
            n_slots = (int)strtol(rest, NULL, 10);
        } else if (!strcmp(key, "algorithm")) {
            jacobi = strstr(rest, "jacobi") != NULL;
        } else if (!strcmp(key, "instance")) {
            Instance *in;
            if (n_inst == MAX_INSTANCES) die("too many instances", NULL);
            in = &inst[n_inst++];
            if (sscanf(rest, "%255s %d %255s %255s %4095s %4095s", in->name, &in->multiple,
                       in->guid, in->model_id, in->unzipdir, in->resource_uri) != 6)
                die("bad instance line", line);
        } else if (!strcmp(key, "param")) {
            int index;
            char type;
            unsigned vr;
            double value;
            Instance *in;
            if (sscanf(rest, "%d %c %u %lf", &index, &type, &vr, &value) != 4)
                die("bad param line", line);
            in = &inst[index];
            in->par_type[in->n_par] = type;
            in->par_vr[in->n_par] = vr;
            in->par_value[in->n_par++] = value;
        } else if (!strcmp(key, "read")) {
            int index, slot;
            unsigned vr;
            Instance *in;
            if (sscanf(rest, "%d %u %d", &index, &vr, &slot) != 3) die("bad read line", line);
            in = &inst[index];
            in->out_vr[in->n_out] = vr;
            in->out_slot[in->n_out++] = slot;
        } else if (!strcmp(key, "feed") || !strcmp(key, "const")) {
            int index;
            unsigned vr;
            double value;
            Instance *in;
            if (sscanf(rest, "%d %u %lf", &index, &vr, &value) != 3) die("bad feed line", line);
            in = &inst[index];
            in->in_vr[in->n_in] = vr;
            in->in_slot[in->n_in] = key[0] == 'f' ? (int)value : -1;
            in->in_const[in->n_in++] = value;
        } else if (!strcmp(key, "stepsource")) {
            int index;
            unsigned vr;
            double time, before, after;
            Instance *in;
            if (sscanf(rest, "%d %u %lf %lf %lf", &index, &vr, &time, &before, &after) != 5)
                die("bad stepsource line", line);
            in = &inst[index];
            in->in_vr[in->n_in] = vr;
            in->in_slot[in->n_in] = -2;
            in->in_step_time[in->n_in] = time;
            in->in_step_before[in->n_in] = before;
            in->in_const[in->n_in++] = after;
        } else if (!strcmp(key, "order")) {
            char *p = (char *)rest, *end;
            for (;;) {
                long v = strtol(p, &end, 10);
                if (end == p) break;
                order[n_order++] = (int)v;
                p = end;
            }
        } else if (!strcmp(key, "record")) {
            if (sscanf(rest, "%d %255s", &record_slot[n_record], record_name[n_record]) != 2)
                die("bad record line", line);
            ++n_record;
        } else {
            die("unknown directive", key);
        }
    }
    fclose(cfg);
    if (h <= 0.0 || steps <= 0 || n_inst == 0 || n_order != n_inst) die("incomplete config", NULL);
    state = calloc((size_t)n_slots, sizeof(double));

    /* instantiate, setup, initialization mode with parameters, exit (as the master does) */
    for (i = 0; i < n_inst; ++i) load(&inst[i], &callbacks);
    for (i = 0; i < n_inst; ++i)
        check(inst[i].setup_experiment(inst[i].c, fmi2False, 0.0, t0, fmi2False, 0.0), &inst[i],
              "fmi2SetupExperiment", t0);
    for (i = 0; i < n_inst; ++i) {
        Instance *in = &inst[i];
        check(in->enter_init(in->c), in, "fmi2EnterInitializationMode", t0);
        for (k = 0; k < in->n_par; ++k) {
            fmi2ValueReference vr = in->par_vr[k];
            if (in->par_type[k] == 'R') {
                fmi2Real v = in->par_value[k];
                check(in->set_real(in->c, &vr, 1, &v), in, "fmi2SetReal", t0);
            } else if (in->par_type[k] == 'I') {
                fmi2Integer v = (fmi2Integer)in->par_value[k];
                check(in->set_integer(in->c, &vr, 1, &v), in, "fmi2SetInteger", t0);
            } else {
                fmi2Boolean v = in->par_value[k] != 0.0 ? fmi2True : fmi2False;
                check(in->set_boolean(in->c, &vr, 1, &v), in, "fmi2SetBoolean", t0);
            }
        }
    }
    for (i = 0; i < n_inst; ++i)
        check(inst[i].exit_init(inst[i].c), &inst[i], "fmi2ExitInitializationMode", t0);

    /* initial propagation: read all outputs, then set inputs and read outputs in order */
    for (i = 0; i < n_inst; ++i) read_outputs(&inst[i], t0);
    for (k = 0; k < n_order; ++k) {
        set_inputs(&inst[order[k]], t0);
        read_outputs(&inst[order[k]], t0);
    }
    state[0] = t0;

    out = fopen(argv[2], "w");
    if (!out) die("cannot write", argv[2]);
    fputs("time", out);
    for (k = 0; k < n_record; ++k) fprintf(out, ",%s", record_name[k]);
    fputc('\n', out);
    write_row(out);

    next_record = record_every < steps ? record_every : steps;
    for (n = 0; n < steps; ++n) {
        double t = t0 + (double)n * h; /* integer step count: no drift */
        if (jacobi) {
            for (k = 0; k < n_order; ++k)
                if (n % inst[order[k]].multiple == 0) set_inputs(&inst[order[k]], t);
            for (k = 0; k < n_order; ++k) {
                Instance *in = &inst[order[k]];
                if (n % in->multiple == 0)
                    check(in->do_step(in->c, t, in->multiple * h, fmi2True), in, "fmi2DoStep", t);
            }
            for (k = 0; k < n_order; ++k)
                if (n % inst[order[k]].multiple == 0) read_outputs(&inst[order[k]], t);
        } else {
            for (k = 0; k < n_order; ++k) {
                Instance *in = &inst[order[k]];
                if (n % in->multiple) continue;
                set_inputs(in, t);
                check(in->do_step(in->c, t, in->multiple * h, fmi2True), in, "fmi2DoStep", t);
                read_outputs(in, t);
            }
        }
        if (n + 1 == next_record) {
            state[0] = t0 + (double)(n + 1) * h;
            write_row(out);
            next_record = n + 1 + record_every <= steps ? n + 1 + record_every : steps;
        }
    }
    fclose(out);
    for (i = 0; i < n_inst; ++i) {
        check(inst[i].terminate(inst[i].c), &inst[i], "fmi2Terminate", t0 + steps * h);
        inst[i].free_instance(inst[i].c);
    }
    free(state);
    /* End without running the libraries' unload hooks: every pythonfmu FMU library carries
       its own copy of pythonfmu's interpreter guard, and with several of them in one
       non-Python process each one finalizes the shared interpreter at unload, which
       corrupts the heap (seen as "free(): corrupted unsorted chunks" after a complete run
       with the three FMUs; pythonfmu 0.7). Everything is written and freed by now. */
    fflush(NULL);
    _exit(0);
}
