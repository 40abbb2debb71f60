"""The trento preset (the Trento/LAAS benchmark rig: Brentari, Bosetti, Queinnec, Zaccarian
2018, LAAS report 18040) against a derivation written here, not produced by the builder.

* M(q): the point-mass kinetic energy T = 1/2 sum m |p_i'|^2 with the benchmark's
  kinematics (travel about Z, elevation about -Y', pitch about X'' at l2), so
  M = sum m J_i^T J_i with J_i the exact (complex-step) Jacobian of each point's position.
  MuJoCo's ``mj_fullM`` must give it at random poses.
* g(q) and S(q): eqs. (4c), (4d) of the benchmark as printed there (retyped below), against
  MuJoCo's ``qfrc_bias`` at rest and ``qfrc_actuator`` for unit thrusts.

All to 1e-9 relative. The travel yoke of the XML (0.00025 kg m^2 about the travel axis) is
the one thing the benchmark does not have; it is added to M here as a constant.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from heli_mj.plants.presets import TRENTO, get_preset
from heli_mj.plants.rig import RigIndex, build_model, effective_mismatch

# parameters.mat of the benchmark (m, kg), typed again here.
L1, L2, L3, D1, D2 = 0.52, 0.65, 0.18, 0.192, 0.00285
M2, M3 = 1.00337277, 0.77109008
M1 = L2 / L1 * (M2 + M3)
KGF = -0.0676
G = 9.81
J_YOKE = 0.00025
J_CW_POINT = 1e-12  # the counterweight point's stand-in inertia (heli_mj.plants.rig)


def _rz(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]], dtype=complex)


def _ry(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]], dtype=complex)


def _rx(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]], dtype=complex)


def _points(q):
    """(mass, world position) of each point mass at q = [lambda, eps, theta]."""
    lam, eps, th = q
    arm = _rz(lam) @ _ry(-eps)  # elevation: about -Y' (positive lifts the helicopter end)
    body = arm @ _rx(th)
    out = [(M1, arm @ np.array([-L1, 0, -D1])), (M2, arm @ np.array([L2, 0, 0]))]
    for y in (L3, -L3):
        out.append((M3 / 2, arm @ np.array([L2, 0, 0]) + body @ np.array([0, y, -D2])))
    return out


def _mass_matrix(q):
    """sum m J^T J with J by the complex step (exact to rounding)."""
    h = 1e-30
    M = np.zeros((3, 3))
    base = _points(np.asarray(q, dtype=complex))
    cols = []
    for k in range(3):
        dq = np.asarray(q, dtype=complex)
        dq[k] += 1j * h
        cols.append([np.imag(p) / h for _, p in _points(dq)])
    for i, (m, _) in enumerate(base):
        J = np.column_stack([cols[k][i] for k in range(3)])
        M += m * J.T @ J
    M[0, 0] += J_YOKE
    return M


def _g_paper(q):
    """Eq. (4c) of the benchmark."""
    _, eps, th = q
    return np.array(
        [
            0.0,
            G / L1 * math.sin(eps) * (D1 * L2 * (M2 + M3) + D2 * L1 * M3 * math.cos(th)),
            G * D2 * M3 * math.sin(th) * math.cos(eps),
        ]
    )


def _s_paper(q):
    """Eq. (4d): S = S1 + S2, columns f_s = f1 + f2, f_d = f1 - f2."""
    _, eps, th = q
    S1 = np.array([[-L2 * math.cos(eps) * math.sin(th), 0.0], [L2 * math.cos(th), 0.0], [0.0, L3]])
    S2 = np.array(
        [
            [KGF * math.cos(eps) * math.cos(th), L3 * math.sin(eps)],
            [KGF * math.sin(th), 0.0],
            [0.0, 0.0],
        ]
    )
    return S1 + S2


@pytest.fixture(scope="module")
def rig():
    model = build_model(TRENTO.params, effective_mismatch("trento"), preset="trento")
    return model, RigIndex.of(model)


def _poses(n=6, seed=3):
    rng = np.random.default_rng(seed)
    return [
        np.array([rng.uniform(-math.pi, math.pi), rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5)])
        for _ in range(n)
    ]


def _at(model, index, q):
    data = mujoco.MjData(model)
    data.qpos[index.qpos["travel"]] = q[0]
    data.qpos[index.qpos["elevation"]] = q[1]
    data.qpos[index.qpos["pitch"]] = q[2]
    mujoco.mj_forward(model, data)
    return data


def _dofs(index):
    return [index.travel, index.elevation, index.pitch]


def test_mass_matrix_is_the_point_mass_lagrangian(rig):
    model, index = rig
    d = _dofs(index)
    for q in _poses():
        data = _at(model, index, q)
        full = np.zeros((model.nv, model.nv))
        mujoco.mj_fullM(model, data, full)
        M = full[np.ix_(d, d)]
        ref = _mass_matrix(q)
        assert np.max(np.abs(M - ref)) <= 1e-9 * np.max(np.abs(ref)), (q, M, ref)


def test_gravity_is_eq_4c(rig):
    model, index = rig
    d = _dofs(index)
    for q in _poses():
        data = _at(model, index, q)
        g = data.qfrc_bias[d]
        ref = _g_paper(q)
        assert np.max(np.abs(g - ref)) <= 1e-9 * np.max(np.abs(ref)), (q, g, ref)


def test_input_matrix_is_eq_4d_with_same_handed_drag(rig):
    model, index = rig
    d = _dofs(index)
    for q in _poses():
        Q = []
        for act in (index.front, index.back):
            data = _at(model, index, q)
            data.ctrl[:] = 0.0
            data.ctrl[act] = 1.0 / model.actuator_gear[act, 2]  # 1 N of thrust
            mujoco.mj_forward(model, data)
            Q.append(data.qfrc_actuator[d].copy())
        S = np.column_stack([(Q[0] + Q[1]) / 2.0, (Q[0] - Q[1]) / 2.0])
        ref = _s_paper(q)
        assert np.max(np.abs(S - ref)) <= 1e-9 * np.max(np.abs(ref)), (q, S, ref)


def test_level_without_thrust_and_the_derived_counterweight():
    """m1 = (l2 / l1)(m2 + m3) = 2.21808 kg (parameters.mat's m1, to its 6 digits)."""
    lay = get_preset("trento").layout
    assert lay.m1 == pytest.approx(2.21807856, rel=1e-8)
    assert TRENTO.arm_moment == 0.0


def test_travel_inertia_coefficients_are_the_mass_matrix(rig):
    """RigPreset.travel_inertia: J0 + Jc cos 2eps + Js sin 2eps is M[travel, travel] at pitch 0
    (the point-mass derivation above)."""
    J0, Jc, Js = TRENTO.travel_inertia()
    for eps in (-0.5, -0.1, 0.0, 0.3, 0.55):
        ref = _mass_matrix(np.array([0.0, eps, 0.0]))[0, 0]
        assert J0 + Jc * math.cos(2 * eps) + Js * math.sin(2 * eps) == pytest.approx(ref, rel=1e-9)
