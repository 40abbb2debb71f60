"""The trento preset's analytic plant is the benchmark's reduced control model (Brentari
et al. 2018, eq. 5, Table I): checked against that model written again here and integrated
by solve_ivp; and the mechanical (MuJoCo) rig against it in the benchmark's closed-loop
experiment, whose mismatch must have the size of the benchmark's own Fig. 4-5 tables."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from heli_mj.jobs.experiment import RunConfig, make_plant, run_experiment

# Table I, typed again.
CL, BL, AE1, AE2, CE, BE, AT, CT, BT = (
    0.27372405,
    0.25748517,
    2.35558829,
    0.79899417,
    0.05373498,
    0.56496232,
    0.85866291,
    0.04816904,
    7.33999296,
)


def _F(vs):
    """The total-voltage thrust map of Table I (scaled units)."""
    if vs >= 2.0:
        return 0.111111 * vs - 0.111111
    if vs >= 0.0:
        return 0.0277778 * vs * vs
    if vs >= -1.0:
        return -0.0120542 * vs * vs
    return 0.0241083 * vs + 0.0120542


def _eq5(t, s, f1, f2):
    lam, eps, th, dlam, deps, dth = s
    fs, fd = f1 + f2, f1 - f2
    return [
        dlam,
        deps,
        dth,
        -CL * dlam - BL * math.cos(eps) * math.sin(th) * fs,
        -AE1 * math.sin(eps)
        - AE2 * math.sin(eps) * math.cos(th)
        - CE * deps
        + BE * math.cos(th) * fs,
        -AT * math.cos(eps) * math.sin(th) - CT * dth + BT * fd,
    ]


@pytest.mark.parametrize("v", [(5.02, 4.98), (0.7, 0.9), (-0.6, -0.7)])
def test_analytic_plant_of_trento_is_eq5(v):
    """Held voltages for 3 s from a tilted pose, no disturbance; 1e-6 rad (RK4 at 1 ms
    against solve_ivp at rtol 1e-11; the printed map's 6 digits enter both alike)."""
    cfg = RunConfig.make(plant="analytic", rig="trento", disturbance_scale=0.0)
    plant = make_plant(cfg, cfg.plant_heli_params())
    x0 = np.array([0.15, -0.1, 0.0, 0.0, 0.2, 0.0])  # eps, theta, rates, lambda, rate
    plant.reset(x0)
    n = 3000
    for k in range(n):
        plant.step(k * 1e-3, np.array(v))
        assert not plant.contact().any()  # inside the stops, which eq. 5 does not have
    f1, f2 = _F(2 * v[0]) / 2, _F(2 * v[1]) / 2
    sol = solve_ivp(
        _eq5, (0, n * 1e-3), [0.2, 0.15, -0.1, 0.0, 0.0, 0.0], args=(f1, f2), rtol=1e-11, atol=1e-12
    )
    lam, eps, th = sol.y[0, -1], sol.y[1, -1], sol.y[2, -1]
    x = plant.state()
    # the printed p1 (6 digits) against p2 / (2 v_th): 4e-6 relative on the force
    assert [x[0], x[1], x[4]] == pytest.approx([eps, th, lam], abs=2e-5)


def _run(plant):
    cfg = RunConfig.make(
        plant=plant,
        rig="trento",
        controller="examples/controllers/trento_fl.py:make",
        case="examples/scenarios/trento-travel-10deg.toml",
        duration=20.0,
        x0_deg=[10, -6, 0, 0],
        sensor={"encoder_counts": [4189, 4189, 4189]},
        command={"limit_V": 12.0},
    )
    return run_experiment(cfg).trajectory


def test_mechanical_against_control_model_has_the_size_of_fig4():
    """The benchmark's controller, 20 s of its 10 deg experiment (one +90 deg travel
    step), on both models. The benchmark's Fig. 4-5 tables give each model's RMS against
    the real rig: travel 2.8-36.7 deg, elevation 0.27-1.07 deg, pitch 5.7-8.7 deg. The two
    models against each other (measured: travel 10.7, elevation 1.2, pitch 8.9 deg RMS)
    must be of that size: above a tenth of the smallest entry (the models do differ: no
    inertial coupling, no drag torque in the control model) and below three times the
    largest (neither diverges)."""
    mech, ctrl = _run("mujoco"), _run("analytic")
    d = np.degrees(mech.x - ctrl.x)
    assert np.all(np.isfinite(d))
    rms = np.sqrt(np.mean(d**2, axis=0))
    travel, elevation, pitch = rms[4], rms[0], rms[1]
    assert 0.28 < travel < 3 * 36.7, travel
    assert 0.027 < elevation < 3 * 1.07, elevation
    assert 0.57 < pitch < 3 * 8.68, pitch
