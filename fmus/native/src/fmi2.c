/* FMI 2.0 co-simulation layer of Berth's native vessel FMUs: translates calls onto berth_core.c. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "berth_fmu.h"
#include "fmi2Functions.h"

typedef struct {
    fmi2CallbackFunctions cb;
} Fmi2Host;

#define B ((BerthInstance *)c)
#define CHECK(fn)                                                                                                    \
    do {                                                                                                             \
        if (!c) return fmi2Error;                                                                                    \
    } while (0)

static void emit(BerthInstance *b, BerthStatus status, const char *category, const char *message) {
    Fmi2Host *h = b->host;
    if (h && h->cb.logger) h->cb.logger(h->cb.componentEnvironment, b->name, (fmi2Status)status, category, message);
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories, const fmi2String categories[]) {
    CHECK(fmi2SetDebugLogging);
    for (size_t i = 0; i < nCategories; i++) {
        if (!categories[i] || (strcmp(categories[i], "logStatusError") && strcmp(categories[i], "logStatusWarning"))) {
            berth_log(B, BERTH_ERROR, "%s: fmi2SetDebugLogging: unknown log category %s (known: logStatusError, "
                      "logStatusWarning)", BERTH_MODEL_NAME, categories[i] ? categories[i] : "NULL");
            return fmi2Error;
        }
    }
    B->logging_on = loggingOn;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    (void)fmuResourceLocation;
    (void)visible;
    const char *problem = NULL;
    if (fmuType != fmi2CoSimulation) problem = "is a co-simulation FMU only (fmuType must be fmi2CoSimulation)";
    else if (!fmuGUID || strcmp(fmuGUID, BERTH_GUID) != 0) problem = "was given a GUID that does not match its modelDescription.xml";
    if (problem) {
        char message[200];
        snprintf(message, sizeof message, "%s %s", BERTH_MODEL_NAME, problem);
        if (functions && functions->logger)
            functions->logger(functions->componentEnvironment, instanceName ? instanceName : "", fmi2Error,
                              "logStatusError", message);
        return NULL;
    }
    Fmi2Host *h = calloc(1, sizeof *h);
    if (!h) return NULL;
    if (functions) h->cb = *functions;
    BerthInstance *b = berth_new(instanceName, emit, h, loggingOn);
    if (!b) free(h);
    return b;
}

void fmi2FreeInstance(fmi2Component c) {
    if (!c) return;
    free(B->host);
    berth_free(B);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance, fmi2Real startTime,
                               fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    (void)toleranceDefined, (void)tolerance, (void)stopTimeDefined, (void)stopTime;
    CHECK(fmi2SetupExperiment);
    B->s.time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    CHECK(fmi2EnterInitializationMode);
    berth_enter_initialization(B, B->s.time);
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    CHECK(fmi2ExitInitializationMode);
    return (fmi2Status)berth_exit_initialization(B);
}

fmi2Status fmi2Terminate(fmi2Component c) {
    CHECK(fmi2Terminate);
    berth_terminate(B);
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    CHECK(fmi2Reset);
    berth_reset(B);
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    CHECK(fmi2GetReal);
    return (fmi2Status)berth_get_real(B, vr, nvr, value);
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    CHECK(fmi2SetReal);
    return (fmi2Status)berth_set_real(B, vr, nvr, value);
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    (void)vr, (void)value;
    CHECK(fmi2GetInteger);
    return (fmi2Status)berth_no_variables(B, "fmi2GetInteger", "Integer", nvr);
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    (void)vr, (void)value;
    CHECK(fmi2GetBoolean);
    return (fmi2Status)berth_no_variables(B, "fmi2GetBoolean", "Boolean", nvr);
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    (void)vr, (void)value;
    CHECK(fmi2GetString);
    return (fmi2Status)berth_no_variables(B, "fmi2GetString", "String", nvr);
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    (void)vr, (void)value;
    CHECK(fmi2SetInteger);
    return (fmi2Status)berth_no_variables(B, "fmi2SetInteger", "Integer", nvr);
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    (void)vr, (void)value;
    CHECK(fmi2SetBoolean);
    return (fmi2Status)berth_no_variables(B, "fmi2SetBoolean", "Boolean", nvr);
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    (void)vr, (void)value;
    CHECK(fmi2SetString);
    return (fmi2Status)berth_no_variables(B, "fmi2SetString", "String", nvr);
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    CHECK(fmi2GetFMUstate);
    if (!FMUstate) return fmi2Error;
    BerthSnapshot *s = berth_get_state(B, *FMUstate);
    if (!s) return fmi2Error;
    *FMUstate = s;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    CHECK(fmi2SetFMUstate);
    return (fmi2Status)berth_set_state(B, FMUstate);
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    CHECK(fmi2FreeFMUstate);
    if (FMUstate) {
        free(*FMUstate);
        *FMUstate = NULL;
    }
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    (void)FMUstate;
    CHECK(fmi2SerializedFMUstateSize);
    if (!size) return fmi2Error;
    *size = berth_serialized_size();
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size) {
    CHECK(fmi2SerializeFMUstate);
    return (fmi2Status)berth_serialize(B, FMUstate, (unsigned char *)serializedState, size);
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    CHECK(fmi2DeSerializeFMUstate);
    if (!FMUstate) return fmi2Error;
    BerthSnapshot *s = berth_deserialize(B, (const unsigned char *)serializedState, size);
    if (!s) return fmi2Error;
    free(*FMUstate);
    *FMUstate = s;
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    (void)vUnknown_ref, (void)nUnknown, (void)vKnown_ref, (void)nKnown, (void)dvKnown, (void)dvUnknown;
    CHECK(fmi2GetDirectionalDerivative);
    return (fmi2Status)berth_unsupported(B, "fmi2GetDirectionalDerivative");
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void)vr, (void)nvr, (void)order, (void)value;
    CHECK(fmi2SetRealInputDerivatives);
    return (fmi2Status)berth_unsupported(B, "fmi2SetRealInputDerivatives");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    (void)vr, (void)nvr, (void)order, (void)value;
    CHECK(fmi2GetRealOutputDerivatives);
    return (fmi2Status)berth_unsupported(B, "fmi2GetRealOutputDerivatives");
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    (void)noSetFMUStatePriorToCurrentPoint;
    CHECK(fmi2DoStep);
    return (fmi2Status)berth_do_step(B, currentCommunicationPoint, communicationStepSize);
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    CHECK(fmi2CancelStep);
    return (fmi2Status)berth_unsupported(B, "fmi2CancelStep (steps are synchronous)");
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)s, (void)value;
    CHECK(fmi2GetStatus);
    return (fmi2Status)berth_unsupported(B, "fmi2GetStatus");
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    CHECK(fmi2GetRealStatus);
    if (s != fmi2LastSuccessfulTime || !value) return (fmi2Status)berth_unsupported(B, "fmi2GetRealStatus of this kind");
    *value = B->s.time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    (void)s, (void)value;
    CHECK(fmi2GetIntegerStatus);
    return (fmi2Status)berth_unsupported(B, "fmi2GetIntegerStatus");
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    CHECK(fmi2GetBooleanStatus);
    if (s != fmi2Terminated || !value) return (fmi2Status)berth_unsupported(B, "fmi2GetBooleanStatus of this kind");
    *value = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    (void)s, (void)value;
    CHECK(fmi2GetStringStatus);
    return (fmi2Status)berth_unsupported(B, "fmi2GetStringStatus");
}
