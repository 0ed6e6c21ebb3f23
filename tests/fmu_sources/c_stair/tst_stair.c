/*
 * A hand-written FMI 2.0 co-simulation FMU in C that stands in for other tools' FMUs in the
 * tests (the conventions of the Modelica Association's Reference-FMUs, not pythonfmu's):
 * it asks to terminate, as Reference-FMUs' Stair does, and carries Integer, Boolean,
 * Enumeration and String variables. Built by tests/conftest.py (fixture `stair_fmu`) with
 *
 *     gcc -std=c99 -O2 -Wall -Werror -shared -fPIC -I<fmpy>/c-code tst_stair.c -o tst_stair.so
 *
 * Behaviour (value references as in modelDescription.xml):
 *   time advances by the step size; y = time [s]; counter counts the doStep calls that
 *   advanced time (up, or down from 0 when mode = down); odd = counter is odd; phase is
 *   running until the FMU asks to terminate, then finished; label is "stair".
 *   When a step reaches stop_at (and may_terminate is true), the FMU stops there: time =
 *   stop_at, fmi2DoStep returns fmi2Discard, fmi2GetBooleanStatus(fmi2Terminated) gives true
 *   (false when report_terminated is false: a plain discarded step) and
 *   fmi2GetRealStatus(fmi2LastSuccessfulTime) gives stop_at.
 */
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

enum { VR_STOP_AT, VR_Y, VR_COUNTER, VR_ODD, VR_PHASE, VR_LABEL, VR_OFFSET, VR_MODE,
       VR_MAY_TERMINATE, VR_REPORT_TERMINATED };
enum { PHASE_RUNNING = 1, PHASE_FINISHED = 2 };
enum { MODE_UP = 1, MODE_DOWN = 2 };

typedef struct {
    fmi2Real time, stop_at;
    fmi2Integer counter, offset, phase, mode;
    fmi2Boolean may_terminate, report_terminated, terminated;
    const fmi2CallbackFunctions *cb;
    fmi2String name;
} Instance;

static void logf_(Instance *s, fmi2Status st, const char *msg) {
    if (s->cb && s->cb->logger)
        s->cb->logger(s->cb->componentEnvironment, s->name, st, "logError", "%s", msg);
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }
fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n,
                               const fmi2String cat[]) {
    (void)c; (void)on; (void)n; (void)cat;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid,
                              fmi2String resources, const fmi2CallbackFunctions *cb,
                              fmi2Boolean visible, fmi2Boolean logging) {
    (void)resources; (void)visible; (void)logging;
    if (type != fmi2CoSimulation || strcmp(guid, "{5f0c9a52-2b1e-4d0e-9a57-5ea1d1e5a1a9}"))
        return NULL;
    Instance *s = calloc(1, sizeof(Instance));
    if (!s) return NULL;
    s->cb = cb;
    s->name = "tst_stair";
    s->stop_at = 0.9;
    s->phase = PHASE_RUNNING;
    s->mode = MODE_UP;
    s->may_terminate = fmi2True;
    s->report_terminated = fmi2True;
    return s;
}

void fmi2FreeInstance(fmi2Component c) { free(c); }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDef, fmi2Real tol,
                               fmi2Real t0, fmi2Boolean stopDef, fmi2Real stop) {
    (void)tolDef; (void)tol; (void)stopDef; (void)stop;
    ((Instance *)c)->time = t0;
    return fmi2OK;
}
fmi2Status fmi2EnterInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) {
    Instance *s = c;
    s->time = 0; s->counter = 0; s->phase = PHASE_RUNNING; s->terminated = fmi2False;
    return fmi2OK;
}

static fmi2Integer counter_out(Instance *s) { return s->offset + s->counter; }

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                       fmi2Real v[]) {
    Instance *s = c;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] == VR_STOP_AT) v[i] = s->stop_at;
        else if (vr[i] == VR_Y) v[i] = s->time;
        else { logf_(s, fmi2Error, "fmi2GetReal: bad value reference"); return fmi2Error; }
    }
    return fmi2OK;
}
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          fmi2Integer v[]) {
    Instance *s = c;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] == VR_COUNTER) v[i] = counter_out(s);
        else if (vr[i] == VR_PHASE) v[i] = s->phase;
        else if (vr[i] == VR_OFFSET) v[i] = s->offset;
        else if (vr[i] == VR_MODE) v[i] = s->mode;
        else { logf_(s, fmi2Error, "fmi2GetInteger: bad value reference"); return fmi2Error; }
    }
    return fmi2OK;
}
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          fmi2Boolean v[]) {
    Instance *s = c;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] == VR_ODD) v[i] = (counter_out(s) % 2) != 0;
        else if (vr[i] == VR_MAY_TERMINATE) v[i] = s->may_terminate;
        else if (vr[i] == VR_REPORT_TERMINATED) v[i] = s->report_terminated;
        else { logf_(s, fmi2Error, "fmi2GetBoolean: bad value reference"); return fmi2Error; }
    }
    return fmi2OK;
}
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                         fmi2String v[]) {
    Instance *s = c;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] == VR_LABEL) v[i] = "stair";
        else { logf_(s, fmi2Error, "fmi2GetString: bad value reference"); return fmi2Error; }
    }
    return fmi2OK;
}
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                       const fmi2Real v[]) {
    Instance *s = c;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] == VR_STOP_AT) s->stop_at = v[i];
        else { logf_(s, fmi2Error, "fmi2SetReal: not settable"); return fmi2Error; }
    }
    return fmi2OK;
}
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          const fmi2Integer v[]) {
    Instance *s = c;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] == VR_OFFSET) s->offset = v[i];
        else if (vr[i] == VR_MODE && (v[i] == MODE_UP || v[i] == MODE_DOWN)) s->mode = v[i];
        else { logf_(s, fmi2Error, "fmi2SetInteger: not settable"); return fmi2Error; }
    }
    return fmi2OK;
}
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          const fmi2Boolean v[]) {
    Instance *s = c;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] == VR_MAY_TERMINATE) s->may_terminate = v[i];
        else if (vr[i] == VR_REPORT_TERMINATED) s->report_terminated = v[i];
        else { logf_(s, fmi2Error, "fmi2SetBoolean: not settable"); return fmi2Error; }
    }
    return fmi2OK;
}
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                         const fmi2String v[]) {
    (void)vr; (void)v;
    if (n == 0) return fmi2OK;
    logf_(c, fmi2Error, "fmi2SetString: not settable");
    return fmi2Error;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior) {
    (void)noSetPrior;
    Instance *s = c;
    if (s->terminated) { logf_(s, fmi2Error, "fmi2DoStep after termination"); return fmi2Error; }
    fmi2Real target = t + h;
    s->counter += s->mode == MODE_UP ? 1 : -1;
    if (s->may_terminate && target >= s->stop_at - 1e-12 * (1.0 + s->stop_at)) {
        s->time = s->stop_at;
        s->terminated = fmi2True;
        s->phase = PHASE_FINISHED;
        return fmi2Discard;
    }
    s->time = target;
    return fmi2OK;
}
fmi2Status fmi2CancelStep(fmi2Component c) { (void)c; return fmi2Error; }
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status *v) {
    (void)c; (void)k; (void)v;
    return fmi2Discard;
}
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *v) {
    if (k != fmi2LastSuccessfulTime) return fmi2Discard;
    *v = ((Instance *)c)->time;
    return fmi2OK;
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k, fmi2Integer *v) {
    (void)c; (void)k; (void)v;
    return fmi2Discard;
}
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v) {
    if (k != fmi2Terminated) return fmi2Discard;
    *v = ((Instance *)c)->terminated && ((Instance *)c)->report_terminated;
    return fmi2OK;
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k, fmi2String *v) {
    (void)c; (void)k; (void)v;
    return fmi2Discard;
}

/* Not supported (the model description says so); present because importers load every
   function of the standard. */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *st) { (void)c; (void)st; return fmi2Error; }
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate st) { (void)c; (void)st; return fmi2Error; }
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *st) { (void)c; (void)st; return fmi2Error; }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate st, size_t *n) {
    (void)c; (void)st; (void)n; return fmi2Error;
}
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate st, fmi2Byte b[], size_t n) {
    (void)c; (void)st; (void)b; (void)n; return fmi2Error;
}
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n,
                                   fmi2FMUstate *st) {
    (void)c; (void)b; (void)n; (void)st; return fmi2Error;
}
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference z[], size_t nz,
                                        const fmi2Real dv[], fmi2Real dz[]) {
    (void)c; (void)u; (void)nu; (void)z; (void)nz; (void)dv; (void)dz; return fmi2Error;
}
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer order[], const fmi2Real v[]) {
    (void)c; (void)vr; (void)n; (void)order; (void)v; return fmi2Error;
}
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer order[], fmi2Real v[]) {
    (void)c; (void)vr; (void)n; (void)order; (void)v; return fmi2Error;
}
