/*
 * A minimal controller FMU (FMI 2.0 co-simulation) for the imhydraulics
 * controller contract v2 (docs/interfaces.md, "Controller FMUs").
 *
 * Copy this folder, change the control law in control(), the GUID here and in
 * modelDescription.xml (they must match), build and check it (README.md).
 *
 * Control law: proportional powered extension / retraction.  The meter-in and
 * meter-out valves of the commanded direction open in proportion to v_cmd:
 *
 *     u = clamp(v_cmd / v_full, -1, 1)
 *     i = I_OPEN + (I_FULL - I_OPEN) |u|     (0 when u = 0)
 *     u > 0: K_sa and K_bt at i, mode 1 (PE);  u < 0: K_sb and K_at at i, mode 2 (PR)
 *     p_s_cmd = p_supply, p_r_cmd = p_return, fault = 0
 *
 * I_OPEN / I_FULL are the end of the dead band and the saturation of the
 * valve map of the backhoe crowd (models/machines/backhoe_crowd.toml,
 * [valve.map]): this controller has no `machine` parameter (the contract
 * parameters sample_time and machine are optional), it is made for one machine.
 *
 * Sampling: the outputs are computed when the communication point t reaches
 * the next sample instant k * sample_time, and held in between.
 * A bad measurement (NaN/inf) gives the safe output - all currents 0, p_s_cmd
 * standby, p_r_cmd = p_return, mode 0, fault = 1 - and a logged warning; the
 * step still returns fmi2OK (the contract: never an error status for a bad
 * measurement).
 *
 * Build-time options (C preprocessor; the test variants of tests/cfmu):
 *   CTRL_NO_SAMPLE_TIME  no sample_time parameter: fixed period CTRL_SAMPLE_TIME
 *   CTRL_NO_V2           an old interface: no p_r_cmd and no fault
 *   CTRL_PS_BAR          p_s_cmd in bar (a unit error the contract check refuses)
 *   CTRL_CRASH_AT=T      a NULL write inside fmi2DoStep at t >= T (a crashing FMU)
 *   CTRL_HANG_AT=T       an endless loop inside fmi2DoStep at t >= T (a hanging FMU)
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#ifndef CTRL_GUID
#define CTRL_GUID "{6d0b7e52-1c4f-4e0a-9f51-3a2c8e7d9b10}"
#endif
#ifndef CTRL_SAMPLE_TIME
#define CTRL_SAMPLE_TIME 0.01
#endif

#define I_OPEN 0.25      /* A: end of the valve map's dead band */
#define I_FULL 1.6       /* A: saturation current of the valve map */
#define P_STANDBY 3.0e6  /* Pa: pump standby request of the safe output */

/* value references (modelDescription.xml) */
enum {
    VR_V_CMD = 0, VR_P_A, VR_P_B, VR_P_S, VR_P_R, VR_X, VR_V,       /* Real inputs */
    VR_I_SA, VR_I_SB, VR_I_AT, VR_I_BT, VR_P_S_CMD, VR_P_R_CMD,     /* Real outputs */
    VR_SAMPLE_TIME, VR_V_FULL, VR_P_SUPPLY, VR_P_RETURN,            /* Real parameters */
    N_REAL
};
enum { VR_MODE = 0, VR_FAULT = 1, N_INTEGER };                      /* Integer outputs */

static const char *REAL_NAMES[N_REAL] = {
    "v_cmd", "p_a", "p_b", "p_s", "p_r", "x", "v",
    "i_sa", "i_sb", "i_at", "i_bt", "p_s_cmd", "p_r_cmd",
    "sample_time", "v_full", "p_supply", "p_return"
};

typedef struct {
    fmi2CallbackFunctions cb;
    char *name;
    fmi2Boolean logging;
    fmi2Real r[N_REAL];
    fmi2Integer mode, fault;
    long last_sample;     /* index k of the last sample taken (-1: none yet) */
    int initialized;
} Controller;

/* ------------------------------------------------------------------ helpers */
static void log_msg(Controller *c, fmi2Status status, const char *category, const char *msg) {
    if (c && c->cb.logger)
        c->cb.logger(c->cb.componentEnvironment, c->name, status, category, "%s", msg);
}

static int real_declared(fmi2ValueReference vr) {
    if (vr >= N_REAL) return 0;
#ifdef CTRL_NO_V2
    if (vr == VR_P_R_CMD) return 0;
#endif
#ifdef CTRL_NO_SAMPLE_TIME
    if (vr == VR_SAMPLE_TIME) return 0;
#endif
    return 1;
}

static int integer_declared(fmi2ValueReference vr) {
#ifdef CTRL_NO_V2
    if (vr == VR_FAULT) return 0;
#endif
    return vr < N_INTEGER;
}

static double sample_time(const Controller *c) {
#ifdef CTRL_NO_SAMPLE_TIME
    (void)c;
    return CTRL_SAMPLE_TIME;
#else
    return c->r[VR_SAMPLE_TIME];
#endif
}

static double supply_request(double p_pa) {
#ifdef CTRL_PS_BAR
    return p_pa / 1.0e5;  /* the unit error of the "bar" variant */
#else
    return p_pa;
#endif
}

static void defaults(Controller *c) {
    int k;
    for (k = 0; k < N_REAL; k++) c->r[k] = 0.0;
    c->r[VR_SAMPLE_TIME] = CTRL_SAMPLE_TIME;
    c->r[VR_V_FULL] = 0.5;
    c->r[VR_P_SUPPLY] = 10.0e6;
    c->r[VR_P_RETURN] = 0.7e6;
    c->r[VR_P_S_CMD] = supply_request(P_STANDBY);
    c->r[VR_P_R_CMD] = c->r[VR_P_RETURN];
    c->mode = 0;
    c->fault = 0;
    c->last_sample = -1;
    c->initialized = 0;
}

static void safe_output(Controller *c) {
    c->r[VR_I_SA] = c->r[VR_I_SB] = c->r[VR_I_AT] = c->r[VR_I_BT] = 0.0;
    c->r[VR_P_S_CMD] = supply_request(P_STANDBY);
    c->r[VR_P_R_CMD] = c->r[VR_P_RETURN];
    c->mode = 0;
    c->fault = 1;
}

/* ------------------------------------------------------------ control law */
static void control(Controller *c, double t) {
    int k;
    double u, i;
    for (k = VR_V_CMD; k <= VR_V; k++) {
        if (!isfinite(c->r[k])) {
            char msg[160];
            snprintf(msg, sizeof msg, "input %s = %g at t = %g s: safe output (currents 0, fault = 1)",
                     REAL_NAMES[k], c->r[k], t);
            log_msg(c, fmi2Warning, "logStatusWarning", msg);
            safe_output(c);
            return;
        }
    }
    u = c->r[VR_V_CMD] / c->r[VR_V_FULL];
    if (u > 1.0) u = 1.0;
    if (u < -1.0) u = -1.0;
    i = (u != 0.0) ? I_OPEN + (I_FULL - I_OPEN) * fabs(u) : 0.0;
    c->r[VR_I_SA] = u > 0.0 ? i : 0.0;
    c->r[VR_I_BT] = u > 0.0 ? i : 0.0;
    c->r[VR_I_SB] = u < 0.0 ? i : 0.0;
    c->r[VR_I_AT] = u < 0.0 ? i : 0.0;
    c->r[VR_P_S_CMD] = supply_request(c->r[VR_P_SUPPLY]);
    c->r[VR_P_R_CMD] = c->r[VR_P_RETURN];
    c->mode = u < 0.0 ? 2 : 1;
    c->fault = 0;
}

/* ------------------------------------------------------------------ FMI 2.0 */
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    (void)nCategories; (void)categories;
    ((Controller *)c)->logging = loggingOn;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    Controller *c;
    (void)fmuResourceLocation; (void)visible;
    if (!functions || !functions->logger) return NULL;
    if (fmuType != fmi2CoSimulation) {
        functions->logger(functions->componentEnvironment, instanceName, fmi2Error, "logStatusError",
                          "this FMU supports co-simulation only");
        return NULL;
    }
    if (!fmuGUID || strcmp(fmuGUID, CTRL_GUID) != 0) {
        functions->logger(functions->componentEnvironment, instanceName, fmi2Error, "logStatusError",
                          "GUID %s does not match the binary's %s", fmuGUID ? fmuGUID : "(null)", CTRL_GUID);
        return NULL;
    }
    c = (Controller *)calloc(1, sizeof(Controller));
    if (!c) return NULL;
    c->cb = *functions;
    if (!instanceName) instanceName = "controller";
    c->name = (char *)malloc(strlen(instanceName) + 1);
    if (!c->name) { free(c); return NULL; }
    strcpy(c->name, instanceName);
    c->logging = loggingOn;
    defaults(c);
    return c;
}

void fmi2FreeInstance(fmi2Component c) {
    Controller *ctl = (Controller *)c;
    if (!ctl) return;
    free(ctl->name);
    free(ctl);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    (void)c; (void)toleranceDefined; (void)tolerance; (void)startTime; (void)stopTimeDefined; (void)stopTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Controller *ctl = (Controller *)c;
    char msg[160];
    if (!(sample_time(ctl) > 0.0) || !isfinite(sample_time(ctl))) {
        snprintf(msg, sizeof msg, "parameter sample_time = %g must be > 0", sample_time(ctl));
        log_msg(ctl, fmi2Error, "logParameterError", msg);
        return fmi2Error;
    }
    if (!(ctl->r[VR_V_FULL] > 0.0) || !isfinite(ctl->r[VR_V_FULL])) {
        snprintf(msg, sizeof msg, "parameter v_full = %g must be > 0", ctl->r[VR_V_FULL]);
        log_msg(ctl, fmi2Error, "logParameterError", msg);
        return fmi2Error;
    }
    ctl->r[VR_P_R_CMD] = ctl->r[VR_P_RETURN];  /* initial outputs: valves closed, standby */
    ctl->initialized = 1;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }

fmi2Status fmi2Reset(fmi2Component c) { defaults((Controller *)c); return fmi2OK; }

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    Controller *ctl = (Controller *)c;
    size_t k;
    for (k = 0; k < nvr; k++) {
        if (!real_declared(vr[k])) {
            log_msg(ctl, fmi2Error, "logStatusError", "fmi2GetReal: unknown value reference");
            return fmi2Error;
        }
        value[k] = ctl->r[vr[k]];
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    Controller *ctl = (Controller *)c;
    size_t k;
    for (k = 0; k < nvr; k++) {
        int input = vr[k] <= VR_V, parameter = vr[k] >= VR_SAMPLE_TIME;
        if (!real_declared(vr[k]) || !(input || parameter)) {
            log_msg(ctl, fmi2Error, "logStatusError", "fmi2SetReal: not an input or parameter");
            return fmi2Error;
        }
        if (parameter && ctl->initialized) {
            log_msg(ctl, fmi2Error, "logStatusError", "fmi2SetReal: fixed parameters are set before initialization");
            return fmi2Error;
        }
        ctl->r[vr[k]] = value[k];
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    Controller *ctl = (Controller *)c;
    size_t k;
    for (k = 0; k < nvr; k++) {
        if (!integer_declared(vr[k])) {
            log_msg(ctl, fmi2Error, "logStatusError", "fmi2GetInteger: unknown value reference");
            return fmi2Error;
        }
        value[k] = vr[k] == VR_MODE ? ctl->mode : ctl->fault;
    }
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    (void)vr; (void)value;
    if (nvr == 0) return fmi2OK;
    log_msg((Controller *)c, fmi2Error, "logStatusError", "fmi2SetInteger: the Integer variables are outputs");
    return fmi2Error;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    (void)c; (void)vr; (void)value;
    return nvr == 0 ? fmi2OK : fmi2Error;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    (void)c; (void)vr; (void)value;
    return nvr == 0 ? fmi2OK : fmi2Error;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    (void)c; (void)vr; (void)value;
    return nvr == 0 ? fmi2OK : fmi2Error;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    (void)c; (void)vr; (void)value;
    return nvr == 0 ? fmi2OK : fmi2Error;
}

/* FMU state and derivatives: not supported (canGetAndSetFMUstate="false") */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)c; (void)s; return fmi2Error; }
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) { (void)c; (void)s; return fmi2Error; }
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)c; (void)s; return fmi2Error; }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n) {
    (void)c; (void)s; (void)n; return fmi2Error;
}
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n) {
    (void)c; (void)s; (void)b; (void)n; return fmi2Error;
}
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s) {
    (void)c; (void)b; (void)n; (void)s; return fmi2Error;
}
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference z[], size_t nz, const fmi2Real dz[],
                                        fmi2Real du[]) {
    (void)c; (void)u; (void)nu; (void)z; (void)nz; (void)dz; (void)du; return fmi2Error;
}
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void)c; (void)vr; (void)nvr; (void)order; (void)value; return fmi2Error;
}
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    (void)c; (void)vr; (void)nvr; (void)order; (void)value; return fmi2Error;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    Controller *ctl = (Controller *)c;
    long k;
    (void)h; (void)noSetFMUStatePriorToCurrentPoint;
    if (!ctl->initialized) {
        log_msg(ctl, fmi2Error, "logStatusError", "fmi2DoStep before fmi2ExitInitializationMode");
        return fmi2Error;
    }
#ifdef CTRL_CRASH_AT
    if (t >= (CTRL_CRASH_AT)) {
        static int *volatile nowhere = NULL;
        *nowhere = 1;  /* the crash of the "segfault" variant */
    }
#endif
#ifdef CTRL_HANG_AT
    if (t >= (CTRL_HANG_AT)) {
        volatile unsigned long spin = 0;
        for (;;) spin++;  /* the endless loop of the "hang" variant */
    }
#endif
    k = (long)floor(t / sample_time(ctl) + 1.0e-6);
    if (k > ctl->last_sample) {
        ctl->last_sample = k;
        control(ctl, t);
    }
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c) { (void)c; return fmi2Error; }

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)c; (void)s; (void)value; return fmi2Discard;
}
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    (void)c; (void)s; (void)value; return fmi2Discard;
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    (void)c; (void)s; (void)value; return fmi2Discard;
}
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    (void)c;
    if (s == fmi2Terminated) { *value = fmi2False; return fmi2OK; }
    return fmi2Discard;
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    (void)c; (void)s; (void)value; return fmi2Discard;
}
