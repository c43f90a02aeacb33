/* Version-independent co-simulation glue shared by fmi2Functions.c and fmi3Functions.c.
 *
 * The FMI wrappers own the state machine and the instance; the model (model.c) only sees a
 * ModelInstance through the functions declared at the bottom of this file.
 */
#ifndef FSIGC_COSIMULATION_H
#define FSIGC_COSIMULATION_H

#include <stdbool.h>
#include <stddef.h>

#include "config.h"

/* Same numeric values as fmi2Status / fmi3Status. */
typedef enum { OK = 0, Warning = 1, Discard = 2, Error = 3, Fatal = 4 } Status;

/* Life-cycle states of a co-simulation instance (one bit each, so that a set of allowed
 * states is a mask). */
typedef enum {
    StartAndEnd = 1 << 0,
    Instantiated = 1 << 1,
    InitializationMode = 1 << 2,
    StepMode = 1 << 3,
    Terminated = 1 << 4,
    ErrorState = 1 << 5
} ModelState;

typedef void (*LogMessageFn)(void *env, const char *instanceName, Status status,
                             const char *category, const char *message);

/* Any function pointer (ISO C forbids storing one in a void *). */
typedef void (*AnyFunction)(void);

typedef struct {
    char *instanceName;
    LogMessageFn logMessage; /* version-specific adapter to the importer's logger */
    void *componentEnvironment;
    AnyFunction importerLogger; /* the importer's own callback, called by logMessage */
    bool loggingOn;
    int fmiVersion;          /* 2 or 3 */
    ModelState state;
    double time;
    ModelData data;
} ModelInstance;

/* The part of an instance that an FMU state saves and restores. */
typedef struct {
    unsigned long magic;
    ModelState state;
    double time;
    ModelData data;
} SavedState;

#define SAVED_STATE_MAGIC 0x51554144UL /* "QUAD" */

/* ---- glue helpers (cosimulation.c) ---- */

ModelInstance *createInstance(const char *instanceName, int fmiVersion, LogMessageFn logMessage,
                              void *componentEnvironment, AnyFunction importerLogger, bool loggingOn);
void freeInstance(ModelInstance *comp);
void resetInstance(ModelInstance *comp);

/* Log an error (always) or an informational message (only when logging is on). */
void logError(ModelInstance *comp, const char *format, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 2, 3)))
#endif
    ;
void logInfo(ModelInstance *comp, const char *format, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 2, 3)))
#endif
    ;

/* true if comp is in one of the states in mask, else logs "<f> must not be called in state
 * <s>" and returns false. */
bool allowedIn(ModelInstance *comp, const char *function, unsigned mask);
const char *stateName(ModelState state);

Status checkString(ModelInstance *comp, const char *function, const char *what, const void *p);

Status getFMUState(ModelInstance *comp, SavedState **out);
Status setFMUState(ModelInstance *comp, const SavedState *saved);
Status serializeFMUState(ModelInstance *comp, const SavedState *saved, unsigned char *bytes,
                         size_t size);
Status deserializeFMUState(ModelInstance *comp, const unsigned char *bytes, size_t size,
                           SavedState **out);

/* Shared co-simulation calls with version-independent state checks. */
Status doEnterInitializationMode(ModelInstance *comp, const char *function);
Status doExitInitializationMode(ModelInstance *comp, const char *function);
Status doStep(ModelInstance *comp, const char *function, double currentCommunicationPoint,
              double communicationStepSize);
Status doTerminate(ModelInstance *comp, const char *function);
Status doGetFloat64(ModelInstance *comp, const char *function, const unsigned int vr[],
                    size_t nvr, double value[]);
Status doSetFloat64(ModelInstance *comp, const char *function, const unsigned int vr[],
                    size_t nvr, const double value[]);

/* ---- the model (model.c) ---- */

/* Set parameters and inputs to their start values. */
void setStartValues(ModelData *m);

/* Check the parameters together (e.g. thrust_min <= thrust_max) and copy the initial state
 * into m->s. Returns Error, after logging a message naming the variable, if they are not
 * consistent. */
Status initializeState(ModelInstance *comp);

/* Value of the variable vr (a parameter, input or output). In initialization mode outputs are
 * those of the initial state. */
Status getReal(ModelInstance *comp, unsigned int vr, double *value);

/* Set an input or a parameter; rejects (Error, with a message naming the variable) values that
 * are not finite or out of range and variables that may not be set in the current state. */
Status setReal(ModelInstance *comp, unsigned int vr, double value);

/* Advance m->s by h (> 0, checked by the caller): RK4 sub-steps of the rigid body, the
 * actuator lag solved exactly. Returns Error, after logging a message that starts with
 * function, if h needs more than MAX_SUBSTEPS_PER_STEP sub-steps (nothing is computed) or the
 * state becomes non-finite (m->s is left unchanged). */
Status stepModel(ModelInstance *comp, const char *function, double h);

/* Check model data restored from outside (a deserialised FMU state): every parameter finite
 * and in range, every input finite and, once initialised (initialized true), the parameters
 * consistent and the state finite with a non-zero quaternion. Returns Error, after logging a
 * message that starts with function and names the variable, otherwise OK. */
Status checkRestoredData(ModelInstance *comp, const ModelData *m, bool initialized,
                         const char *function);

#endif /* FSIGC_COSIMULATION_H */
