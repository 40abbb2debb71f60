/* What the FMI 2.0 and 3.0 wrappers of pid_law.h share: the instance and its variables.
 * Value references: 0-7 inputs (y and r, build.py's INPUTS), 10-11 outputs, 20-25 the
 * gains, 26 fail_at (doStep returns an error from that time on, for the tests). */
#ifndef HELI_MJ_PID_FMU_H
#define HELI_MJ_PID_FMU_H
#include <string.h>
#include "pid_law.h"

#define N_VR 27
#define VR_U_FRONT 10
#define VR_FAIL_AT 26

typedef struct {
    pid_law law;
    double v[N_VR]; /* value references 0-7 inputs, 10-11 outputs, 20-25 gains, 26 fail_at */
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

#endif
