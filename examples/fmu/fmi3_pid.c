/* pid_law.h as an FMI 3.0 co-simulation FMU (built by build.py with the headers fmpy ships). */
#include <stdlib.h>
#include <string.h>
#include "fmi3Functions.h"
#include "pid_fmu.h"

const char *fmi3GetVersion(void) { return fmi3Version; }
fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean on, size_t n, const fmi3String cat[]) {
    (void)c; (void)on; (void)n; (void)cat; return fmi3OK;
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String name, fmi3String token, fmi3String res,
                                         fmi3Boolean visible, fmi3Boolean logging,
                                         fmi3Boolean eventMode, fmi3Boolean earlyReturn,
                                         const fmi3ValueReference req[], size_t nReq,
                                         fmi3InstanceEnvironment env,
                                         fmi3LogMessageCallback log,
                                         fmi3IntermediateUpdateCallback update) {
    (void)name; (void)res; (void)visible; (void)logging; (void)eventMode; (void)earlyReturn;
    (void)req; (void)nReq; (void)env; (void)log; (void)update;
    if (strcmp(token, PID_GUID) != 0) return NULL;
    instance *c = calloc(1, sizeof(instance));
    if (c) set_defaults(c);
    return c;
}

void fmi3FreeInstance(fmi3Instance c) { free(c); }
fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean tolDef, fmi3Float64 tol,
                                       fmi3Float64 t0, fmi3Boolean stopDef, fmi3Float64 stop) {
    (void)c; (void)tolDef; (void)tol; (void)t0; (void)stopDef; (void)stop; return fmi3OK;
}
fmi3Status fmi3ExitInitializationMode(fmi3Instance c) {
    instance *s = c; load_gains(s); s->law.z = 0.0; return fmi3OK;
}
fmi3Status fmi3Terminate(fmi3Instance c) { (void)c; return fmi3OK; }
fmi3Status fmi3Reset(fmi3Instance c) { set_defaults(c); return fmi3OK; }

fmi3Status fmi3GetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
                          fmi3Float64 v[], size_t nv) {
    instance *s = c;
    if (nv != n) return fmi3Error;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] >= N_VR) return fmi3Error;
        v[i] = s->v[vr[i]];
    }
    return fmi3OK;
}

fmi3Status fmi3SetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
                          const fmi3Float64 v[], size_t nv) {
    instance *s = c;
    if (nv != n) return fmi3Error;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] >= N_VR) return fmi3Error;
        s->v[vr[i]] = v[i];
    }
    return fmi3OK;
}

fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 t, fmi3Float64 h, fmi3Boolean noSetPrior,
                      fmi3Boolean *eventNeeded, fmi3Boolean *terminate, fmi3Boolean *early,
                      fmi3Float64 *lastTime) {
    instance *s = c;
    (void)noSetPrior;
    *eventNeeded = fmi3False; *terminate = fmi3False; *early = fmi3False;
    *lastTime = t + h;
    if (t >= s->v[VR_FAIL_AT]) return fmi3Error;
    pid_law_step(&s->law, h, &s->v[0], &s->v[4], &s->v[VR_U_FRONT]);
    return fmi3OK;
}
