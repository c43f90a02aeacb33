/* Version-independent co-simulation glue: instance life cycle, state machine, logging and FMU
 * state copies. Written once for the FMI 2 and FMI 3 wrappers. */
#include "cosimulation.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define MESSAGE_SIZE 512

ModelInstance *createInstance(const char *instanceName, int fmiVersion, LogMessageFn logMessage,
                              void *componentEnvironment, AnyFunction importerLogger, bool loggingOn) {
    ModelInstance *comp;
    size_t n;

    if (!instanceName) instanceName = "";
    comp = (ModelInstance *)calloc(1, sizeof(ModelInstance));
    if (!comp) return NULL;
    n = strlen(instanceName) + 1;
    comp->instanceName = (char *)malloc(n);
    if (!comp->instanceName) {
        free(comp);
        return NULL;
    }
    memcpy(comp->instanceName, instanceName, n);
    comp->fmiVersion = fmiVersion;
    comp->logMessage = logMessage;
    comp->componentEnvironment = componentEnvironment;
    comp->importerLogger = importerLogger;
    comp->loggingOn = loggingOn;
    comp->state = Instantiated;
    comp->time = 0.0;
    setStartValues(&comp->data);
    return comp;
}

void freeInstance(ModelInstance *comp) {
    if (!comp) return;
    free(comp->instanceName);
    free(comp);
}

void resetInstance(ModelInstance *comp) {
    comp->state = Instantiated;
    comp->time = 0.0;
    setStartValues(&comp->data);
}

static void logv(ModelInstance *comp, Status status, const char *category, const char *format,
                 va_list args) {
    char message[MESSAGE_SIZE];
    if (!comp || !comp->logMessage) return;
    vsnprintf(message, sizeof(message), format, args);
    comp->logMessage(comp, comp->instanceName, status, category, message);
}

void logError(ModelInstance *comp, const char *format, ...) {
    va_list args;
    va_start(args, format);
    logv(comp, Error, "logStatusError", format, args);
    va_end(args);
}

void logInfo(ModelInstance *comp, const char *format, ...) {
    va_list args;
    if (!comp || !comp->loggingOn) return;
    va_start(args, format);
    logv(comp, OK, "logEvents", format, args);
    va_end(args);
}

const char *stateName(ModelState state) {
    switch (state) {
        case StartAndEnd: return "StartAndEnd";
        case Instantiated: return "Instantiated";
        case InitializationMode: return "InitializationMode";
        case StepMode: return "StepMode";
        case Terminated: return "Terminated";
        case ErrorState: return "Error";
        default: return "unknown";
    }
}

bool allowedIn(ModelInstance *comp, const char *function, unsigned mask) {
    if (!comp) return false;
    if (comp->state & mask) return true;
    logError(comp, "%s must not be called in state %s", function, stateName(comp->state));
    return false;
}

Status checkString(ModelInstance *comp, const char *function, const char *what, const void *p) {
    if (p) return OK;
    logError(comp, "%s: argument %s must not be NULL", function, what);
    return Error;
}

/* ---- FMU state ---- */

#define STATE_SAVEABLE (Instantiated | InitializationMode | StepMode | Terminated)

Status getFMUState(ModelInstance *comp, SavedState **out) {
    SavedState *saved;
    if (!allowedIn(comp, "GetFMUState", STATE_SAVEABLE)) return Error;
    if (checkString(comp, "GetFMUState", "FMUState", out) != OK) return Error;
    saved = *out ? *out : (SavedState *)calloc(1, sizeof(SavedState));
    if (!saved) {
        logError(comp, "GetFMUState: out of memory");
        return Error;
    }
    saved->magic = SAVED_STATE_MAGIC;
    saved->state = comp->state;
    saved->time = comp->time;
    saved->data = comp->data;
    *out = saved;
    return OK;
}

Status setFMUState(ModelInstance *comp, const SavedState *saved) {
    /* also in the error state: restoring a state retrieved before the error is how the
     * standard lets a simulation go on after fmi2Error (FMI 2.0.1, 2.1.3) */
    if (!allowedIn(comp, "SetFMUState", STATE_SAVEABLE | ErrorState)) return Error;
    if (!saved || saved->magic != SAVED_STATE_MAGIC) {
        logError(comp, "SetFMUState: FMUState is not a state of this model");
        return Error;
    }
    comp->state = saved->state;
    comp->time = saved->time;
    comp->data = saved->data;
    return OK;
}

Status serializeFMUState(ModelInstance *comp, const SavedState *saved, unsigned char *bytes,
                         size_t size) {
    if (!allowedIn(comp, "SerializeFMUState", STATE_SAVEABLE)) return Error;
    if (!saved || saved->magic != SAVED_STATE_MAGIC) {
        logError(comp, "SerializeFMUState: FMUState is not a state of this model");
        return Error;
    }
    if (!bytes || size < sizeof(SavedState)) {
        logError(comp, "SerializeFMUState: size must be at least %lu bytes, got %lu",
                 (unsigned long)sizeof(SavedState), (unsigned long)size);
        return Error;
    }
    memcpy(bytes, saved, sizeof(SavedState));
    return OK;
}

Status deserializeFMUState(ModelInstance *comp, const unsigned char *bytes, size_t size,
                           SavedState **out) {
    SavedState tmp;
    if (!allowedIn(comp, "DeserializeFMUState", STATE_SAVEABLE)) return Error;
    if (checkString(comp, "DeserializeFMUState", "FMUState", out) != OK) return Error;
    if (!bytes || size != sizeof(SavedState)) {
        logError(comp, "DeserializeFMUState: size must be %lu bytes, got %lu",
                 (unsigned long)sizeof(SavedState), (unsigned long)size);
        return Error;
    }
    memcpy(&tmp, bytes, sizeof(tmp));
    if (tmp.magic != SAVED_STATE_MAGIC) {
        logError(comp, "DeserializeFMUState: the bytes are not a serialized state of this model");
        return Error;
    }
    /* exactly one life-cycle state, and one that can be saved */
    if (!((unsigned)tmp.state & STATE_SAVEABLE) ||
        ((unsigned)tmp.state & ((unsigned)tmp.state - 1u)) != 0u) {
        logError(comp, "DeserializeFMUState: the bytes are not a serialized state of this model "
                       "(invalid life-cycle state 0x%x)", (unsigned)tmp.state);
        return Error;
    }
    if (!isfinite(tmp.time)) {
        logError(comp, "DeserializeFMUState: restored time must be finite, got %g", tmp.time);
        return Error;
    }
    if (checkRestoredData(comp, &tmp.data, (tmp.state & (StepMode | Terminated)) != 0,
                          "DeserializeFMUState") != OK) {
        return Error;
    }
    if (!*out) *out = (SavedState *)calloc(1, sizeof(SavedState));
    if (!*out) {
        logError(comp, "DeserializeFMUState: out of memory");
        return Error;
    }
    **out = tmp;
    return OK;
}

/* ---- shared calls ---- */

Status doEnterInitializationMode(ModelInstance *comp, const char *function) {
    if (!allowedIn(comp, function, Instantiated)) return Error;
    comp->state = InitializationMode;
    return OK;
}

Status doExitInitializationMode(ModelInstance *comp, const char *function) {
    if (!allowedIn(comp, function, InitializationMode)) return Error;
    if (initializeState(comp) != OK) return Error;
    comp->state = StepMode;
    return OK;
}

Status doStep(ModelInstance *comp, const char *function, double currentCommunicationPoint,
              double communicationStepSize) {
    Status status;
    if (!allowedIn(comp, function, StepMode)) return Error;
    if (!isfinite(currentCommunicationPoint)) {
        logError(comp, "%s: currentCommunicationPoint must be finite, got %g", function,
                 currentCommunicationPoint);
        return Error;
    }
    if (!(communicationStepSize > 0.0) || !isfinite(communicationStepSize)) {
        logError(comp, "%s: communicationStepSize must be positive and finite, got %g", function,
                 communicationStepSize);
        return Error;
    }
    /* the importer's time must be the instance's (after Set/DeserializeFMUState, the restored
     * time), up to a relative rounding allowance */
    if (fabs(currentCommunicationPoint - comp->time) >
        1e-9 * fmax(1.0, fabs(comp->time)) + 1e-12) {
        logError(comp, "%s: currentCommunicationPoint (%.17g s) differs from the instance's time "
                       "(%.17g s)", function, currentCommunicationPoint, comp->time);
        return Error;
    }
    comp->time = currentCommunicationPoint;
    status = stepModel(comp, function, communicationStepSize);
    if (status != OK) {
        /* the state the standard prescribes after a failed step: FMI 2's error state, FMI 3's
         * Terminated (FMI 3.0.2, 2.3.1); either allows Get (for diagnosis), SetFMUState, Reset
         * and FreeInstance */
        comp->state = comp->fmiVersion == 3 ? Terminated : ErrorState;
        return status;
    }
    comp->time = currentCommunicationPoint + communicationStepSize;
    return OK;
}

Status doTerminate(ModelInstance *comp, const char *function) {
    if (!allowedIn(comp, function, StepMode)) return Error;
    comp->state = Terminated;
    return OK;
}

#define STATE_READABLE (InitializationMode | StepMode | Terminated | ErrorState)
#define STATE_WRITABLE (Instantiated | InitializationMode | StepMode)

Status doGetFloat64(ModelInstance *comp, const char *function, const unsigned int vr[],
                    size_t nvr, double value[]) {
    size_t i;
    if (!allowedIn(comp, function, STATE_READABLE)) return Error;
    if (nvr == 0) return OK;
    if (checkString(comp, function, "vr", vr) != OK) return Error;
    if (checkString(comp, function, "value", value) != OK) return Error;
    for (i = 0; i < nvr; i++) {
        if (comp->fmiVersion == 3 && vr[i] == vr_time) {
            value[i] = comp->time; /* FMI 3's independent variable */
        } else if (getReal(comp, vr[i], &value[i]) != OK) {
            return Error;
        }
    }
    return OK;
}

Status doSetFloat64(ModelInstance *comp, const char *function, const unsigned int vr[],
                    size_t nvr, const double value[]) {
    ModelData saved;
    size_t i;
    if (!allowedIn(comp, function, STATE_WRITABLE)) return Error;
    if (nvr == 0) return OK;
    if (checkString(comp, function, "vr", vr) != OK) return Error;
    if (checkString(comp, function, "value", value) != OK) return Error;
    saved = comp->data; /* a rejected call leaves every variable unchanged */
    for (i = 0; i < nvr; i++) {
        if (setReal(comp, vr[i], value[i]) != OK) {
            comp->data = saved;
            return Error;
        }
    }
    return OK;
}
