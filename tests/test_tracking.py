"""The tracking task: reference profiles, the travel model, and the designs following a step.

Independent truths: a profile's samples against its piecewise-linear formula written
here; the travel equation against solve_ivp and against MuJoCo's own accelerations of
the rig at two poses; the travel inertia against MuJoCo's mass matrix. Plumbing: a zero
reference changes nothing, bit for bit.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from heli_mj.jobs.experiment import RunConfig, run_experiment
from heli_mj.plants.analytic import NOMINAL_TRAVEL, AnalyticPlant, accelerations, pack_params
from heli_mj.plants.rig import build_model
from heli_mj.scenario import RunScenario
from heli_mj.tasks.reference import Reference, builtin_profile, reference_at
from heli_mj_controllers.faults import builtin_scenario
from heli_mj_controllers.params import NOMINAL

PF = pack_params(NOMINAL, NOMINAL_TRAVEL, 1e-3, 1, 0.0)


def _formula(knots_deg, t):
    """Piecewise-linear interpolation written out: value and slope (deg, deg/s)."""
    if t < knots_deg[0][0]:
        return knots_deg[0][1], 0.0
    for (t0, v0), (t1, v1) in zip(knots_deg, knots_deg[1:], strict=False):
        if t0 <= t < t1:
            return v0 + (v1 - v0) * (t - t0) / (t1 - t0), (v1 - v0) / (t1 - t0)
    return knots_deg[-1][1], 0.0


def test_profile_samples_equal_their_formula():
    elev = [[0, 0], [5, 0], [5, 10], [8, 10], [12, -6], [20, -6]]
    travel = [[2, 30], [6, 30], [16, 90]]
    ref = Reference.from_degrees({"elevation": elev, "travel": travel})
    table = ref.table()
    r = np.zeros(6)
    for t in np.linspace(0, 25, 2001):
        reference_at(float(t), table, r)
        e, de = _formula(elev, t)
        lam, dlam = _formula(travel, t)
        np.testing.assert_allclose(
            np.degrees(r), [e, 0.0, de, 0.0, lam, dlam], rtol=0, atol=1e-9, err_msg=f"t = {t}"
        )
    reference_at(5.0, table, r)  # a step takes its new level at its time
    assert math.degrees(r[0]) == pytest.approx(10.0)


def test_the_lab_profile_is_what_its_documentation_says():
    lab = builtin_profile("lab")
    deg = lambda t: np.degrees(lab.at(t))  # noqa: E731
    assert deg(9.999)[0] == pytest.approx(0.0) and deg(10.0)[0] == pytest.approx(10.0)
    assert deg(20.0)[4] == pytest.approx(30.0) and deg(20.0)[5] == pytest.approx(6.0)
    assert deg(30.0)[4] == pytest.approx(60.0) and deg(45.0)[0] == pytest.approx(0.0)


def test_travel_inertia_fits_the_rig_s_mass_matrix_exactly_in_elevation():
    m = build_model()
    d = mujoco.MjData(m)
    M = np.zeros((m.nv, m.nv))
    for eps in (-0.5, -0.1, 0.2, 0.45):
        d.qpos[:] = 0.0
        d.qpos[m.joint("elevation").qposadr[0]] = eps
        mujoco.mj_forward(m, d)
        mujoco.mj_fullM(m, d, M)
        t = m.joint("travel").dofadr[0]
        assert NOMINAL_TRAVEL.inertia(eps) == pytest.approx(M[t, t], rel=1e-8)


@pytest.mark.parametrize(("eps", "p"), [(0.2, 0.3), (-0.35, -0.15)])
def test_travel_equation_against_mujoco_at_two_poses(eps, p):
    """d(lambda'')/d(u1 + u2) of the analytic model against MuJoCo's finite differences.

    The analytic equation leaves out the rig's travel-elevation-pitch couplings (the
    off-diagonal mass-matrix entries: at nonzero pitch the elevation torque of the same
    thrust also turns travel): the input gains agree to 5 % (4.0 % and 4.2 % measured at
    these poses), the sign exactly. docs/tracking.md says so.
    """
    m = build_model()
    d = mujoco.MjData(m)
    t_dof = m.joint("travel").dofadr[0]

    def travel_acc(u):
        d.qpos[:] = 0.0
        d.qvel[:] = 0.0
        d.qpos[m.joint("elevation").qposadr[0]] = eps
        d.qpos[m.joint("pitch").qposadr[0]] = p
        d.ctrl[:] = u
        mujoco.mj_forward(m, d)
        return d.qacc[t_dof]

    h = 1e-3
    mj = (travel_acc([2.0 + h, 2.0 + h]) - travel_acc([2.0 - h, 2.0 - h])) / (4 * h)
    an = (
        accelerations(eps, p, 0.0, 0.0, 2.0 + h, 2.0 + h, 0.0, PF)[2]
        - accelerations(eps, p, 0.0, 0.0, 2.0 - h, 2.0 - h, 0.0, PF)[2]
    ) / (4 * h)
    closed = -NOMINAL.K_f * NOMINAL.L_a * math.cos(eps) * math.sin(p) / NOMINAL_TRAVEL.inertia(eps)
    assert an == pytest.approx(closed, rel=1e-9)
    assert math.copysign(1, mj) == math.copysign(1, an)
    assert an == pytest.approx(mj, rel=0.05)


def test_the_plant_integrates_travel_like_solve_ivp():
    plant = AnalyticPlant(disturbance_scale=0.0, stops=False)
    x0 = np.radians([8.0, 12.0, 3.0, -5.0, 0.0, 10.0])
    plant.reset(x0)
    u = np.array([2.5, 1.5])
    for k in range(500):
        plant.step(k * 1e-3, u)

    def f(t, x):
        a = accelerations(x[0], x[1], x[2], x[5], u[0], u[1], t, PF)
        return [x[2], x[3], a[0], a[1], x[5], a[2]]

    ref = solve_ivp(f, (0, 0.5), x0, rtol=1e-11, atol=1e-12).y[:, -1]
    np.testing.assert_allclose(plant.state(), ref, rtol=0, atol=1e-9)


def test_plumbing_a_zero_reference_changes_nothing():
    base = RunConfig(plant="analytic", duration=3.0)
    a = run_experiment(base)
    zero = RunScenario(
        builtin_scenario("case3"),
        reference=Reference.from_degrees({"elevation": [[0, 0]], "pitch": [[0, 0]]}),
    )
    from heli_mj.jobs import experiment as ex

    original = ex.resolve_case
    try:  # the same run, with an explicit zero reference on elevation and pitch
        ex.resolve_case = lambda case, cfg=None: zero
        b = run_experiment(base)
    finally:
        ex.resolve_case = original
    for name in ("x", "y", "u_ctrl", "u0", "u"):
        np.testing.assert_array_equal(getattr(a.trajectory, name), getattr(b.trajectory, name))
    for key, value in a.metrics.items():
        if key not in ("wall_s", "case"):
            assert b.metrics[key] == value, key


def test_the_integrated_design_follows_an_elevation_step_and_stays_in_band(tmp_path):
    path = tmp_path / "step.toml"
    path.write_text(
        'name = "step"\n[reference]\nelevation_deg = [[0, 0], [4, 0], [4, 12], [20, 12]]\n'
    )
    e = run_experiment(
        RunConfig(plant="analytic", case=str(path), duration=20.0, x0_deg=[0, 0, 0, 0])
    )
    step = e.metrics["tracking"]["steps"][0]
    assert step["axis"] == "elevation" and step["to_deg"] == pytest.approx(12.0)
    settle = step["settling_s"]
    assert settle is not None and settle < 3.0
    tr = e.trajectory
    after = tr.t >= 4.0 + settle
    band = max(0.5, 0.05 * 12.0)
    err = np.degrees(tr.x[after, 0] - tr.r[after, 0])
    assert np.abs(err).max() <= band  # it stays in the band up to the end of the run
    assert step["overshoot_pct"] < 10.0


def test_the_lab_command_writes_its_report_and_the_fault_costs_the_nominal_design(tmp_path):
    from heli_mj.cli import main
    from heli_mj.jobs.lab import fault_cost

    out = tmp_path / "lab"
    assert main(["lab", "--duration", "30", "--out", str(out)]) == 0
    for name in ("lab.md", "lab.png", "results.json"):
        assert (out / name).stat().st_size > 0, name
    import json

    costs = json.loads((out / "results.json").read_text())
    assert len(costs) == 18
    ratio = fault_cost(costs)
    for plant in ("analytic", "mujoco"):  # the FTC designs keep the task, the nominal loses it
        for design in ("integrated", "separated"):
            assert ratio[(plant, design, "case3")] < 1.2
        assert ratio[(plant, "nominal", "case3")] > 10.0
