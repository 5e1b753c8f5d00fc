/* FMI 1.0 co-simulation (stand-alone) layer of Berth's native vessel FMUs: translates calls onto berth_core.c.
 * FMI 1.0 prefixes every function with the model identifier: <modelIdentifier>_fmiDoStep etc. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "berth_fmu.h"
#include "fmi1Functions.h"

#define FMI1_CAT(a, b) a##_##b
#define FMI1_XCAT(a, b) FMI1_CAT(a, b)
#define FMI1(name) FMI1_XCAT(BERTH_MODEL_IDENTIFIER, name)

typedef struct {
    fmi1CallbackFunctions cb;
} Fmi1Host;

#define B ((BerthInstance *)c)
#define CHECK                                                                                                        \
    do {                                                                                                             \
        if (!c) return fmi1Error;                                                                                    \
    } while (0)

static void emit(BerthInstance *b, BerthStatus status, const char *category, const char *message) {
    Fmi1Host *h = b->host;
    if (h && h->cb.logger) h->cb.logger(b, b->name, (fmi1Status)status, category, message);
}

/* -fvisibility=hidden hides the core; the FMI 1.0 functions are the library's interface. */
#pragma GCC visibility push(default)

const char *FMI1(fmiGetTypesPlatform)(void) { return "standard32"; }
const char *FMI1(fmiGetVersion)(void) { return "1.0"; }

fmi1Status FMI1(fmiSetDebugLogging)(fmi1Component c, fmi1Boolean loggingOn) {
    CHECK;
    B->logging_on = loggingOn;
    return fmi1OK;
}

fmi1Component FMI1(fmiInstantiateSlave)(fmi1String instanceName, fmi1String fmuGUID, fmi1String fmuLocation,
                                        fmi1String mimeType, fmi1Real timeout, fmi1Boolean visible,
                                        fmi1Boolean interactive, fmi1CallbackFunctions functions,
                                        fmi1Boolean loggingOn) {
    (void)fmuLocation, (void)mimeType, (void)timeout, (void)visible, (void)interactive;
    if (!fmuGUID || strcmp(fmuGUID, BERTH_GUID) != 0) {
        char message[200];
        snprintf(message, sizeof message, "%s was given a GUID that does not match its modelDescription.xml",
                 BERTH_MODEL_NAME);
        if (functions.logger) functions.logger(NULL, instanceName ? instanceName : "", fmi1Error, "error", message);
        return NULL;
    }
    Fmi1Host *h = calloc(1, sizeof *h);
    if (!h) return NULL;
    h->cb = functions;
    BerthInstance *b = berth_new(instanceName, emit, h, loggingOn);
    if (!b) free(h);
    return b;
}

fmi1Status FMI1(fmiInitializeSlave)(fmi1Component c, fmi1Real tStart, fmi1Boolean StopTimeDefined, fmi1Real tStop) {
    (void)StopTimeDefined, (void)tStop;
    CHECK;
    berth_enter_initialization(B, tStart);
    return (fmi1Status)berth_exit_initialization(B);
}

fmi1Status FMI1(fmiTerminateSlave)(fmi1Component c) {
    CHECK;
    berth_terminate(B);
    return fmi1OK;
}

fmi1Status FMI1(fmiResetSlave)(fmi1Component c) {
    CHECK;
    berth_reset(B);
    return fmi1OK;
}

void FMI1(fmiFreeSlaveInstance)(fmi1Component c) {
    if (!c) return;
    free(B->host);
    berth_free(B);
}

fmi1Status FMI1(fmiSetReal)(fmi1Component c, const fmi1ValueReference vr[], size_t nvr, const fmi1Real value[]) {
    CHECK;
    return (fmi1Status)berth_set_real(B, vr, nvr, value);
}

fmi1Status FMI1(fmiGetReal)(fmi1Component c, const fmi1ValueReference vr[], size_t nvr, fmi1Real value[]) {
    CHECK;
    return (fmi1Status)berth_get_real(B, vr, nvr, value);
}

#define NO_VARIABLES(NAME, TYPE, CTYPE, CONST)                                                                       \
    fmi1Status FMI1(fmi##NAME)(fmi1Component c, const fmi1ValueReference vr[], size_t nvr, CONST CTYPE value[]) {   \
        (void)vr, (void)value;                                                                                       \
        CHECK;                                                                                                       \
        return (fmi1Status)berth_no_variables(B, "fmi" #NAME, TYPE, nvr);                                           \
    }

NO_VARIABLES(SetInteger, "Integer", fmi1Integer, const)
NO_VARIABLES(SetBoolean, "Boolean", fmi1Boolean, const)
NO_VARIABLES(SetString, "String", fmi1String, const)
NO_VARIABLES(GetInteger, "Integer", fmi1Integer, )
NO_VARIABLES(GetBoolean, "Boolean", fmi1Boolean, )
NO_VARIABLES(GetString, "String", fmi1String, )

fmi1Status FMI1(fmiSetRealInputDerivatives)(fmi1Component c, const fmi1ValueReference vr[], size_t nvr,
                                            const fmi1Integer order[], const fmi1Real value[]) {
    (void)vr, (void)nvr, (void)order, (void)value;
    CHECK;
    return (fmi1Status)berth_unsupported(B, "fmiSetRealInputDerivatives");
}

fmi1Status FMI1(fmiGetRealOutputDerivatives)(fmi1Component c, const fmi1ValueReference vr[], size_t nvr,
                                             const fmi1Integer order[], fmi1Real value[]) {
    (void)vr, (void)nvr, (void)order, (void)value;
    CHECK;
    return (fmi1Status)berth_unsupported(B, "fmiGetRealOutputDerivatives");
}

fmi1Status FMI1(fmiCancelStep)(fmi1Component c) {
    CHECK;
    return (fmi1Status)berth_unsupported(B, "fmiCancelStep (steps are synchronous)");
}

fmi1Status FMI1(fmiDoStep)(fmi1Component c, fmi1Real currentCommunicationPoint, fmi1Real communicationStepSize,
                           fmi1Boolean newStep) {
    (void)newStep;
    CHECK;
    return (fmi1Status)berth_do_step(B, currentCommunicationPoint, communicationStepSize);
}

fmi1Status FMI1(fmiGetStatus)(fmi1Component c, const fmi1StatusKind s, fmi1Status *value) {
    (void)s, (void)value;
    CHECK;
    return (fmi1Status)berth_unsupported(B, "fmiGetStatus");
}

fmi1Status FMI1(fmiGetRealStatus)(fmi1Component c, const fmi1StatusKind s, fmi1Real *value) {
    CHECK;
    if (s != fmi1LastSuccessfulTime || !value) return (fmi1Status)berth_unsupported(B, "fmiGetRealStatus of this kind");
    *value = B->s.time;
    return fmi1OK;
}

fmi1Status FMI1(fmiGetIntegerStatus)(fmi1Component c, const fmi1StatusKind s, fmi1Integer *value) {
    (void)s, (void)value;
    CHECK;
    return (fmi1Status)berth_unsupported(B, "fmiGetIntegerStatus");
}

fmi1Status FMI1(fmiGetBooleanStatus)(fmi1Component c, const fmi1StatusKind s, fmi1Boolean *value) {
    (void)s, (void)value;
    CHECK;
    return (fmi1Status)berth_unsupported(B, "fmiGetBooleanStatus");
}

fmi1Status FMI1(fmiGetStringStatus)(fmi1Component c, const fmi1StatusKind s, fmi1String *value) {
    (void)s, (void)value;
    CHECK;
    return (fmi1Status)berth_unsupported(B, "fmiGetStringStatus");
}

#pragma GCC visibility pop
