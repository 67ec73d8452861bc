/*
 * fmi2_glue.c - the FMI 2.0 co-simulation API over one model (the file included before
 * this one): instance life cycle and its state machine, typed get/set by value
 * reference through the generated variable table, the host's logger, and FMU state
 * get/set/serialise as a copy of the model's plain-data state.
 *
 * The model provides:
 *   struct NatModel { NatValues v; ... };          everything is plain data
 *   model_defaults(m)                              start values, internals at rest
 *   model_configure(inst, m, report)               build from the parameters; 0 or -1
 *   model_inputs_set(m)                            after inputs were set (feedthrough)
 *   model_do_step(inst, m, t, h)                   one communication step; 0 or -1
 * A model whose state is not plain data (window buffers on the heap) defines
 * NAT_HEAP_STATE and provides model_rings(m, rings), which lists every heap buffer (at
 * most NAT_MAX_RINGS): the glue frees them, and an FMU state is the model's bytes followed
 * by theirs (nat_windows.c's nat_state_*).
 * Parameters are read when initialisation mode is left; until then an output read after
 * a parameter changed reconfigures quietly (FMI 2.0 lets a master read calculated
 * values in initialisation mode), as the Python wrappers do.
 */
typedef enum {
    NAT_MODE_INSTANTIATED,
    NAT_MODE_INITIALIZATION,
    NAT_MODE_STEPPING,
    NAT_MODE_TERMINATED,
    NAT_MODE_ERROR
} NatMode;

struct NatInstance {
    fmi2CallbackFunctions cb;
    char *instance_name;
    fmi2Boolean logging_on;
    NatMode mode;
    int dirty; /* a parameter changed since the model was last configured */
    NatModel m;
};

/* What fmi2SerializeFMUstate writes before the state's bytes. */
typedef struct {
    char magic[8];
    char guid[48];
    size_t size;
} NatSerialHeader;

static void *nat_alloc(const NatInstance *inst, size_t size) {
    if (inst->cb.allocateMemory) return inst->cb.allocateMemory(1, size);
    return calloc(1, size);
}

static void nat_free(const NatInstance *inst, void *p) {
    if (inst->cb.freeMemory) inst->cb.freeMemory(p);
    else free(p);
}

static void nat_log(const NatInstance *inst, fmi2Status status, const char *fmt, ...) {
    char msg[2048], escaped[4096];
    va_list ap;
    if (inst == NULL || inst->cb.logger == NULL) return;
    /* Errors always reach the host; warnings and the rest with loggingOn (as pythonfmu). */
    if (status < fmi2Discard && !inst->logging_on) return;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    /* The host formats the message printf-style: a '%' must reach it as "%%". */
    size_t j = 0;
    for (size_t i = 0; msg[i] && j + 2 < sizeof escaped; ++i) {
        escaped[j++] = msg[i];
        if (msg[i] == '%') escaped[j++] = '%';
    }
    escaped[j] = '\0';
    const char *category = status == fmi2Error     ? "logStatusError"
                           : status == fmi2Warning ? "logStatusWarning"
                           : status == fmi2Fatal   ? "logStatusFatal"
                                                   : "logAll";
    inst->cb.logger(inst->cb.componentEnvironment, inst->instance_name, status, category,
                    escaped);
}

/* Refuse a call that the FMI 2.0 state machine does not allow in the current mode. */
static int nat_allowed(NatInstance *inst, const char *function, unsigned modes) {
    static const char *const names[] = {"instantiated", "initialisation mode", "stepping",
                                        "terminated", "error"};
    if (modes & (1u << inst->mode)) return 1;
    nat_log(inst, fmi2Error, "%s: %s is not allowed when the instance is %s%s",
            NAT_MODEL_IDENTIFIER, function, names[inst->mode],
            inst->mode == NAT_MODE_ERROR ? " (after a failure; reset or free it)" : "");
    return 0;
}

#define NAT_M(mode) (1u << (mode))
#define NAT_BEFORE_STEPPING (NAT_M(NAT_MODE_INSTANTIATED) | NAT_M(NAT_MODE_INITIALIZATION))
#define NAT_ALIVE (NAT_BEFORE_STEPPING | NAT_M(NAT_MODE_STEPPING))

/* Before initialisation is complete, outputs follow the parameters set so far. */
static void nat_refresh(NatInstance *inst) {
    if (inst->dirty && inst->mode != NAT_MODE_STEPPING) {
        inst->dirty = 0;
        model_configure(inst, &inst->m, 0); /* a failure is reported when init ends */
    }
}

/* The variable behind value reference vr, if it is of the given type. */
static const NatVariable *nat_variable(NatInstance *inst, const char *function,
                                       fmi2ValueReference vr, int type) {
    static const char *const types[] = {"Real", "Integer", "Boolean", "String"};
    if (vr < NAT_N_VARIABLES && NAT_VARIABLES[vr].type == type) return &NAT_VARIABLES[vr];
    nat_log(inst, fmi2Error, "%s: %s: %u is not the value reference of a %s variable",
            NAT_MODEL_IDENTIFIER, function, (unsigned)vr, types[type]);
    return NULL;
}

/* May the variable be set now? Parameters only before initialisation ends. */
static int nat_settable(NatInstance *inst, const char *function, const NatVariable *var) {
    if (var->causality == NAT_INPUT) return 1;
    if (var->causality == NAT_PARAMETER) {
        if (inst->mode == NAT_MODE_INSTANTIATED || inst->mode == NAT_MODE_INITIALIZATION)
            return 1;
        nat_log(inst, fmi2Error, "%s: %s: parameter '%s' is fixed after initialisation",
                NAT_MODEL_IDENTIFIER, function, var->name);
        return 0;
    }
    nat_log(inst, fmi2Error, "%s: %s: '%s' is computed by the FMU and cannot be set",
            NAT_MODEL_IDENTIFIER, function, var->name);
    return 0;
}

/* ---- common functions ---------------------------------------------------------------- */
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    NatInstance *inst = (NatInstance *)c;
    (void)nCategories;
    (void)categories;
    if (inst == NULL) return fmi2Error;
    inst->logging_on = loggingOn;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn) {
    NatInstance probe; /* for messages before the instance exists */
    (void)fmuResourceLocation; /* the native FMUs need no resources */
    (void)visible;
    memset(&probe, 0, sizeof probe);
    if (functions) probe.cb = *functions;
    probe.instance_name = (char *)(instanceName ? instanceName : "");
    if (fmuType != fmi2CoSimulation) {
        nat_log(&probe, fmi2Error, "%s: only co-simulation is supported",
                NAT_MODEL_IDENTIFIER);
        return NULL;
    }
    if (fmuGUID == NULL || strcmp(fmuGUID, NAT_GUID) != 0) {
        nat_log(&probe, fmi2Error, "%s: GUID %s does not match this binary's %s",
                NAT_MODEL_IDENTIFIER, fmuGUID ? fmuGUID : "(none)", NAT_GUID);
        return NULL;
    }
    NatInstance *inst = (NatInstance *)nat_alloc(&probe, sizeof(NatInstance));
    if (inst == NULL) return NULL;
    memset(inst, 0, sizeof *inst);
    inst->cb = probe.cb;
    size_t n = strlen(probe.instance_name) + 1;
    inst->instance_name = (char *)nat_alloc(inst, n);
    if (inst->instance_name == NULL) {
        nat_free(inst, inst);
        return NULL;
    }
    memcpy(inst->instance_name, probe.instance_name, n);
    inst->logging_on = loggingOn;
    inst->mode = NAT_MODE_INSTANTIATED;
    model_defaults(&inst->m);
    model_configure(inst, &inst->m, 0); /* outputs of the default parameters */
    inst->dirty = 0;
    return inst;
}

#ifdef NAT_HEAP_STATE
/* ---- heap buffers: the model lists them (model_rings), the glue frees and copies them -- */
static void model_free_rings(const NatInstance *inst, NatModel *m) {
    NatRing *rings[NAT_MAX_RINGS];
    int n = model_rings(m, rings);
    for (int i = 0; i < n; ++i) nat_ring_free(inst, rings[i]);
}

static size_t model_state_size(NatModel *m) {
    NatRing *rings[NAT_MAX_RINGS];
    int n = model_rings(m, rings);
    return nat_state_size(sizeof *m, rings, n);
}

static void model_state_write(NatModel *m, unsigned char *out) {
    NatRing *rings[NAT_MAX_RINGS];
    int n = model_rings(m, rings);
    nat_state_write(m, sizeof *m, rings, n, out);
}

static int model_state_read(const NatInstance *inst, NatModel *m, const unsigned char *in,
                            size_t size) {
    NatRing *rings[NAT_MAX_RINGS];
    int n = model_rings(m, rings);
    return nat_state_read(inst, m, sizeof *m, rings, n, in, size);
}
#endif

void fmi2FreeInstance(fmi2Component c) {
    NatInstance *inst = (NatInstance *)c;
    if (inst == NULL) return;
#ifdef NAT_HEAP_STATE
    model_free_rings(inst, &inst->m);
#endif
    nat_free(inst, inst->instance_name);
    nat_free(inst, inst);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined,
                               fmi2Real tolerance, fmi2Real startTime,
                               fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    NatInstance *inst = (NatInstance *)c;
    (void)toleranceDefined;
    (void)tolerance;
    (void)startTime;
    (void)stopTimeDefined;
    (void)stopTime;
    if (inst == NULL) return fmi2Error;
    return nat_allowed(inst, "fmi2SetupExperiment", NAT_M(NAT_MODE_INSTANTIATED)) ? fmi2OK
                                                                                   : fmi2Error;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    NatInstance *inst = (NatInstance *)c;
    if (inst == NULL) return fmi2Error;
    if (!nat_allowed(inst, "fmi2EnterInitializationMode", NAT_M(NAT_MODE_INSTANTIATED)))
        return fmi2Error;
    inst->mode = NAT_MODE_INITIALIZATION;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    NatInstance *inst = (NatInstance *)c;
    if (inst == NULL) return fmi2Error;
    if (!nat_allowed(inst, "fmi2ExitInitializationMode", NAT_M(NAT_MODE_INITIALIZATION)))
        return fmi2Error;
    inst->dirty = 0;
    if (model_configure(inst, &inst->m, 1)) { /* parameters are final now */
        inst->mode = NAT_MODE_ERROR;
        return fmi2Error;
    }
    inst->mode = NAT_MODE_STEPPING;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    NatInstance *inst = (NatInstance *)c;
    if (inst == NULL) return fmi2Error;
    inst->mode = NAT_MODE_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    NatInstance *inst = (NatInstance *)c;
    if (inst == NULL) return fmi2Error;
#ifdef NAT_HEAP_STATE
    model_free_rings(inst, &inst->m);
#endif
    model_defaults(&inst->m);
    model_configure(inst, &inst->m, 0);
    inst->dirty = 0;
    inst->mode = NAT_MODE_INSTANTIATED;
    return fmi2OK;
}

/* ---- get and set --------------------------------------------------------------------- */
#define NAT_CHECK_ARRAYS(vr, nvr, value)                                                    \
    if (inst == NULL || (nvr > 0 && (vr == NULL || value == NULL))) return fmi2Error

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[]) {
    NatInstance *inst = (NatInstance *)c;
    NAT_CHECK_ARRAYS(vr, nvr, value);
    nat_refresh(inst);
    for (size_t k = 0; k < nvr; ++k) {
        const NatVariable *var = nat_variable(inst, "fmi2GetReal", vr[k], NAT_REAL);
        if (var == NULL) return fmi2Error;
        value[k] = inst->m.v.r[var->slot];
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[]) {
    NatInstance *inst = (NatInstance *)c;
    NAT_CHECK_ARRAYS(vr, nvr, value);
    nat_refresh(inst);
    for (size_t k = 0; k < nvr; ++k) {
        const NatVariable *var = nat_variable(inst, "fmi2GetInteger", vr[k], NAT_INTEGER);
        if (var == NULL) return fmi2Error;
        value[k] = inst->m.v.i[var->slot];
    }
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[]) {
    NatInstance *inst = (NatInstance *)c;
    NAT_CHECK_ARRAYS(vr, nvr, value);
    nat_refresh(inst);
    for (size_t k = 0; k < nvr; ++k) {
        const NatVariable *var = nat_variable(inst, "fmi2GetBoolean", vr[k], NAT_BOOLEAN);
        if (var == NULL) return fmi2Error;
        value[k] = inst->m.v.b[var->slot];
    }
    return fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[]) {
    NatInstance *inst = (NatInstance *)c;
    NAT_CHECK_ARRAYS(vr, nvr, value);
    nat_refresh(inst);
    for (size_t k = 0; k < nvr; ++k) {
        const NatVariable *var = nat_variable(inst, "fmi2GetString", vr[k], NAT_STRING);
        if (var == NULL) return fmi2Error;
        value[k] = inst->m.v.s[var->slot]; /* valid until this variable is set again */
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[]) {
    NatInstance *inst = (NatInstance *)c;
    int inputs = 0;
    NAT_CHECK_ARRAYS(vr, nvr, value);
    if (!nat_allowed(inst, "fmi2SetReal", NAT_ALIVE)) return fmi2Error;
    for (size_t k = 0; k < nvr; ++k) {
        const NatVariable *var = nat_variable(inst, "fmi2SetReal", vr[k], NAT_REAL);
        if (var == NULL || !nat_settable(inst, "fmi2SetReal", var)) return fmi2Error;
        inst->m.v.r[var->slot] = value[k];
        if (var->causality == NAT_INPUT) inputs = 1;
        else inst->dirty = 1;
    }
    if (inputs) model_inputs_set(&inst->m);
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[]) {
    NatInstance *inst = (NatInstance *)c;
    int inputs = 0;
    NAT_CHECK_ARRAYS(vr, nvr, value);
    if (!nat_allowed(inst, "fmi2SetInteger", NAT_ALIVE)) return fmi2Error;
    for (size_t k = 0; k < nvr; ++k) {
        const NatVariable *var = nat_variable(inst, "fmi2SetInteger", vr[k], NAT_INTEGER);
        if (var == NULL || !nat_settable(inst, "fmi2SetInteger", var)) return fmi2Error;
        inst->m.v.i[var->slot] = value[k];
        if (var->causality == NAT_INPUT) inputs = 1;
        else inst->dirty = 1;
    }
    if (inputs) model_inputs_set(&inst->m);
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[]) {
    NatInstance *inst = (NatInstance *)c;
    int inputs = 0;
    NAT_CHECK_ARRAYS(vr, nvr, value);
    if (!nat_allowed(inst, "fmi2SetBoolean", NAT_ALIVE)) return fmi2Error;
    for (size_t k = 0; k < nvr; ++k) {
        const NatVariable *var = nat_variable(inst, "fmi2SetBoolean", vr[k], NAT_BOOLEAN);
        if (var == NULL || !nat_settable(inst, "fmi2SetBoolean", var)) return fmi2Error;
        inst->m.v.b[var->slot] = value[k] ? fmi2True : fmi2False;
        if (var->causality == NAT_INPUT) inputs = 1;
        else inst->dirty = 1;
    }
    if (inputs) model_inputs_set(&inst->m);
    return fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[]) {
    NatInstance *inst = (NatInstance *)c;
    NAT_CHECK_ARRAYS(vr, nvr, value);
    if (!nat_allowed(inst, "fmi2SetString", NAT_ALIVE)) return fmi2Error;
    for (size_t k = 0; k < nvr; ++k) {
        const NatVariable *var = nat_variable(inst, "fmi2SetString", vr[k], NAT_STRING);
        if (var == NULL || !nat_settable(inst, "fmi2SetString", var)) return fmi2Error;
        const char *text = value[k] ? value[k] : "";
        size_t n = strlen(text);
        if (n >= NAT_STRLEN) {
            nat_log(inst, fmi2Error, "%s: parameter '%s' is longer than %d bytes",
                    NAT_MODEL_IDENTIFIER, var->name, NAT_STRLEN - 1);
            return fmi2Error;
        }
        memcpy(inst->m.v.s[var->slot], text, n + 1);
        inst->dirty = 1;
    }
    return fmi2OK;
}

#ifdef NAT_HEAP_STATE
/* ---- FMU state: the model's bytes (plain data and window buffers) ------------------ */
typedef struct {
    size_t size;
    unsigned char bytes[]; /* model_state_write's */
} NatBlob;

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state) {
    NatInstance *inst = (NatInstance *)c;
    if (inst == NULL || state == NULL) return fmi2Error;
    size_t size = model_state_size(&inst->m);
    NatBlob *blob = (NatBlob *)*state;
    if (blob != NULL && blob->size != size) { /* a reused state of another size */
        nat_free(inst, blob);
        blob = NULL;
    }
    if (blob == NULL) blob = (NatBlob *)nat_alloc(inst, sizeof(NatBlob) + size);
    *state = blob;
    if (blob == NULL) return fmi2Error;
    blob->size = size;
    model_state_write(&inst->m, blob->bytes);
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state) {
    NatInstance *inst = (NatInstance *)c;
    const NatBlob *blob = (const NatBlob *)state;
    if (inst == NULL || state == NULL) return fmi2Error;
    if (!nat_allowed(inst, "fmi2SetFMUstate", NAT_ALIVE | NAT_M(NAT_MODE_TERMINATED)))
        return fmi2Error;
    if (model_state_read(inst, &inst->m, blob->bytes, blob->size)) {
        nat_log(inst, fmi2Error, "%s: fmi2SetFMUstate: the state cannot be restored",
                NAT_MODEL_IDENTIFIER);
        return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state) {
    NatInstance *inst = (NatInstance *)c;
    if (inst == NULL || state == NULL) return fmi2Error;
    nat_free(inst, *state);
    *state = NULL;
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size) {
    if (c == NULL || state == NULL || size == NULL) return fmi2Error;
    *size = sizeof(NatSerialHeader) + ((const NatBlob *)state)->size;
    return fmi2OK;
}

static void nat_serial_header(NatSerialHeader *h, size_t size) {
    memset(h, 0, sizeof *h);
    memcpy(h->magic, "AFMNAT1", 8);
    snprintf(h->guid, sizeof h->guid, "%s", NAT_GUID);
    h->size = size;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte serialized[],
                                 size_t size) {
    NatInstance *inst = (NatInstance *)c;
    const NatBlob *blob = (const NatBlob *)state;
    NatSerialHeader h;
    if (inst == NULL || state == NULL || serialized == NULL) return fmi2Error;
    if (size < sizeof h + blob->size) {
        nat_log(inst, fmi2Error, "%s: fmi2SerializeFMUstate: buffer of %lu bytes is too small",
                NAT_MODEL_IDENTIFIER, (unsigned long)size);
        return fmi2Error;
    }
    nat_serial_header(&h, blob->size);
    memcpy(serialized, &h, sizeof h);
    memcpy(serialized + sizeof h, blob->bytes, blob->size);
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serialized[], size_t size,
                                   fmi2FMUstate *state) {
    NatInstance *inst = (NatInstance *)c;
    NatSerialHeader want;
    if (inst == NULL || serialized == NULL || state == NULL) return fmi2Error;
    if (size < sizeof want) {
        nat_log(inst, fmi2Error, "%s: fmi2DeSerializeFMUstate: not a state of this FMU",
                NAT_MODEL_IDENTIFIER);
        return fmi2Error;
    }
    size_t n = size - sizeof want;
    nat_serial_header(&want, n);
    if (memcmp(serialized, &want, sizeof want) != 0 || n < sizeof(NatModel)) {
        nat_log(inst, fmi2Error, "%s: fmi2DeSerializeFMUstate: not a state of this FMU",
                NAT_MODEL_IDENTIFIER);
        return fmi2Error;
    }
    if (*state != NULL) nat_free(inst, *state);
    NatBlob *blob = (NatBlob *)nat_alloc(inst, sizeof(NatBlob) + n);
    *state = blob;
    if (blob == NULL) return fmi2Error;
    blob->size = n;
    memcpy(blob->bytes, serialized + sizeof want, n);
    return fmi2OK;
}

#else
/* ---- FMU state: a copy of the model's plain-data state ------------------------------- */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state) {
    NatInstance *inst = (NatInstance *)c;
    if (inst == NULL || state == NULL) return fmi2Error;
    if (*state == NULL) *state = nat_alloc(inst, sizeof(NatModel));
    if (*state == NULL) return fmi2Error;
    memcpy(*state, &inst->m, sizeof(NatModel));
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state) {
    NatInstance *inst = (NatInstance *)c;
    if (inst == NULL || state == NULL) return fmi2Error;
    if (!nat_allowed(inst, "fmi2SetFMUstate", NAT_ALIVE | NAT_M(NAT_MODE_TERMINATED)))
        return fmi2Error;
    memcpy(&inst->m, state, sizeof(NatModel));
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state) {
    NatInstance *inst = (NatInstance *)c;
    if (inst == NULL || state == NULL) return fmi2Error;
    nat_free(inst, *state);
    *state = NULL;
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size) {
    (void)state;
    if (c == NULL || size == NULL) return fmi2Error;
    *size = sizeof(NatSerialHeader) + sizeof(NatModel);
    return fmi2OK;
}

static void nat_serial_header(NatSerialHeader *h) {
    memset(h, 0, sizeof *h);
    memcpy(h->magic, "AFMNAT1", 8);
    snprintf(h->guid, sizeof h->guid, "%s", NAT_GUID);
    h->size = sizeof(NatModel);
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte serialized[],
                                 size_t size) {
    NatInstance *inst = (NatInstance *)c;
    NatSerialHeader h;
    if (inst == NULL || state == NULL || serialized == NULL) return fmi2Error;
    if (size < sizeof h + sizeof(NatModel)) {
        nat_log(inst, fmi2Error, "%s: fmi2SerializeFMUstate: buffer of %lu bytes is too small",
                NAT_MODEL_IDENTIFIER, (unsigned long)size);
        return fmi2Error;
    }
    nat_serial_header(&h);
    memcpy(serialized, &h, sizeof h);
    memcpy(serialized + sizeof h, state, sizeof(NatModel));
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serialized[], size_t size,
                                   fmi2FMUstate *state) {
    NatInstance *inst = (NatInstance *)c;
    NatSerialHeader want;
    if (inst == NULL || serialized == NULL || state == NULL) return fmi2Error;
    nat_serial_header(&want);
    if (size != sizeof want + sizeof(NatModel) || memcmp(serialized, &want, sizeof want) != 0) {
        nat_log(inst, fmi2Error, "%s: fmi2DeSerializeFMUstate: not a state of this FMU",
                NAT_MODEL_IDENTIFIER);
        return fmi2Error;
    }
    if (*state == NULL) *state = nat_alloc(inst, sizeof(NatModel));
    if (*state == NULL) return fmi2Error;
    memcpy(*state, serialized + sizeof want, sizeof(NatModel));
    return fmi2OK;
}

#endif /* NAT_HEAP_STATE */

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown[],
                                        size_t nUnknown, const fmi2ValueReference vKnown[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[]) {
    (void)vUnknown;
    (void)nUnknown;
    (void)vKnown;
    (void)nKnown;
    (void)dvKnown;
    (void)dvUnknown;
    nat_log((NatInstance *)c, fmi2Error, "%s: directional derivatives are not provided",
            NAT_MODEL_IDENTIFIER);
    return fmi2Error;
}

/* ---- co-simulation ------------------------------------------------------------------- */
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                       size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[]) {
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    nat_log((NatInstance *)c, fmi2Error, "%s: input derivatives are not supported "
            "(canInterpolateInputs = false)", NAT_MODEL_IDENTIFIER);
    return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[],
                                        fmi2Real value[]) {
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    nat_log((NatInstance *)c, fmi2Error, "%s: output derivatives are not provided "
            "(maxOutputDerivativeOrder = 0)", NAT_MODEL_IDENTIFIER);
    return fmi2Error;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    NatInstance *inst = (NatInstance *)c;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (inst == NULL) return fmi2Error;
    if (inst->mode != NAT_MODE_STEPPING &&
        !nat_allowed(inst, "fmi2DoStep", NAT_M(NAT_MODE_STEPPING)))
        return fmi2Error;
    if (model_do_step(inst, &inst->m, currentCommunicationPoint, communicationStepSize)) {
        inst->mode = NAT_MODE_ERROR;
        return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    nat_log((NatInstance *)c, fmi2Error, "%s: fmi2DoStep is synchronous; nothing to cancel",
            NAT_MODEL_IDENTIFIER);
    return fmi2Error;
}

/* The steps are synchronous, so there is no pending status to report. */
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)c;
    (void)s;
    (void)value;
    return fmi2Discard;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    (void)c;
    (void)s;
    (void)value;
    return fmi2Discard;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    (void)c;
    (void)s;
    (void)value;
    return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    (void)c;
    (void)s;
    (void)value;
    return fmi2Discard;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    (void)c;
    (void)s;
    (void)value;
    return fmi2Discard;
}
