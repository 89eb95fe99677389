/* Test FMU CosimStop (FMI 2.0 Co-Simulation, plain C): asks the master to end the simulation.
 *
 * Output  y [1]   (vr 0): the number of completed steps.
 * Output  t [s]   (vr 1): the FMU's time (fmi2LastSuccessfulTime).
 * Parameter t_end [s] (vr 2, fixed, start 0.005): a step that would end after t_end (beyond a
 * relative 1e-9 of the step) is refused with fmi2Discard, and fmi2GetBooleanStatus(fmi2Terminated)
 * then answers fmi2True -- the way an FMU requests the end of the simulation (FMI 2.0, 4.2.3).
 * Parameter request_end (Boolean, vr 3, fixed, start true): with false the step is refused with
 * fmi2Discard but no termination is requested (a plain failure of the step).
 * Parameter warn_until [s] (vr 4, fixed, start -1): while the FMU's time is before warn_until, every
 * fmi2GetReal and fmi2DoStep does its work and returns fmi2Warning (a master counts and goes on).
 * Input  u [1]    (vr 5, start 0): not used by the model; after a step returned fmi2Discard, setting
 * it (or any variable) returns fmi2Error, as the FMI 2.0 state machine allows no fmi2SetXxx then.
 * Parameter reach_end (Boolean, vr 6, fixed, start false): with true the FMU computes up to t_end
 * instead of refusing the step: the step that reaches t_end returns fmi2Discard with the termination
 * request and fmi2LastSuccessfulTime = t_end -- its end if t_end is the step's end (the step counts
 * in y, like the Modelica Reference FMU Stair, which ends with its last step), a time inside it
 * otherwise (a partial step, not counted).
 * Parameter fail_reset (Boolean, vr 7, fixed, start false): with true fmi2Reset returns fmi2Error.
 * Its fmi2Reset sets the time, the step count and the termination back but leaves the parameters and
 * the input as they were set (FMI 2.0 asks for their start values): an FMU with an incomplete reset. */
#include <stdlib.h>
#include <string.h>
#include "fmi2Functions.h"

typedef struct {
    fmi2Real time, t_end, steps, warn_until, u;
    fmi2Boolean terminated, request_end, discarded, reach_end, fail_reset;
    const fmi2CallbackFunctions *callbacks;
} Model;

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }
fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cats[]) { return fmi2OK; }

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String location,
                              const fmi2CallbackFunctions *callbacks, fmi2Boolean visible, fmi2Boolean logging) {
    if (type != fmi2CoSimulation) return NULL;
    Model *m = (Model *)calloc(1, sizeof(Model));
    if (!m) return NULL;
    m->t_end = 0.005;
    m->warn_until = -1.0;
    m->request_end = fmi2True;
    m->callbacks = callbacks;
    return m;
}
void fmi2FreeInstance(fmi2Component c) { free(c); }
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tol_defined, fmi2Real tol, fmi2Real start,
                               fmi2Boolean stop_defined, fmi2Real stop) {
    ((Model *)c)->time = start;
    return fmi2OK;
}
fmi2Status fmi2EnterInitializationMode(fmi2Component c) { return fmi2OK; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) { return fmi2OK; }
fmi2Status fmi2Terminate(fmi2Component c) { return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) {
    Model *m = (Model *)c;
    if (m->fail_reset) return fmi2Error;
    m->time = m->steps = 0;
    m->terminated = m->discarded = 0;
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real value[]) {
    Model *m = (Model *)c;
    for (size_t k = 0; k < n; k++) {
        if (vr[k] == 0) value[k] = m->steps;
        else if (vr[k] == 1) value[k] = m->time;
        else if (vr[k] == 2) value[k] = m->t_end;
        else if (vr[k] == 4) value[k] = m->warn_until;
        else if (vr[k] == 5) value[k] = m->u;
        else return fmi2Error;
    }
    return m->time < m->warn_until ? fmi2Warning : fmi2OK;
}
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real value[]) {
    Model *m = (Model *)c;
    if (m->terminated || m->discarded) return fmi2Error;
    for (size_t k = 0; k < n; k++) {
        if (vr[k] == 2) m->t_end = value[k];
        else if (vr[k] == 4) m->warn_until = value[k];
        else if (vr[k] == 5) m->u = value[k];
        else return fmi2Error;
    }
    return fmi2OK;
}
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]) { return n ? fmi2Error : fmi2OK; }
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]) {
    for (size_t k = 0; k < n; k++) {
        if (vr[k] == 3) v[k] = ((Model *)c)->request_end;
        else if (vr[k] == 6) v[k] = ((Model *)c)->reach_end;
        else if (vr[k] == 7) v[k] = ((Model *)c)->fail_reset;
        else return fmi2Error;
    }
    return fmi2OK;
}
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]) { return n ? fmi2Error : fmi2OK; }
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]) { return n ? fmi2Error : fmi2OK; }
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]) {
    Model *m = (Model *)c;
    if (m->terminated || m->discarded) return fmi2Error;
    for (size_t k = 0; k < n; k++) {
        if (vr[k] == 3) m->request_end = v[k];
        else if (vr[k] == 6) m->reach_end = v[k];
        else if (vr[k] == 7) m->fail_reset = v[k];
        else return fmi2Error;
    }
    return fmi2OK;
}
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]) { return n ? fmi2Error : fmi2OK; }

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) { return fmi2Error; }
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) { return fmi2Error; }
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) { return fmi2Error; }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *size) { return fmi2Error; }
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t size) { return fmi2Error; }
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t size, fmi2FMUstate *s) { return fmi2Error; }
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference z[], size_t nz, const fmi2Real dv[], fmi2Real dz[]) {
    return fmi2Error;
}
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer order[], const fmi2Real value[]) { return fmi2Error; }
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer order[], fmi2Real value[]) { return fmi2Error; }

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean no_prior) {
    Model *m = (Model *)c;
    if (m->terminated || m->discarded) return fmi2Error;
    int reaches_end = t + h > m->t_end - 1e-9 * h;  /* the step ends at t_end or after it */
    if (m->reach_end && reaches_end) {
        int whole = t + h <= m->t_end + 1e-9 * h;
        m->time = whole ? t + h : m->t_end;
        m->steps += whole;
        m->terminated = fmi2True;
        return fmi2Discard;
    }
    if (t + h > m->t_end + 1e-9 * h) {
        if (m->request_end) m->terminated = fmi2True;
        else m->discarded = fmi2True;
        return fmi2Discard;
    }
    m->time = t + h;
    m->steps += 1;
    return t < m->warn_until ? fmi2Warning : fmi2OK;
}
fmi2Status fmi2CancelStep(fmi2Component c) { return fmi2Error; }
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) { return fmi2Discard; }
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    if (s != fmi2LastSuccessfulTime) return fmi2Discard;
    *value = ((Model *)c)->time;
    return fmi2OK;
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) { return fmi2Discard; }
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    if (s != fmi2Terminated) return fmi2Discard;
    *value = ((Model *)c)->terminated;
    return fmi2OK;
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) { return fmi2Discard; }
