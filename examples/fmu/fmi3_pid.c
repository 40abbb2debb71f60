/* pid_law.h as an FMI 3.0 co-simulation FMU (built by build.py with the headers fmpy ships). */
#include <stdlib.h>
#include <string.h>
#include "fmi3Functions.h"
#include "pid_law.h"

#define N_VR 27
#define VR_U_FRONT 10
#define VR_FAIL_AT 26

typedef struct {
    pid_law law;
    double v[N_VR];
} instance;

static void load_gains(instance *c) {
    c->law.K_eps = c->v[20]; c->law.K_p = c->v[21]; c->law.K_deps = c->v[22];
    c->law.K_dp = c->v[23]; c->law.K_i = c->v[24]; c->law.u_trim = c->v[25];
}

static void set_defaults(instance *c) {
    memset(c->v, 0, sizeof c->v);
    pid_law_defaults(&c->law);
    c->v[20] = c->law.K_eps; c->v[21] = c->law.K_p; c->v[22] = c->law.K_deps;
    c->v[23] = c->law.K_dp; c->v[24] = c->law.K_i; c->v[25] = c->law.u_trim;
    c->v[VR_FAIL_AT] = 1e300;
}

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
