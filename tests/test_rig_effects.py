"""The rig effects every preset has (thrust map, per-propeller drag torque, travel friction,
mass offsets) against closed forms written here: the benchmark's printed Table I map, the
moment of a force, the dry-friction stiction condition, a point mass's gravity moment."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from heli_mj.actuation.thrust_map import benchmark_map, equivalent_voltage
from heli_mj.plants.mujoco_rig import MujocoPlant
from heli_mj.plants.presets import PAPER, QUANSER, TRENTO
from heli_mj.plants.rig import Mismatch, RigIndex, build_model, effective_mismatch, set_state

# Table I of the benchmark (Brentari et al. 2018), the total-voltage map F(v_s), typed again.
P1P, P2P, P3P, VSP = 0.0277778, 0.111111, -0.111111, 2.0
P1N, P2N, P3N, VSN = -0.0120542, 0.0241083, 0.0120542, -1.0


def _F(vs: float) -> float:
    if vs >= VSP:
        return P2P * vs + P3P
    if vs >= 0.0:
        return P1P * vs * vs
    if vs >= VSN:
        return P1N * vs * vs
    return P2N * vs + P3N


def test_piecewise_map_is_the_benchmark_table_per_motor():
    """f~_i(v_i) = F(2 v_i) / 2 for one of two equal motors; the printed p3 make the C1
    conditions hold to the printed digits (5e-7 absolute in scaled units)."""
    slope, knee, knee_r, ratio = benchmark_map(P2P, VSP, P2N, VSN)
    assert (knee, knee_r) == (1.0, 0.5)
    for v in np.linspace(-6.0, 6.0, 241):
        got = slope * equivalent_voltage.py_func(float(v), knee, knee_r, ratio)
        assert got == pytest.approx(_F(2.0 * v) / 2.0, abs=5e-7), v
        assert equivalent_voltage(float(v), knee, knee_r, ratio) == equivalent_voltage.py_func(
            float(v), knee, knee_r, ratio
        )


def test_map_is_c1_at_its_knees():
    knee, knee_r, ratio = 1.0, 0.5, 0.2
    h = 1e-7
    for v0, slope in ((knee, 1.0), (-knee_r, ratio)):
        for side in (-1.0, 1.0):
            d = (
                equivalent_voltage.py_func(v0 + side * 2 * h, knee, knee_r, ratio)
                - equivalent_voltage.py_func(v0 + side * h, knee, knee_r, ratio)
            ) / (side * h)
            assert d == pytest.approx(slope, rel=1e-5)


def test_linear_map_is_the_identity():
    for v in (-7.3, -0.2, 0.0, 0.4, 11.9):
        assert equivalent_voltage.py_func(v, 0.0, 0.0, 1.0) == v


def test_trento_plant_thrust_is_c_times_the_map():
    """A held voltage gives the thrust c F(2 v) / 2 N (actuator_force, MuJoCo's own)."""
    plant = MujocoPlant(TRENTO.params, preset="trento")
    for v in (-3.0, -0.3, 0.5, 1.7, 4.0):
        plant.reset(np.zeros(6))
        plant.step(0.0, np.array([v, v]))
        thrust = plant.extras()["actuator_force"]
        want = TRENTO.force_scale * _F(2.0 * v) / 2.0
        # 1e-5: the printed p1 carry 6 digits (p1- = -0.0120542 against p2- / 2 = 0.01205415)
        assert thrust == pytest.approx([want, want], rel=1e-5, abs=1e-9), v


def _travel_torque_of_thrust(mm: Mismatch, eps: float) -> tuple[float, float]:
    """Travel generalised force of 1 N on each motor alone at (eps, pitch 0)."""
    model = build_model(PAPER.params, mm)
    index = RigIndex.of(model)
    out = []
    for act in (index.front, index.back):
        data = mujoco.MjData(model)
        set_state(model, data, index, eps, 0.0)
        data.ctrl[act] = 1.0 / model.actuator_gear[act, 2]
        mujoco.mj_forward(model, data)
        out.append(float(data.qfrc_actuator[index.travel]))
    return out[0], out[1]


@pytest.mark.parametrize("eps", [0.0, 0.3])
def test_drag_torque_handedness(eps):
    """A drag torque k per N about the rotor axis (vertical at pitch 0, tilted by eps about
    the lateral axis: its travel component is k cos eps). Same-handed pairs add,
    counter-rotating pairs cancel; rotor_torque_ratio still means +front / -back."""
    k = -0.0676
    # The thrust itself: +-L_h sin(eps) on travel from the front (+) and back (-) motor.
    lever = PAPER.params.L_h * math.sin(eps)
    f, b = _travel_torque_of_thrust(Mismatch(drag_torque_front=k, drag_torque_back=k), eps)
    assert (f - lever, b + lever) == pytest.approx(
        (k * math.cos(eps), k * math.cos(eps)), rel=1e-12
    )
    f, b = _travel_torque_of_thrust(Mismatch(drag_torque_front=k, drag_torque_back=-k), eps)
    assert f + b == pytest.approx(0.0, abs=1e-15)
    f2, b2 = _travel_torque_of_thrust(Mismatch(rotor_torque_ratio=k), eps)
    assert (f2, b2) == pytest.approx((f, b), rel=1e-12)


def test_travel_dry_friction_holds_below_and_slips_above():
    """Coulomb friction F on travel: a torque below F leaves the arm (nearly) at rest, one
    above accelerates it at (tau - F) / J at least roughly (MuJoCo's friction is soft)."""
    F = 0.2
    model = build_model(PAPER.params, Mismatch(travel_friction=F, travel_damping=0.0))
    index = RigIndex.of(model)
    for tau, moving in ((0.5 * F, False), (3.0 * F, True)):
        data = mujoco.MjData(model)
        set_state(model, data, index, 0.0, 0.0)
        data.qfrc_applied[index.travel] = tau
        for _ in range(2000):  # 1 s
            data.qfrc_applied[index.travel] = tau
            mujoco.mj_step(model, data)
        rate = data.qvel[index.travel]
        assert bool(abs(rate) > 0.1) == moving, (tau, rate)


@pytest.mark.parametrize("preset", [PAPER, QUANSER])
def test_mass_offsets_add_a_pendulum_moment(preset):
    """Dropping the counterweight (m_cw) by d adds m_cw g d sin(eps) of restoring torque;
    dropping the helicopter (m_heli) below the pitch axis by h adds m g h sin(p) on pitch."""
    d, h, eps, p = 0.02, 0.01, 0.3, 0.2
    base = build_model(preset.params, Mismatch(), preset=preset)
    moved = build_model(
        preset.params, Mismatch(counterweight_drop=d, helicopter_drop=h), preset=preset
    )
    m_cw = float(base.body("counterweight").mass[0])
    m_heli = float(base.body("helicopter").mass[0])
    g = preset.params.g
    for model in (base, moved):
        model.opt.gravity[:] = [0.0, 0.0, -g]
    index = RigIndex.of(base)
    bias = []
    for model in (base, moved):
        data = mujoco.MjData(model)
        set_state(model, data, index, eps, p)
        bias.append(data.qfrc_bias.copy())
    delta = bias[1] - bias[0]
    # Elevation: both drops are pendulum terms on elevation too (the helicopter's at pitch p:
    # its drop vector rotates with pitch, so its moment about the elevation axis is
    # m h g sin(eps) cos(p)).
    want_e = g * (m_cw * d * math.sin(eps) + m_heli * h * math.sin(eps) * math.cos(p))
    assert delta[index.elevation] == pytest.approx(want_e, rel=1e-9)
    assert delta[index.pitch] == pytest.approx(
        m_heli * g * h * math.sin(p) * math.cos(eps), rel=1e-9
    )


def test_effects_are_off_on_paper_and_quanser_and_on_on_trento():
    assert effective_mismatch("paper") == Mismatch()
    assert effective_mismatch("quanser") == Mismatch()
    mm = effective_mismatch("trento", {"thrust_scale": 0.9})
    assert (mm.travel_damping, mm.elev_damping, mm.pitch_damping) == (0.25, 0.05, 0.0031)
    assert mm.drag_torque_front == mm.drag_torque_back == -0.0676
    assert mm.thrust_scale == 0.9 and not mm.thrust_map_linear


def test_compiled_and_plain_loops_agree_with_the_thrust_map(tmp_path):
    """Plumbing: the nonlinear thrust map is a stage of the one period function, so the
    compiled loop and the plain loop give the same numbers on the trento rig."""
    import json

    from heli_mj.cli import main

    got = []
    for loop in ("compiled", "plain"):
        out = tmp_path / loop
        assert (
            main(
                [
                    "run",
                    "--rig",
                    "trento",
                    "--gains",
                    "corrected-trento",
                    "--set",
                    "thrust_reverse_ratio=1",
                    "--duration",
                    "1",
                    "--loop",
                    loop,
                    "--no-video",
                    "--no-mcap",
                    "--no-plots",
                    "--no-overlay-run",
                    "--out",
                    str(out),
                ]
            )
            == 0
        )
        m = json.loads((out / "metrics.json").read_text())
        m.pop("wall_s")
        got.append(m)
    assert got[0] == got[1]
