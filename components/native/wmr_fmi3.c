/*
 * FMI 3.0 (co-simulation, and Model Exchange for components with continuous states) over
 * wmr_core. Real variables are Float64, Integer ones Int32. The FMI headers come from the
 * installed fmpy package at build time.
 */
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "wmr_core.h"

typedef struct {
    wmr_instance *w;
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback log;
    int model_exchange;
} Fmi3Instance;

static void fmi3_logger(void *env, const char *instance, int status, const char *category,
                        const char *message) {
    Fmi3Instance *c = (Fmi3Instance *)env;
    (void)instance;
    if (c->log) c->log(c->env, (fmi3Status)status, category, message);
}

#define W(c) (((Fmi3Instance *)(c))->w)

static fmi3Instance instantiate(fmi3String instanceName, fmi3String token, fmi3Boolean loggingOn,
                                fmi3InstanceEnvironment env, fmi3LogMessageCallback log,
                                int model_exchange) {
    Fmi3Instance *c = (Fmi3Instance *)calloc(1, sizeof *c);
    if (!c) return NULL;
    c->env = env;
    c->log = log;
    c->model_exchange = model_exchange;
    c->w = wmr_new(instanceName ? instanceName : "", fmi3_logger, c, loggingOn ? 1 : 0);
    if (!c->w) {
        free(c);
        return NULL;
    }
    if (!token || strcmp(token, WMR_COMPONENT.token) != 0) {
        wmr_log(c->w, WMR_ERROR, "logStatusError",
                "%s: instantiationToken %s does not match this binary's %s",
                WMR_COMPONENT.model_name, token ? token : "(null)", WMR_COMPONENT.token);
        wmr_free(c->w);
        free(c);
        return NULL;
    }
    if (model_exchange && WMR_COMPONENT.n_states == 0) {
        wmr_log(c->w, WMR_ERROR, "logStatusError", "%s: this FMU has no Model Exchange interface",
                WMR_COMPONENT.model_name);
        wmr_free(c->w);
        free(c);
        return NULL;
    }
    return c;
}

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    (void)nCategories;
    (void)categories;
    W(c)->logging_on = loggingOn ? 1 : 0;
    return fmi3OK;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible,
                                          fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    (void)resourcePath;
    (void)visible;
    return instantiate(instanceName, instantiationToken, loggingOn, instanceEnvironment,
                       logMessage, 1);
}

fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
    fmi3Boolean earlyReturnAllowed, const fmi3ValueReference requiredIntermediateVariables[],
    size_t nRequiredIntermediateVariables, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3IntermediateUpdateCallback intermediateUpdate) {
    (void)resourcePath;
    (void)visible;
    (void)eventModeUsed;
    (void)earlyReturnAllowed;
    (void)requiredIntermediateVariables;
    (void)nRequiredIntermediateVariables;
    (void)intermediateUpdate;
    return instantiate(instanceName, instantiationToken, loggingOn, instanceEnvironment,
                       logMessage, 0);
}

fmi3Instance fmi3InstantiateScheduledExecution(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
    fmi3LockPreemptionCallback lockPreemption, fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instanceName;
    (void)instantiationToken;
    (void)resourcePath;
    (void)visible;
    (void)loggingOn;
    (void)clockUpdate;
    (void)lockPreemption;
    (void)unlockPreemption;
    if (logMessage)
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   "this FMU has no Scheduled Execution interface");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance c) {
    if (!c) return;
    wmr_free(W(c));
    free(c);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean toleranceDefined,
                                       fmi3Float64 tolerance, fmi3Float64 startTime,
                                       fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime;
    W(c)->time = startTime;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance c) {
    return (fmi3Status)wmr_exit_initialization(W(c));
}

fmi3Status fmi3EnterEventMode(fmi3Instance c) {
    (void)c;
    return fmi3OK;
}

fmi3Status fmi3Terminate(fmi3Instance c) {
    (void)c;
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance c) { return (fmi3Status)wmr_reset(W(c)); }

/* -- getters and setters ------------------------------------------------------------------- */
fmi3Status fmi3GetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                          fmi3Float64 values[], size_t nValues) {
    if (nValues != nvr) return (fmi3Status)wmr_unsupported(W(c), "fmi3GetFloat64 of arrays");
    return (fmi3Status)wmr_get_real(W(c), vr, nvr, values);
}

fmi3Status fmi3SetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Float64 values[], size_t nValues) {
    if (nValues != nvr) return (fmi3Status)wmr_unsupported(W(c), "fmi3SetFloat64 of arrays");
    return (fmi3Status)wmr_set_real(W(c), vr, nvr, values);
}

fmi3Status fmi3GetInt32(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                        fmi3Int32 values[], size_t nValues) {
    int buffer[64];
    size_t i;
    int status;
    if (nValues != nvr || nvr > 64)
        return (fmi3Status)wmr_unsupported(W(c), "fmi3GetInt32 of arrays or > 64 values");
    status = wmr_get_integer(W(c), vr, nvr, buffer);
    for (i = 0; status == WMR_OK && i < nvr; i++) values[i] = (fmi3Int32)buffer[i];
    return (fmi3Status)status;
}

fmi3Status fmi3SetInt32(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                        const fmi3Int32 values[], size_t nValues) {
    int buffer[64];
    size_t i;
    if (nValues != nvr || nvr > 64)
        return (fmi3Status)wmr_unsupported(W(c), "fmi3SetInt32 of arrays or > 64 values");
    for (i = 0; i < nvr; i++) buffer[i] = (int)values[i];
    return (fmi3Status)wmr_set_integer(W(c), vr, nvr, buffer);
}

fmi3Status fmi3GetString(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                         fmi3String values[], size_t nValues) {
    if (nValues != nvr) return (fmi3Status)wmr_unsupported(W(c), "fmi3GetString of arrays");
    return (fmi3Status)wmr_get_string(W(c), vr, nvr, values);
}

fmi3Status fmi3SetString(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                         const fmi3String values[], size_t nValues) {
    if (nValues != nvr) return (fmi3Status)wmr_unsupported(W(c), "fmi3SetString of arrays");
    return (fmi3Status)wmr_set_string(W(c), vr, nvr, values);
}

/* The types this FMU has no variables of: refused, naming the call (zero values are fine). */
#define NO_VARIABLES_GET(Name, Type)                                                        \
    fmi3Status fmi3Get##Name(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,     \
                             Type values[], size_t nValues) {                               \
        (void)vr;                                                                           \
        (void)values;                                                                       \
        (void)nValues;                                                                      \
        return nvr ? (fmi3Status)wmr_unsupported(W(c), "fmi3Get" #Name " (no " #Name       \
                                                           " variables)")                   \
                   : fmi3OK;                                                                \
    }
#define NO_VARIABLES_SET(Name, Type)                                                        \
    fmi3Status fmi3Set##Name(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,     \
                             const Type values[], size_t nValues) {                         \
        (void)vr;                                                                           \
        (void)values;                                                                       \
        (void)nValues;                                                                      \
        return nvr ? (fmi3Status)wmr_unsupported(W(c), "fmi3Set" #Name " (no " #Name       \
                                                           " variables)")                   \
                   : fmi3OK;                                                                \
    }
NO_VARIABLES_GET(Float32, fmi3Float32)
NO_VARIABLES_GET(Int8, fmi3Int8)
NO_VARIABLES_GET(UInt8, fmi3UInt8)
NO_VARIABLES_GET(Int16, fmi3Int16)
NO_VARIABLES_GET(UInt16, fmi3UInt16)
NO_VARIABLES_GET(UInt32, fmi3UInt32)
NO_VARIABLES_GET(Int64, fmi3Int64)
NO_VARIABLES_GET(UInt64, fmi3UInt64)
NO_VARIABLES_GET(Boolean, fmi3Boolean)
NO_VARIABLES_SET(Float32, fmi3Float32)
NO_VARIABLES_SET(Int8, fmi3Int8)
NO_VARIABLES_SET(UInt8, fmi3UInt8)
NO_VARIABLES_SET(Int16, fmi3Int16)
NO_VARIABLES_SET(UInt16, fmi3UInt16)
NO_VARIABLES_SET(UInt32, fmi3UInt32)
NO_VARIABLES_SET(Int64, fmi3Int64)
NO_VARIABLES_SET(UInt64, fmi3UInt64)
NO_VARIABLES_SET(Boolean, fmi3Boolean)

fmi3Status fmi3GetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                         size_t valueSizes[], fmi3Binary values[], size_t nValues) {
    (void)vr;
    (void)valueSizes;
    (void)values;
    (void)nValues;
    return nvr ? (fmi3Status)wmr_unsupported(W(c), "fmi3GetBinary (no Binary variables)")
               : fmi3OK;
}

fmi3Status fmi3SetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                         const size_t valueSizes[], const fmi3Binary values[], size_t nValues) {
    (void)vr;
    (void)valueSizes;
    (void)values;
    (void)nValues;
    return nvr ? (fmi3Status)wmr_unsupported(W(c), "fmi3SetBinary (no Binary variables)")
               : fmi3OK;
}

fmi3Status fmi3GetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                        fmi3Clock values[]) {
    (void)vr;
    (void)values;
    return nvr ? (fmi3Status)wmr_unsupported(W(c), "fmi3GetClock (no clocks)") : fmi3OK;
}

fmi3Status fmi3SetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                        const fmi3Clock values[]) {
    (void)vr;
    (void)values;
    return nvr ? (fmi3Status)wmr_unsupported(W(c), "fmi3SetClock (no clocks)") : fmi3OK;
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance c, fmi3ValueReference valueReference,
                                               size_t *nDependencies) {
    (void)valueReference;
    (void)nDependencies;
    return (fmi3Status)wmr_unsupported(
        W(c), "fmi3GetNumberOfVariableDependencies (see ModelStructure)");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance c, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[],
                                       fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[],
                                       fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies) {
    (void)dependent;
    (void)elementIndicesOfDependent;
    (void)independents;
    (void)elementIndicesOfIndependents;
    (void)dependencyKinds;
    (void)nDependencies;
    return (fmi3Status)wmr_unsupported(W(c), "fmi3GetVariableDependencies (see ModelStructure)");
}

/* -- FMU state ----------------------------------------------------------------------------- */
fmi3Status fmi3GetFMUState(fmi3Instance c, fmi3FMUState *FMUState) {
    wmr_snapshot *s;
    if (*FMUState) wmr_snapshot_free((wmr_snapshot *)*FMUState);
    s = wmr_snapshot_take(W(c));
    *FMUState = s;
    return s ? fmi3OK : (fmi3Status)wmr_unsupported(W(c), "fmi3GetFMUState (out of memory)");
}

fmi3Status fmi3SetFMUState(fmi3Instance c, fmi3FMUState FMUState) {
    if (!FMUState) return (fmi3Status)wmr_unsupported(W(c), "fmi3SetFMUState (NULL state)");
    return (fmi3Status)wmr_snapshot_restore(W(c), (const wmr_snapshot *)FMUState);
}

fmi3Status fmi3FreeFMUState(fmi3Instance c, fmi3FMUState *FMUState) {
    (void)c;
    if (FMUState && *FMUState) {
        wmr_snapshot_free((wmr_snapshot *)*FMUState);
        *FMUState = NULL;
    }
    return fmi3OK;
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance c, fmi3FMUState FMUState, size_t *size) {
    (void)c;
    *size = wmr_snapshot_size((const wmr_snapshot *)FMUState);
    return fmi3OK;
}

fmi3Status fmi3SerializeFMUState(fmi3Instance c, fmi3FMUState FMUState,
                                 fmi3Byte serializedState[], size_t size) {
    const wmr_snapshot *s = (const wmr_snapshot *)FMUState;
    if (size < wmr_snapshot_size(s))
        return (fmi3Status)wmr_unsupported(W(c), "fmi3SerializeFMUState into a short buffer");
    wmr_snapshot_serialize(s, (unsigned char *)serializedState);
    return fmi3OK;
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance c, const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState *FMUState) {
    wmr_snapshot *s =
        wmr_snapshot_deserialize(W(c), (const unsigned char *)serializedState, size);
    if (!s) return fmi3Error;
    if (*FMUState) wmr_snapshot_free((wmr_snapshot *)*FMUState);
    *FMUState = s;
    return fmi3OK;
}

/* -- not provided (the capability flags say so) -------------------------------------------- */
#define DERIVATIVE_STUB(Name)                                                                \
    fmi3Status fmi3Get##Name(fmi3Instance c, const fmi3ValueReference unknowns[],           \
                             size_t nUnknowns, const fmi3ValueReference knowns[],           \
                             size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,        \
                             fmi3Float64 sensitivity[], size_t nSensitivity) {              \
        (void)unknowns;                                                                      \
        (void)nUnknowns;                                                                     \
        (void)knowns;                                                                        \
        (void)nKnowns;                                                                       \
        (void)seed;                                                                          \
        (void)nSeed;                                                                         \
        (void)sensitivity;                                                                   \
        (void)nSensitivity;                                                                  \
        return (fmi3Status)wmr_unsupported(W(c), "fmi3Get" #Name);                           \
    }
DERIVATIVE_STUB(DirectionalDerivative)
DERIVATIVE_STUB(AdjointDerivative)

fmi3Status fmi3EnterConfigurationMode(fmi3Instance c) {
    return (fmi3Status)wmr_unsupported(W(c), "fmi3EnterConfigurationMode (no structural "
                                             "parameters)");
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance c) {
    return (fmi3Status)wmr_unsupported(W(c), "fmi3ExitConfigurationMode");
}

fmi3Status fmi3GetIntervalDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                  fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[]) {
    (void)vr;
    (void)nvr;
    (void)intervals;
    (void)qualifiers;
    return (fmi3Status)wmr_unsupported(W(c), "fmi3GetIntervalDecimal (no clocks)");
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                   fmi3UInt64 counters[], fmi3UInt64 resolutions[],
                                   fmi3IntervalQualifier qualifiers[]) {
    (void)vr;
    (void)nvr;
    (void)counters;
    (void)resolutions;
    (void)qualifiers;
    return (fmi3Status)wmr_unsupported(W(c), "fmi3GetIntervalFraction (no clocks)");
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                               fmi3Float64 shifts[]) {
    (void)vr;
    (void)nvr;
    (void)shifts;
    return (fmi3Status)wmr_unsupported(W(c), "fmi3GetShiftDecimal (no clocks)");
}

fmi3Status fmi3GetShiftFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                fmi3UInt64 counters[], fmi3UInt64 resolutions[]) {
    (void)vr;
    (void)nvr;
    (void)counters;
    (void)resolutions;
    return (fmi3Status)wmr_unsupported(W(c), "fmi3GetShiftFraction (no clocks)");
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                  const fmi3Float64 intervals[]) {
    (void)vr;
    (void)nvr;
    (void)intervals;
    return (fmi3Status)wmr_unsupported(W(c), "fmi3SetIntervalDecimal (no clocks)");
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                   const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
    (void)vr;
    (void)nvr;
    (void)counters;
    (void)resolutions;
    return (fmi3Status)wmr_unsupported(W(c), "fmi3SetIntervalFraction (no clocks)");
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                               const fmi3Float64 shifts[]) {
    (void)vr;
    (void)nvr;
    (void)shifts;
    return (fmi3Status)wmr_unsupported(W(c), "fmi3SetShiftDecimal (no clocks)");
}

fmi3Status fmi3SetShiftFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
    (void)vr;
    (void)nvr;
    (void)counters;
    (void)resolutions;
    return (fmi3Status)wmr_unsupported(W(c), "fmi3SetShiftFraction (no clocks)");
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance c) {
    (void)c;
    return fmi3OK;
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance c, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation,
                                    fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged,
                                    fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime) {
    /* the plant's end-stop contact mode is its only discrete state: updated from the located
       state; the continuous states do not jump */
    wmr_me_update_discrete_states(W(c));
    *discreteStatesNeedUpdate = fmi3False;
    *terminateSimulation = fmi3False;
    *nominalsOfContinuousStatesChanged = fmi3False;
    *valuesOfContinuousStatesChanged = fmi3False;
    *nextEventTimeDefined = fmi3False;
    *nextEventTime = 0.0;
    return fmi3OK;
}

/* -- Model Exchange ------------------------------------------------------------------------ */
fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance c) {
    (void)c;
    return fmi3OK;
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance c, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode,
                                       fmi3Boolean *terminateSimulation) {
    (void)c;
    (void)noSetFMUStatePriorToCurrentPoint;
    *enterEventMode = fmi3False;
    *terminateSimulation = fmi3False;
    return fmi3OK;
}

fmi3Status fmi3SetTime(fmi3Instance c, fmi3Float64 time) {
    return (fmi3Status)wmr_me_set_time(W(c), time);
}

fmi3Status fmi3SetContinuousStates(fmi3Instance c, const fmi3Float64 x[], size_t nx) {
    return (fmi3Status)wmr_me_set_states(W(c), x, nx);
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance c, fmi3Float64 derivatives[],
                                             size_t nx) {
    return (fmi3Status)wmr_me_get_derivatives(W(c), derivatives, nx);
}

fmi3Status fmi3GetEventIndicators(fmi3Instance c, fmi3Float64 eventIndicators[], size_t ni) {
    return (fmi3Status)wmr_me_get_event_indicators(W(c), eventIndicators, ni);
}

fmi3Status fmi3GetContinuousStates(fmi3Instance c, fmi3Float64 x[], size_t nx) {
    return (fmi3Status)wmr_me_get_states(W(c), x, nx);
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance c, fmi3Float64 nominals[], size_t nx) {
    size_t i;
    (void)c;
    for (i = 0; i < nx; i++) nominals[i] = 1.0;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance c, size_t *nEventIndicators) {
    (void)c;
    *nEventIndicators = WMR_COMPONENT.n_event_indicators;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance c, size_t *nContinuousStates) {
    (void)c;
    *nContinuousStates = WMR_COMPONENT.n_states;
    return fmi3OK;
}

/* -- co-simulation ------------------------------------------------------------------------- */
fmi3Status fmi3EnterStepMode(fmi3Instance c) {
    (void)c;
    return fmi3OK;
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                    const fmi3Int32 orders[], fmi3Float64 values[],
                                    size_t nValues) {
    (void)vr;
    (void)nvr;
    (void)orders;
    (void)values;
    (void)nValues;
    return (fmi3Status)wmr_unsupported(W(c), "fmi3GetOutputDerivatives");
}

fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                      fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    int status;
    (void)noSetFMUStatePriorToCurrentPoint;
    status = wmr_do_step(W(c), currentCommunicationPoint, communicationStepSize);
    if (eventHandlingNeeded) *eventHandlingNeeded = fmi3False;
    if (terminateSimulation) *terminateSimulation = fmi3False;
    if (earlyReturn) *earlyReturn = fmi3False;
    if (lastSuccessfulTime)
        *lastSuccessfulTime = status == WMR_OK ? currentCommunicationPoint + communicationStepSize
                                               : currentCommunicationPoint;
    return (fmi3Status)status;
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance c, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime) {
    (void)clockReference;
    (void)activationTime;
    return (fmi3Status)wmr_unsupported(W(c), "fmi3ActivateModelPartition");
}
