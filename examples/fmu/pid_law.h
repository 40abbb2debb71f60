/* The controller law of heli-mj's example FMU and lockstep clients: a PD on elevation
 * and pitch with an integrator of the elevation error (examples/fmu/README.md).
 *
 *   e = y - r  (elevation, pitch, and their rates; rad, rad/s)
 *   common = u_trim - K_eps e_eps - K_deps e_eps' - K_i z
 *   diff   = -K_p e_p - K_dp e_p'
 *   u_front = common + diff, u_back = common - diff      (V)
 *   z <- z + Ts e_eps                                    (after the output)
 *
 * examples/fmu/pid.py is the same law in Python; the tests hold the three to 1e-12. */
#ifndef HELI_MJ_PID_LAW_H
#define HELI_MJ_PID_LAW_H

typedef struct {
    double K_eps, K_p, K_deps, K_dp, K_i, u_trim; /* V/rad, V/rad, V s/rad, V s/rad, V/(rad s), V */
    double z;                                      /* integral of the elevation error, rad s */
} pid_law;

static void pid_law_defaults(pid_law *c) {
    c->K_eps = 40.0; c->K_p = 10.0; c->K_deps = 15.0; c->K_dp = 2.0; c->K_i = 20.0;
    c->u_trim = 0.0; c->z = 0.0;
}

/* y, r: [eps, p, eps', p'] (the first four of heli-mj's six); u: [front, back] */
static void pid_law_step(pid_law *c, double Ts, const double y[4], const double r[4],
                         double u[2]) {
    double e_eps = y[0] - r[0], e_p = y[1] - r[1];
    double e_deps = y[2] - r[2], e_dp = y[3] - r[3];
    double common = c->u_trim - c->K_eps * e_eps - c->K_deps * e_deps - c->K_i * c->z;
    double diff = -c->K_p * e_p - c->K_dp * e_dp;
    u[0] = common + diff;
    u[1] = common - diff;
    c->z = c->z + Ts * e_eps;
}

#endif
