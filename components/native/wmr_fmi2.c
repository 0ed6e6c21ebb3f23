/*
 * FMI 2.0 (co-simulation, and Model Exchange for components with continuous states) over
 * wmr_core. The FMI headers come from the installed fmpy package at build time.
 */
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "wmr_core.h"

typedef struct {
    wmr_instance *w;
    fmi2CallbackFunctions callbacks;
    int model_exchange;
} Fmi2Instance;

static void fmi2_logger(void *env, const char *instance, int status, const char *category,
                        const char *message) {
    Fmi2Instance *c = (Fmi2Instance *)env;
    if (c->callbacks.logger)
        /* the message goes in as the format's argument: a '%' in it is not a directive */
        c->callbacks.logger(c->callbacks.componentEnvironment, instance, (fmi2Status)status,
                            category, "%s", message);
}

#define W(c) (((Fmi2Instance *)(c))->w)

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    (void)nCategories;
    (void)categories;
    W(c)->logging_on = loggingOn ? 1 : 0;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn) {
    Fmi2Instance *c;
    (void)fmuResourceLocation;
    (void)visible;
    c = (Fmi2Instance *)calloc(1, sizeof *c);
    if (!c) return NULL;
    if (functions) c->callbacks = *functions;
    c->w = wmr_new(instanceName ? instanceName : "", fmi2_logger, c, loggingOn ? 1 : 0);
    if (!c->w) {
        free(c);
        return NULL;
    }
    if (!fmuGUID || strcmp(fmuGUID, WMR_COMPONENT.token) != 0) {
        wmr_log(c->w, WMR_ERROR, "logStatusError",
                "%s: fmi2Instantiate: GUID %s does not match this binary's %s",
                WMR_COMPONENT.model_name, fmuGUID ? fmuGUID : "(null)", WMR_COMPONENT.token);
        wmr_free(c->w);
        free(c);
        return NULL;
    }
    if (fmuType == fmi2ModelExchange && WMR_COMPONENT.n_states == 0) {
        wmr_log(c->w, WMR_ERROR, "logStatusError", "%s: this FMU has no Model Exchange interface",
                WMR_COMPONENT.model_name);
        wmr_free(c->w);
        free(c);
        return NULL;
    }
    c->model_exchange = fmuType == fmi2ModelExchange;
    return c;
}

void fmi2FreeInstance(fmi2Component c) {
    if (!c) return;
    wmr_free(W(c));
    free(c);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined,
                               fmi2Real tolerance, fmi2Real startTime,
                               fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime;
    W(c)->time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    (void)c;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    return (fmi2Status)wmr_exit_initialization(W(c));
}

fmi2Status fmi2Terminate(fmi2Component c) {
    (void)c;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) { return (fmi2Status)wmr_reset(W(c)); }

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[]) {
    return (fmi2Status)wmr_get_real(W(c), vr, nvr, value);
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[]) {
    return (fmi2Status)wmr_get_integer(W(c), vr, nvr, value);
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[]) {
    (void)vr;
    (void)value;
    return nvr ? (fmi2Status)wmr_unsupported(W(c), "fmi2GetBoolean (no Boolean variables)")
               : fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[]) {
    return (fmi2Status)wmr_get_string(W(c), vr, nvr, value);
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[]) {
    return (fmi2Status)wmr_set_real(W(c), vr, nvr, value);
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[]) {
    return (fmi2Status)wmr_set_integer(W(c), vr, nvr, value);
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[]) {
    (void)vr;
    (void)value;
    return nvr ? (fmi2Status)wmr_unsupported(W(c), "fmi2SetBoolean (no Boolean variables)")
               : fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[]) {
    return (fmi2Status)wmr_set_string(W(c), vr, nvr, value);
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    wmr_snapshot *s;
    if (*FMUstate) wmr_snapshot_free((wmr_snapshot *)*FMUstate);
    s = wmr_snapshot_take(W(c));
    *FMUstate = s;
    return s ? fmi2OK : (fmi2Status)wmr_unsupported(W(c), "fmi2GetFMUstate (out of memory)");
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    if (!FMUstate) return (fmi2Status)wmr_unsupported(W(c), "fmi2SetFMUstate (NULL state)");
    return (fmi2Status)wmr_snapshot_restore(W(c), (const wmr_snapshot *)FMUstate);
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    (void)c;
    if (FMUstate && *FMUstate) {
        wmr_snapshot_free((wmr_snapshot *)*FMUstate);
        *FMUstate = NULL;
    }
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    (void)c;
    *size = wmr_snapshot_size((const wmr_snapshot *)FMUstate);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[],
                                 size_t size) {
    const wmr_snapshot *s = (const wmr_snapshot *)FMUstate;
    if (size < wmr_snapshot_size(s))
        return (fmi2Status)wmr_unsupported(W(c), "fmi2SerializeFMUstate into a short buffer");
    wmr_snapshot_serialize(s, (unsigned char *)serializedState);
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    wmr_snapshot *s =
        wmr_snapshot_deserialize(W(c), (const unsigned char *)serializedState, size);
    if (!s) return fmi2Error;
    if (*FMUstate) wmr_snapshot_free((wmr_snapshot *)*FMUstate);
    *FMUstate = s;
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[]) {
    (void)vUnknown_ref;
    (void)nUnknown;
    (void)vKnown_ref;
    (void)nKnown;
    (void)dvKnown;
    (void)dvUnknown;
    return (fmi2Status)wmr_unsupported(W(c), "fmi2GetDirectionalDerivative");
}

/* -- co-simulation ------------------------------------------------------------------------- */
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                       size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[]) {
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    return (fmi2Status)wmr_unsupported(W(c), "fmi2SetRealInputDerivatives");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[],
                                        fmi2Real value[]) {
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    return (fmi2Status)wmr_unsupported(W(c), "fmi2GetRealOutputDerivatives");
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    (void)noSetFMUStatePriorToCurrentPoint;
    return (fmi2Status)wmr_do_step(W(c), currentCommunicationPoint, communicationStepSize);
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    return (fmi2Status)wmr_unsupported(W(c), "fmi2CancelStep (doStep never runs asynchronously)");
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)s;
    (void)value;
    return (fmi2Status)wmr_unsupported(W(c), "fmi2GetStatus");
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    if (s == fmi2LastSuccessfulTime) {
        *value = W(c)->time;
        return fmi2OK;
    }
    return (fmi2Status)wmr_unsupported(W(c), "fmi2GetRealStatus for this status kind");
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    (void)s;
    (void)value;
    return (fmi2Status)wmr_unsupported(W(c), "fmi2GetIntegerStatus");
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    if (s == fmi2Terminated) {
        *value = fmi2False;
        return fmi2OK;
    }
    return (fmi2Status)wmr_unsupported(W(c), "fmi2GetBooleanStatus for this status kind");
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    (void)s;
    (void)value;
    return (fmi2Status)wmr_unsupported(W(c), "fmi2GetStringStatus");
}

/* -- Model Exchange ------------------------------------------------------------------------ */
fmi2Status fmi2EnterEventMode(fmi2Component c) {
    (void)c;
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *eventInfo) {
    /* the plant's end-stop contact mode is its only discrete state: updated from the located
       state; the continuous states do not jump */
    wmr_me_update_discrete_states(W(c));
    eventInfo->newDiscreteStatesNeeded = fmi2False;
    eventInfo->terminateSimulation = fmi2False;
    eventInfo->nominalsOfContinuousStatesChanged = fmi2False;
    eventInfo->valuesOfContinuousStatesChanged = fmi2False;
    eventInfo->nextEventTimeDefined = fmi2False;
    eventInfo->nextEventTime = 0.0;
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) {
    (void)c;
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode,
                                       fmi2Boolean *terminateSimulation) {
    (void)c;
    (void)noSetFMUStatePriorToCurrentPoint;
    *enterEventMode = fmi2False;
    *terminateSimulation = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) {
    return (fmi2Status)wmr_me_set_time(W(c), time);
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    return (fmi2Status)wmr_me_set_states(W(c), x, nx);
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx) {
    return (fmi2Status)wmr_me_get_derivatives(W(c), derivatives, nx);
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni) {
    return (fmi2Status)wmr_me_get_event_indicators(W(c), eventIndicators, ni);
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    return (fmi2Status)wmr_me_get_states(W(c), x, nx);
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx) {
    size_t i;
    (void)c;
    for (i = 0; i < nx; i++) x_nominal[i] = 1.0;
    return fmi2OK;
}
