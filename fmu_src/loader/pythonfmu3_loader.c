/* pythonfmu3_loader.c: the binaries/x86_64-linux/<modelIdentifier>.so of rapm-cosim's FMI 3.0
   Python FMUs (rapm-cosim build --fmi-version 3), in front of pythonfmu3 0.3.4's export library
   (kept beside it as RAPM_REAL_LIBRARY).

   pythonfmu3's library is a fork of pythonfmu's with the same two defects (the Python C API
   left unresolved: it loads only into a process that already runs Python; the exit-time
   release of an already destroyed std::shared_ptr<PyState> in finalizePythonInterpreter), so
   this loader is pythonfmu_loader.c (included below with RAPM_LOADER_FMI3: the Python start-up,
   numpy check, resource checks and the exit fix are the same code) with the FMI 3.0 functions:

   * fmi3InstantiateCoSimulation starts Python as fmi2Instantiate does (or uses the process's),
     checks numpy and the resources folder (FMI 3.0 passes a path, not a URI), then forwards;
     the model-exchange and scheduled-execution instantiations are refused (co-simulation only);
   * every other FMI 3.0 function is forwarded unchanged, with two corrections:
     fmi3Fatal becomes fmi3Error (as in the FMI 2.0 loader: the slaves keep the instance intact
     after an exception), and fmi3DoStep sets *eventHandlingNeeded and *earlyReturn to false
     before forwarding (pythonfmu3 never writes them);
   * fmi3EnterInitializationMode with a startTime other than 0 is refused with a message:
     pythonfmu3 drops the start time (the slave would start at 0 s). */

#define _GNU_SOURCE
#define RAPM_LOADER_FMI3 1
#include "fmi3Functions.h"

#define RAPM_FMI3_REAL_FIELDS \
    fmi3GetVersionTYPE *GetVersion; \
    fmi3SetDebugLoggingTYPE *SetDebugLogging; \
    fmi3InstantiateModelExchangeTYPE *InstantiateModelExchange; \
    fmi3InstantiateCoSimulationTYPE *InstantiateCoSimulation; \
    fmi3InstantiateScheduledExecutionTYPE *InstantiateScheduledExecution; \
    fmi3FreeInstanceTYPE *FreeInstance; \
    fmi3EnterInitializationModeTYPE *EnterInitializationMode; \
    fmi3ExitInitializationModeTYPE *ExitInitializationMode; \
    fmi3EnterEventModeTYPE *EnterEventMode; \
    fmi3TerminateTYPE *Terminate; \
    fmi3ResetTYPE *Reset; \
    fmi3GetFloat32TYPE *GetFloat32; \
    fmi3GetFloat64TYPE *GetFloat64; \
    fmi3GetInt8TYPE *GetInt8; \
    fmi3GetUInt8TYPE *GetUInt8; \
    fmi3GetInt16TYPE *GetInt16; \
    fmi3GetUInt16TYPE *GetUInt16; \
    fmi3GetInt32TYPE *GetInt32; \
    fmi3GetUInt32TYPE *GetUInt32; \
    fmi3GetInt64TYPE *GetInt64; \
    fmi3GetUInt64TYPE *GetUInt64; \
    fmi3GetBooleanTYPE *GetBoolean; \
    fmi3GetStringTYPE *GetString; \
    fmi3GetBinaryTYPE *GetBinary; \
    fmi3GetClockTYPE *GetClock; \
    fmi3SetFloat32TYPE *SetFloat32; \
    fmi3SetFloat64TYPE *SetFloat64; \
    fmi3SetInt8TYPE *SetInt8; \
    fmi3SetUInt8TYPE *SetUInt8; \
    fmi3SetInt16TYPE *SetInt16; \
    fmi3SetUInt16TYPE *SetUInt16; \
    fmi3SetInt32TYPE *SetInt32; \
    fmi3SetUInt32TYPE *SetUInt32; \
    fmi3SetInt64TYPE *SetInt64; \
    fmi3SetUInt64TYPE *SetUInt64; \
    fmi3SetBooleanTYPE *SetBoolean; \
    fmi3SetStringTYPE *SetString; \
    fmi3SetBinaryTYPE *SetBinary; \
    fmi3SetClockTYPE *SetClock; \
    fmi3GetNumberOfVariableDependenciesTYPE *GetNumberOfVariableDependencies; \
    fmi3GetVariableDependenciesTYPE *GetVariableDependencies; \
    fmi3GetFMUStateTYPE *GetFMUState; \
    fmi3SetFMUStateTYPE *SetFMUState; \
    fmi3FreeFMUStateTYPE *FreeFMUState; \
    fmi3SerializedFMUStateSizeTYPE *SerializedFMUStateSize; \
    fmi3SerializeFMUStateTYPE *SerializeFMUState; \
    fmi3DeserializeFMUStateTYPE *DeserializeFMUState; \
    fmi3GetDirectionalDerivativeTYPE *GetDirectionalDerivative; \
    fmi3GetAdjointDerivativeTYPE *GetAdjointDerivative; \
    fmi3EnterConfigurationModeTYPE *EnterConfigurationMode; \
    fmi3ExitConfigurationModeTYPE *ExitConfigurationMode; \
    fmi3GetIntervalDecimalTYPE *GetIntervalDecimal; \
    fmi3GetIntervalFractionTYPE *GetIntervalFraction; \
    fmi3GetShiftDecimalTYPE *GetShiftDecimal; \
    fmi3GetShiftFractionTYPE *GetShiftFraction; \
    fmi3SetIntervalDecimalTYPE *SetIntervalDecimal; \
    fmi3SetIntervalFractionTYPE *SetIntervalFraction; \
    fmi3SetShiftDecimalTYPE *SetShiftDecimal; \
    fmi3SetShiftFractionTYPE *SetShiftFraction; \
    fmi3EvaluateDiscreteStatesTYPE *EvaluateDiscreteStates; \
    fmi3UpdateDiscreteStatesTYPE *UpdateDiscreteStates; \
    fmi3EnterContinuousTimeModeTYPE *EnterContinuousTimeMode; \
    fmi3CompletedIntegratorStepTYPE *CompletedIntegratorStep; \
    fmi3SetTimeTYPE *SetTime; \
    fmi3SetContinuousStatesTYPE *SetContinuousStates; \
    fmi3GetContinuousStateDerivativesTYPE *GetContinuousStateDerivatives; \
    fmi3GetEventIndicatorsTYPE *GetEventIndicators; \
    fmi3GetContinuousStatesTYPE *GetContinuousStates; \
    fmi3GetNominalsOfContinuousStatesTYPE *GetNominalsOfContinuousStates; \
    fmi3GetNumberOfEventIndicatorsTYPE *GetNumberOfEventIndicators; \
    fmi3GetNumberOfContinuousStatesTYPE *GetNumberOfContinuousStates; \
    fmi3EnterStepModeTYPE *EnterStepMode; \
    fmi3GetOutputDerivativesTYPE *GetOutputDerivatives; \
    fmi3DoStepTYPE *DoStep; \
    fmi3ActivateModelPartitionTYPE *ActivateModelPartition;

#define REAL3(name) REAL(name, "fmi3" #name)
#define RAPM_FMI3_BIND_REAL \
    REAL3(GetVersion); \
    REAL3(SetDebugLogging); \
    REAL3(InstantiateModelExchange); \
    REAL3(InstantiateCoSimulation); \
    REAL3(InstantiateScheduledExecution); \
    REAL3(FreeInstance); \
    REAL3(EnterInitializationMode); \
    REAL3(ExitInitializationMode); \
    REAL3(EnterEventMode); \
    REAL3(Terminate); \
    REAL3(Reset); \
    REAL3(GetFloat32); \
    REAL3(GetFloat64); \
    REAL3(GetInt8); \
    REAL3(GetUInt8); \
    REAL3(GetInt16); \
    REAL3(GetUInt16); \
    REAL3(GetInt32); \
    REAL3(GetUInt32); \
    REAL3(GetInt64); \
    REAL3(GetUInt64); \
    REAL3(GetBoolean); \
    REAL3(GetString); \
    REAL3(GetBinary); \
    REAL3(GetClock); \
    REAL3(SetFloat32); \
    REAL3(SetFloat64); \
    REAL3(SetInt8); \
    REAL3(SetUInt8); \
    REAL3(SetInt16); \
    REAL3(SetUInt16); \
    REAL3(SetInt32); \
    REAL3(SetUInt32); \
    REAL3(SetInt64); \
    REAL3(SetUInt64); \
    REAL3(SetBoolean); \
    REAL3(SetString); \
    REAL3(SetBinary); \
    REAL3(SetClock); \
    REAL3(GetNumberOfVariableDependencies); \
    REAL3(GetVariableDependencies); \
    REAL3(GetFMUState); \
    REAL3(SetFMUState); \
    REAL3(FreeFMUState); \
    REAL3(SerializedFMUStateSize); \
    REAL3(SerializeFMUState); \
    REAL3(DeserializeFMUState); \
    REAL3(GetDirectionalDerivative); \
    REAL3(GetAdjointDerivative); \
    REAL3(EnterConfigurationMode); \
    REAL3(ExitConfigurationMode); \
    REAL3(GetIntervalDecimal); \
    REAL3(GetIntervalFraction); \
    REAL3(GetShiftDecimal); \
    REAL3(GetShiftFraction); \
    REAL3(SetIntervalDecimal); \
    REAL3(SetIntervalFraction); \
    REAL3(SetShiftDecimal); \
    REAL3(SetShiftFraction); \
    REAL3(EvaluateDiscreteStates); \
    REAL3(UpdateDiscreteStates); \
    REAL3(EnterContinuousTimeMode); \
    REAL3(CompletedIntegratorStep); \
    REAL3(SetTime); \
    REAL3(SetContinuousStates); \
    REAL3(GetContinuousStateDerivatives); \
    REAL3(GetEventIndicators); \
    REAL3(GetContinuousStates); \
    REAL3(GetNominalsOfContinuousStates); \
    REAL3(GetNumberOfEventIndicators); \
    REAL3(GetNumberOfContinuousStates); \
    REAL3(EnterStepMode); \
    REAL3(GetOutputDerivatives); \
    REAL3(DoStep); \
    REAL3(ActivateModelPartition);

#include "pythonfmu_loader.c"

/* --------------------------------------------------------------------------- logging */

static void vsay3(fmi3LogMessageCallback log, fmi3InstanceEnvironment env, fmi3Status status,
                  const char *category, const char *fmt, va_list ap) {
    char text[MSG_SIZE];
    vsnprintf(text, sizeof text, fmt, ap);
    if (log != NULL)
        log(env, status, category, text);  /* FMI 3.0: the message is not a format */
    else
        fprintf(stderr, "%s: %s\n", RAPM_MODEL_IDENTIFIER, text);
}

static void say3(fmi3LogMessageCallback log, fmi3InstanceEnvironment env, fmi3Status status,
                 const char *category, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vsay3(log, env, status, category, fmt, ap);
    va_end(ap);
}

/* which logger each instance was given (for the loader's own messages after instantiation) */
typedef struct Logged {
    fmi3Instance instance;
    fmi3LogMessageCallback log;
    fmi3InstanceEnvironment env;
    struct Logged *next;
} Logged;
static Logged *logged = NULL;
static pthread_mutex_t logged_lock = PTHREAD_MUTEX_INITIALIZER;

static void remember(fmi3Instance c, fmi3LogMessageCallback log, fmi3InstanceEnvironment env) {
    Logged *l = malloc(sizeof *l);
    if (l == NULL) return;
    l->instance = c;
    l->log = log;
    l->env = env;
    pthread_mutex_lock(&logged_lock);
    l->next = logged;
    logged = l;
    pthread_mutex_unlock(&logged_lock);
}

static void forget(fmi3Instance c) {
    pthread_mutex_lock(&logged_lock);
    for (Logged **p = &logged; *p != NULL; p = &(*p)->next) {
        if ((*p)->instance == c) {
            Logged *l = *p;
            *p = l->next;
            free(l);
            break;
        }
    }
    pthread_mutex_unlock(&logged_lock);
}

static Logged find(fmi3Instance c) {
    Logged out = {c, NULL, NULL, NULL};
    pthread_mutex_lock(&logged_lock);
    for (Logged *l = logged; l != NULL; l = l->next)
        if (l->instance == c) { out = *l; break; }
    pthread_mutex_unlock(&logged_lock);
    return out;
}

/* ------------------------------------------------------------------------- FMI 3.0 API */

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate) {
    char err[MSG_SIZE];
    if (resourcePath == NULL || !check_resource_folder(resourcePath, err, sizeof err)) {
        if (resourcePath == NULL) snprintf(err, sizeof err, "no resource path given");
        say3(logMessage, instanceEnvironment, fmi3Error, "logStatusError", "%s: fmi3InstantiateCoSimulation failed: %s",
             RAPM_MODEL_IDENTIFIER, err);
        return NULL;
    }
    pthread_mutex_lock(&load_lock);
    flockfile(stderr);  /* one Python start-up per process, whatever the FMU (see the FMI 2.0 loader) */
    int ok = ensure_python(err, sizeof err);
    funlockfile(stderr);
    ok = ok && ensure_real(err, sizeof err);
    pthread_mutex_unlock(&load_lock);
    if (!ok || !check_numpy(err, sizeof err)) {
        say3(logMessage, instanceEnvironment, fmi3Fatal, "logStatusFatal", "%s: fmi3InstantiateCoSimulation failed: %s",
             RAPM_MODEL_IDENTIFIER, err);
        return NULL;
    }
    if (python_started)
        say3(logMessage, instanceEnvironment, python_rejected ? fmi3Warning : fmi3OK,
             python_rejected ? "logStatusWarning" : "logAll", "%s: runs in the Python %s (%s)%s%s",
             RAPM_MODEL_IDENTIFIER, python_used, python_origin, python_tried[0] ? "; not used: " : "", python_tried);
    fmi3Instance c = real.InstantiateCoSimulation(instanceName, instantiationToken, resourcePath, visible, loggingOn,
                                                  eventModeUsed, earlyReturnAllowed, requiredIntermediateVariables,
                                                  nRequiredIntermediateVariables, instanceEnvironment, logMessage,
                                                  intermediateUpdate);
    if (c != NULL) remember(c, logMessage, instanceEnvironment);
    if (c == NULL && python_started)
        say3(logMessage, instanceEnvironment, fmi3Fatal, "logStatusFatal",
             "%s: fmi3InstantiateCoSimulation failed in the Python %s started for this process (see the message "
             "before); if a package is missing, %s", RAPM_MODEL_IDENTIFIER, python_used, how_to_override());
    return c;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    say3(logMessage, instanceEnvironment, fmi3Error, "logStatusError",
         "%s: fmi3InstantiateModelExchange: this FMU is co-simulation only", RAPM_MODEL_IDENTIFIER);
    return NULL;
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                               fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption) {
    say3(logMessage, instanceEnvironment, fmi3Error, "logStatusError",
         "%s: fmi3InstantiateScheduledExecution: this FMU is co-simulation only", RAPM_MODEL_IDENTIFIER);
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance) {
    if (instance == NULL) return;
    forget(instance);
    if (real.FreeInstance != NULL) real.FreeInstance(instance);
}

/* pythonfmu3 returns fmi3Fatal for every exception escaping a slave method; our slaves keep
   the instance intact after one (rapm_cosim.fmu.slave_core._fmi_entry): fmi3Error */
static fmi3Status as_error3(fmi3Status s) { return s == fmi3Fatal ? fmi3Error : s; }

#define FORWARD3(field, ...) return real.field != NULL ? as_error3(real.field(__VA_ARGS__)) : fmi3Error

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn,
                      fmi3Float64 *lastSuccessfulTime) {
    /* pythonfmu3 writes only terminateSimulation (and lastSuccessfulTime) */
    if (eventHandlingNeeded != NULL) *eventHandlingNeeded = fmi3False;
    if (earlyReturn != NULL) *earlyReturn = fmi3False;
    if (terminateSimulation != NULL) *terminateSimulation = fmi3False;
    FORWARD3(DoStep, instance, currentCommunicationPoint, communicationStepSize, noSetFMUStatePriorToCurrentPoint,
             eventHandlingNeeded, terminateSimulation, earlyReturn, lastSuccessfulTime);
}

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories, const fmi3String categories[]) {
    FORWARD3(SetDebugLogging, instance, loggingOn, nCategories, categories);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance, fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    if (startTime != 0.0) {
        /* pythonfmu3 drops startTime: the slave would start at 0 s */
        Logged l = find(instance);
        say3(l.log, l.env, fmi3Error, "logStatusError", "%s: fmi3EnterInitializationMode: startTime = %.17g s "
             "refused: this FMU (pythonfmu3 0.3.4 drops the start time) can only start at 0 s",
             RAPM_MODEL_IDENTIFIER, startTime);
        return fmi3Error;
    }
    FORWARD3(EnterInitializationMode, instance, toleranceDefined, tolerance, startTime, stopTimeDefined, stopTime);
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    FORWARD3(ExitInitializationMode, instance);
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance) {
    FORWARD3(EnterEventMode, instance);
}

fmi3Status fmi3Terminate(fmi3Instance instance) {
    FORWARD3(Terminate, instance);
}

fmi3Status fmi3Reset(fmi3Instance instance) {
    FORWARD3(Reset, instance);
}

fmi3Status fmi3GetFloat32(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3Float32 values[], size_t nValues) {
    FORWARD3(GetFloat32, instance, valueReferences, nValueReferences, values, nValues);
}

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3Float64 values[], size_t nValues) {
    FORWARD3(GetFloat64, instance, valueReferences, nValueReferences, values, nValues);
}

fmi3Status fmi3GetInt8(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3Int8 values[], size_t nValues) {
    FORWARD3(GetInt8, instance, valueReferences, nValueReferences, values, nValues);
}

fmi3Status fmi3GetUInt8(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3UInt8 values[], size_t nValues) {
    FORWARD3(GetUInt8, instance, valueReferences, nValueReferences, values, nValues);
}

fmi3Status fmi3GetInt16(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3Int16 values[], size_t nValues) {
    FORWARD3(GetInt16, instance, valueReferences, nValueReferences, values, nValues);
}

fmi3Status fmi3GetUInt16(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3UInt16 values[], size_t nValues) {
    FORWARD3(GetUInt16, instance, valueReferences, nValueReferences, values, nValues);
}

fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3Int32 values[], size_t nValues) {
    FORWARD3(GetInt32, instance, valueReferences, nValueReferences, values, nValues);
}

fmi3Status fmi3GetUInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3UInt32 values[], size_t nValues) {
    FORWARD3(GetUInt32, instance, valueReferences, nValueReferences, values, nValues);
}

fmi3Status fmi3GetInt64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3Int64 values[], size_t nValues) {
    FORWARD3(GetInt64, instance, valueReferences, nValueReferences, values, nValues);
}

fmi3Status fmi3GetUInt64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3UInt64 values[], size_t nValues) {
    FORWARD3(GetUInt64, instance, valueReferences, nValueReferences, values, nValues);
}

fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3Boolean values[], size_t nValues) {
    FORWARD3(GetBoolean, instance, valueReferences, nValueReferences, values, nValues);
}

fmi3Status fmi3GetString(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3String values[], size_t nValues) {
    FORWARD3(GetString, instance, valueReferences, nValueReferences, values, nValues);
}

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, size_t valueSizes[], fmi3Binary values[], size_t nValues) {
    FORWARD3(GetBinary, instance, valueReferences, nValueReferences, valueSizes, values, nValues);
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3Clock values[]) {
    FORWARD3(GetClock, instance, valueReferences, nValueReferences, values);
}

fmi3Status fmi3SetFloat32(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3Float32 values[], size_t nValues) {
    FORWARD3(SetFloat32, instance, valueReferences, nValueReferences, values, nValues);
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3Float64 values[], size_t nValues) {
    FORWARD3(SetFloat64, instance, valueReferences, nValueReferences, values, nValues);
}

fmi3Status fmi3SetInt8(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3Int8 values[], size_t nValues) {
    FORWARD3(SetInt8, instance, valueReferences, nValueReferences, values, nValues);
}

fmi3Status fmi3SetUInt8(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3UInt8 values[], size_t nValues) {
    FORWARD3(SetUInt8, instance, valueReferences, nValueReferences, values, nValues);
}

fmi3Status fmi3SetInt16(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3Int16 values[], size_t nValues) {
    FORWARD3(SetInt16, instance, valueReferences, nValueReferences, values, nValues);
}

fmi3Status fmi3SetUInt16(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3UInt16 values[], size_t nValues) {
    FORWARD3(SetUInt16, instance, valueReferences, nValueReferences, values, nValues);
}

fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3Int32 values[], size_t nValues) {
    FORWARD3(SetInt32, instance, valueReferences, nValueReferences, values, nValues);
}

fmi3Status fmi3SetUInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3UInt32 values[], size_t nValues) {
    FORWARD3(SetUInt32, instance, valueReferences, nValueReferences, values, nValues);
}

fmi3Status fmi3SetInt64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3Int64 values[], size_t nValues) {
    FORWARD3(SetInt64, instance, valueReferences, nValueReferences, values, nValues);
}

fmi3Status fmi3SetUInt64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3UInt64 values[], size_t nValues) {
    FORWARD3(SetUInt64, instance, valueReferences, nValueReferences, values, nValues);
}

fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3Boolean values[], size_t nValues) {
    FORWARD3(SetBoolean, instance, valueReferences, nValueReferences, values, nValues);
}

fmi3Status fmi3SetString(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3String values[], size_t nValues) {
    FORWARD3(SetString, instance, valueReferences, nValueReferences, values, nValues);
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const size_t valueSizes[], const fmi3Binary values[], size_t nValues) {
    FORWARD3(SetBinary, instance, valueReferences, nValueReferences, valueSizes, values, nValues);
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3Clock values[]) {
    FORWARD3(SetClock, instance, valueReferences, nValueReferences, values);
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference valueReference, size_t* nDependencies) {
    FORWARD3(GetNumberOfVariableDependencies, instance, valueReference, nDependencies);
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent, size_t elementIndicesOfDependent[], fmi3ValueReference independents[], size_t elementIndicesOfIndependents[], fmi3DependencyKind dependencyKinds[], size_t nDependencies) {
    FORWARD3(GetVariableDependencies, instance, dependent, elementIndicesOfDependent, independents, elementIndicesOfIndependents, dependencyKinds, nDependencies);
}

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState* FMUState) {
    FORWARD3(GetFMUState, instance, FMUState);
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    FORWARD3(SetFMUState, instance, FMUState);
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState* FMUState) {
    FORWARD3(FreeFMUState, instance, FMUState);
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t* size) {
    FORWARD3(SerializedFMUStateSize, instance, FMUState, size);
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[], size_t size) {
    FORWARD3(SerializeFMUState, instance, FMUState, serializedState, size);
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size, fmi3FMUState* FMUState) {
    FORWARD3(DeserializeFMUState, instance, serializedState, size, FMUState);
}

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns, const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[], size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
    FORWARD3(GetDirectionalDerivative, instance, unknowns, nUnknowns, knowns, nKnowns, seed, nSeed, sensitivity, nSensitivity);
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns, const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[], size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
    FORWARD3(GetAdjointDerivative, instance, unknowns, nUnknowns, knowns, nKnowns, seed, nSeed, sensitivity, nSensitivity);
}

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) {
    FORWARD3(EnterConfigurationMode, instance);
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) {
    FORWARD3(ExitConfigurationMode, instance);
}

fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[]) {
    FORWARD3(GetIntervalDecimal, instance, valueReferences, nValueReferences, intervals, qualifiers);
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[], fmi3IntervalQualifier qualifiers[]) {
    FORWARD3(GetIntervalFraction, instance, valueReferences, nValueReferences, counters, resolutions, qualifiers);
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3Float64 shifts[]) {
    FORWARD3(GetShiftDecimal, instance, valueReferences, nValueReferences, shifts);
}

fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[]) {
    FORWARD3(GetShiftFraction, instance, valueReferences, nValueReferences, counters, resolutions);
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3Float64 intervals[]) {
    FORWARD3(SetIntervalDecimal, instance, valueReferences, nValueReferences, intervals);
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
    FORWARD3(SetIntervalFraction, instance, valueReferences, nValueReferences, counters, resolutions);
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3Float64 shifts[]) {
    FORWARD3(SetShiftDecimal, instance, valueReferences, nValueReferences, shifts);
}

fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
    FORWARD3(SetShiftFraction, instance, valueReferences, nValueReferences, counters, resolutions);
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) {
    FORWARD3(EvaluateDiscreteStates, instance);
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean* discreteStatesNeedUpdate, fmi3Boolean* terminateSimulation, fmi3Boolean* nominalsOfContinuousStatesChanged, fmi3Boolean* valuesOfContinuousStatesChanged, fmi3Boolean* nextEventTimeDefined, fmi3Float64* nextEventTime) {
    FORWARD3(UpdateDiscreteStates, instance, discreteStatesNeedUpdate, terminateSimulation, nominalsOfContinuousStatesChanged, valuesOfContinuousStatesChanged, nextEventTimeDefined, nextEventTime);
}

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) {
    FORWARD3(EnterContinuousTimeMode, instance);
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint, fmi3Boolean* enterEventMode, fmi3Boolean* terminateSimulation) {
    FORWARD3(CompletedIntegratorStep, instance, noSetFMUStatePriorToCurrentPoint, enterEventMode, terminateSimulation);
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) {
    FORWARD3(SetTime, instance, time);
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[], size_t nContinuousStates) {
    FORWARD3(SetContinuousStates, instance, continuousStates, nContinuousStates);
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[], size_t nContinuousStates) {
    FORWARD3(GetContinuousStateDerivatives, instance, derivatives, nContinuousStates);
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[], size_t nEventIndicators) {
    FORWARD3(GetEventIndicators, instance, eventIndicators, nEventIndicators);
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[], size_t nContinuousStates) {
    FORWARD3(GetContinuousStates, instance, continuousStates, nContinuousStates);
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[], size_t nContinuousStates) {
    FORWARD3(GetNominalsOfContinuousStates, instance, nominals, nContinuousStates);
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t* nEventIndicators) {
    FORWARD3(GetNumberOfEventIndicators, instance, nEventIndicators);
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t* nContinuousStates) {
    FORWARD3(GetNumberOfContinuousStates, instance, nContinuousStates);
}

fmi3Status fmi3EnterStepMode(fmi3Instance instance) {
    FORWARD3(EnterStepMode, instance);
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3Int32 orders[], fmi3Float64 values[], size_t nValues) {
    FORWARD3(GetOutputDerivatives, instance, valueReferences, nValueReferences, orders, values, nValues);
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference, fmi3Float64 activationTime) {
    FORWARD3(ActivateModelPartition, instance, clockReference, activationTime);
}
