r"""The MuJoCo model of the Quanser 3-DOF helicopter rig, built with ``MjSpec``.

``assets/heli3dof.xml`` holds the rig at the nominal parameters of Table 2 of the
paper; :func:`build_spec` loads it and edits the spec (never the XML text) so that
the plant honours a perturbed :class:`~heli_mj_controllers.params.HeliParams` and the
model mismatch of :class:`Mismatch`. ``assets/README.md`` derives every number.

At elevation = pitch = 0 and zero velocity the rig reproduces eq. (1),

.. math::

    J_\varepsilon \ddot\varepsilon = K_f L_a \cos p\,(F_f + F_b) - m_h g L_a \sin\varepsilon,
    \qquad J_p \ddot p = K_f L_h (F_f - F_b),

to first order (the tests check the Jacobians); away from it MuJoCo adds what
eq. (1) leaves out: the travel axis, gyroscopic and centrifugal couplings, the
pitch dependence of the elevation inertia, and the mechanical stops.

Reading the plant (for the MuJoCo ``Plant``):

* ``data.ctrl[index.front]`` / ``data.ctrl[index.back]`` take the *command* in
  volts. MuJoCo clamps it to ``ctrlrange`` (+-u_max) internally and leaves
  ``data.ctrl`` raw, so log the command from ``data.ctrl`` and the applied input
  from ``data.actuator_force``.
* ``data.actuator_force[index.front]`` is the *applied* input in volts: the
  clamped command, after the motor lag when :attr:`Mismatch.motor_lag_s` > 0.
  The thrust in N is ``K_f`` times it (the gear carries ``K_f``);
  :meth:`RigIndex.applied_input` and :meth:`RigIndex.thrust` read both. The
  ``front_force``/``back_force`` sensors hold the same value.
* The stop force is the ``jointlimitfrc`` sensor of each hinge
  (``elevation_limit_force``, ``pitch_limit_force``, N m, copied from
  ``data.efc_force``): zero unless the joint is past its range, nonzero while
  it presses into a stop. :meth:`RigIndex.limit_force` and
  :meth:`RigIndex.at_stop` read them. Sensors are computed by ``mj_step`` /
  ``mj_forward``: after ``mj_step`` they belong to the state *before* the step.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass as plain_dataclass
from pathlib import Path
from typing import Annotated, Any

import mujoco
import numpy as np
from pydantic.dataclasses import dataclass

from heli_mj.plants.presets import PAPER, RigPreset
from heli_mj_controllers.params import NOMINAL, HeliParams
from heli_mj_controllers.validation import FINITE, STRICT_DATACLASS, bounds, one_line_errors


def _assets(package: Path | None = None) -> Path:
    """The folder of heli3dof.xml: ``heli_mj/assets`` in an installed wheel (pyproject
    maps the repository's ``assets/`` there), else the checkout's ``assets/``.

    ``package`` is the ``heli_mj`` folder to look from (default: this module's).
    """
    package = Path(__file__).resolve().parent.parent if package is None else package
    installed = package / "assets"
    return installed if (installed / "heli3dof.xml").is_file() else package.parent / "assets"


ASSETS: Path = _assets()
MODEL_XML: Path = ASSETS / "heli3dof.xml"
SCENE_XML: Path = ASSETS / "scene.xml"


@functools.cache
def mjcf_timestep() -> float:
    """The physics timestep written in ``assets/heli3dof.xml`` (s): the MuJoCo plant's
    default step, read from its one source."""
    import xml.etree.ElementTree as ET

    option = ET.parse(MODEL_XML).getroot().find("option")
    if option is None or option.get("timestep") is None:
        raise ValueError(f"{MODEL_XML.name}: no <option timestep=...>")
    return float(option.get("timestep", ""))


JOINTS = ("travel", "elevation", "pitch")
ACTUATORS = ("front", "back")


@one_line_errors(ValueError)
@dataclass(frozen=True, config=STRICT_DATACLASS)
class Mismatch:
    """What the plant has and the analytic model (1) lacks; all off by default.

    The last three fields are properties of the rig rather than switches: their
    defaults are the values written in ``assets/heli3dof.xml``. Every field is a finite
    number within its declared range (validated on construction, one line otherwise).
    """

    motor_lag_s: Annotated[float, bounds(0.0, 1.0, unit="s"), FINITE] = 0.0
    """First-order lag of each motor, s (0: none)."""
    elev_friction: Annotated[float, bounds(0.0, 100.0, unit="N m"), FINITE] = 0.0
    """Dry friction (frictionloss) of the elevation hinge, N m."""
    pitch_friction: Annotated[float, bounds(0.0, 100.0, unit="N m"), FINITE] = 0.0
    """Dry friction of the pitch hinge, N m."""
    elev_damping: Annotated[float, bounds(0.0, 100.0, unit="N m s/rad"), FINITE] = 0.0
    """Viscous damping of the elevation hinge, N m s/rad."""
    pitch_damping: Annotated[float, bounds(0.0, 100.0, unit="N m s/rad"), FINITE] = 0.0
    """Viscous damping of the pitch hinge, N m s/rad."""
    rotor_torque_ratio: Annotated[float, bounds(-1.0, 1.0, unit="N m/N"), FINITE] = 0.0
    """Reaction torque per N of thrust, +front / -back, N m/N."""
    counterweight_offset: Annotated[float, bounds(-1.0, 1.0, unit="m"), FINITE] = 0.0
    """Counterweight moved towards the pivot (+: nose heavy), m."""
    travel_damping: Annotated[float, bounds(0.0, 100.0, unit="N m s/rad"), FINITE] = 0.1
    """Viscous damping of the travel hinge, N m s/rad."""
    travel_friction: Annotated[float, bounds(0.0, 100.0, unit="N m"), FINITE] = 0.0
    """Dry friction (frictionloss) of the travel hinge, N m."""
    drag_torque_front: Annotated[float, bounds(-1.0, 1.0, unit="N m/N"), FINITE] = 0.0
    """Front propeller's drag torque about its axis per N of thrust (sign: handedness), N m/N."""
    drag_torque_back: Annotated[float, bounds(-1.0, 1.0, unit="N m/N"), FINITE] = 0.0
    """Back propeller's drag torque per N of thrust (same sign as front: they add), N m/N."""
    thrust_knee_V: Annotated[float, bounds(0.0, 100.0, unit="V"), FINITE] = 0.0
    """Knee of the thrust map per motor: quadratic below, linear above (0: linear), V."""
    thrust_knee_reverse_V: Annotated[float, bounds(0.0, 100.0, unit="V"), FINITE] = 0.0
    """Knee of the thrust map in reverse per motor (0: linear in reverse), V."""
    thrust_reverse_ratio: Annotated[float, bounds(0.0, 1.0, lo_open=True), FINITE] = 1.0
    """Slope of the reverse thrust over the forward slope (1: symmetric)."""
    thrust_scale: Annotated[float, bounds(0.0, 10.0, lo_open=True), FINITE] = 1.0
    """Thrust of both motors over the nominal map (1: the map as identified)."""
    counterweight_drop: Annotated[float, bounds(-1.0, 1.0, unit="m"), FINITE] = 0.0
    """Counterweight moved below the elevation axis (+: down, a pendulum), m."""
    helicopter_drop: Annotated[float, bounds(-1.0, 1.0, unit="m"), FINITE] = 0.0
    """Helicopter centre of mass moved below the pitch axis (+: down), m."""
    stop_timeconst: Annotated[float, bounds(0.0, 1.0, lo_open=True, unit="s"), FINITE] = 0.002
    """solreflimit time constant of both stops, s."""
    stop_dampratio: Annotated[float, bounds(0.0, 10.0, lo_open=True), FINITE] = 1.0
    """solreflimit damping ratio of both stops."""

    @property
    def thrust_map_linear(self) -> bool:
        """The map is ``q(v) = v`` (the motor path stays as it was before the map existed)."""
        return (
            self.thrust_knee_V == 0.0
            and self.thrust_knee_reverse_V == 0.0
            and self.thrust_reverse_ratio == 1.0
        )

    @classmethod
    def fields(cls) -> tuple[str, ...]:
        """Names of the fields, in declaration order."""
        return tuple(f.name for f in dataclasses.fields(cls))

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Mismatch:
        """A ``Mismatch`` from a mapping (e.g. a study file); unknown keys raise ``ValueError``."""
        return cls(**dict(d))

    def to_dict(self) -> dict[str, float]:
        return dataclasses.asdict(self)


NO_MISMATCH = Mismatch()


def effective_mismatch(preset: Any, table: Mapping[str, Any] | Mismatch | None = None) -> Mismatch:
    """The MuJoCo options of a run on ``preset``: the rig's own effects
    (:attr:`heli_mj.plants.presets.RigPreset.effects`; none on ``paper`` and ``quanser``)
    overridden by the run's ``table``. A :class:`Mismatch` is taken as it is."""
    from heli_mj.plants.presets import get_preset

    if isinstance(table, Mismatch):
        return table
    return Mismatch.from_dict({**get_preset(preset).mismatch_defaults(), **dict(table or {})})


# ---------------------------------------------------------------------------
# Builder
# ---------------------------------------------------------------------------


def _set_pos_y(item: Any, y: float) -> None:
    pos = np.array(item.pos, dtype=float)
    pos[1] = math.copysign(y, pos[1])
    item.pos = pos


def _place_rotors(spec: mujoco.MjSpec, L_h: float) -> None:
    """Rotors at +-L_h from the pitch axis: their sites, their visual geoms and the frame
    that joins them."""
    for name in ("front_rotor", "back_rotor"):
        _set_pos_y(spec.site(name), L_h)
    for name in ("front_motor", "back_motor", "front_propeller", "back_propeller"):
        _set_pos_y(spec.geom(name), L_h)
    frame = spec.geom("frame")
    size = np.array(frame.size, dtype=float)
    size[1] = L_h
    frame.size = size


def _mass_layout(spec: mujoco.MjSpec, params: HeliParams, mismatch: Mismatch) -> None:
    """Place the helicopter and solve the counterweight (assets/README.md, "Mass layout").

    The arm tube and the shape of the helicopter and counterweight are read from
    the spec; the counterweight's mass and position are solved so that, at
    elevation = pitch = 0,

    * the arm is balanced: sum of m x = 0 (no cos(eps) term),
    * the pendulum moment is m_h L_a below the axis: sum of m z = -m_h L_a, so the
      gravity torque is -m_h g L_a sin(eps),
    * the inertia about the elevation axis is J_eps.
    """
    if params.m_h == 0.0:
        raise ValueError(
            "HeliParams.m_h=0: the paper rig's helicopter is its pendulum and "
            "needs a mass (a rig with no pendulum term: --rig quanser)"
        )
    arm = spec.body("arm")
    heli = spec.body("helicopter")
    cw = spec.body("counterweight")

    # Helicopter: CoM on the pitch axis at L_a; inertia about the pitch axis J_p.
    old_la = float(heli.pos[0])
    heli_pos = np.array(heli.pos, dtype=float)
    heli_pos[0] = params.L_a
    heli.pos = heli_pos
    heli_iyy = float(heli.inertia[1])
    heli.mass = params.m_h
    heli.inertia = [params.J_p, heli_iyy, params.J_p]
    tube = spec.geom("arm_tube")
    fromto = np.array(tube.fromto, dtype=float)
    fromto[3] += params.L_a - old_la
    tube.fromto = fromto

    _place_rotors(spec, params.L_h)

    # Everything except the counterweight, about the elevation axis (arm frame).
    m_a = float(arm.mass)
    xa, _, za = (float(v) for v in arm.ipos)
    hx, _, hz = (float(v) for v in heli.pos)
    moment_x = m_a * xa + params.m_h * hx  # kg m, to be balanced by the counterweight
    moment_z = m_a * za + params.m_h * hz  # kg m, already below (<0) or above the axis
    inertia = (float(arm.inertia[1]) + m_a * (xa**2 + za**2)) + (
        heli_iyy + params.m_h * (hx**2 + hz**2)
    )

    # Counterweight at (-L, 0, -d) with m L = moment_x, m d = m_h L_a + moment_z and
    # m (L^2 + d^2 + k^2) = J_eps - inertia, k^2 = its own iyy per unit mass (fixed shape).
    old_m = float(cw.mass)
    k2 = float(cw.inertia[1]) / old_m
    S = moment_x
    P = params.m_h * params.L_a + moment_z
    Q = S * S + P * P
    R = params.J_eps - inertia
    disc = R * R - 4.0 * k2 * Q
    if R <= 0.0 or disc < 0.0:
        raise ValueError(
            f"HeliParams.J_eps={params.J_eps} is too small for this rig: helicopter and arm "
            f"alone give {inertia:.4f} kg m^2 and the counterweight needs at least "
            f"{2.0 * math.sqrt(k2 * Q):.4f} kg m^2 more"
        )
    m_cw = 2.0 * Q / (R + math.sqrt(disc))  # the root that tends to Q / R as k -> 0
    L_cw = S / m_cw
    d_cw = P / m_cw
    cw.mass = m_cw
    cw.inertia = np.array(cw.inertia, dtype=float) * (m_cw / old_m)
    cw.pos = [-L_cw + mismatch.counterweight_offset, 0.0, -d_cw]
    link = spec.geom("counterweight_link")
    link.fromto = [0.0, 0.0, 0.0, 0.0, 0.0, d_cw]


def _arm_line_layout(
    spec: mujoco.MjSpec, params: HeliParams, layout: Any, mismatch: Mismatch
) -> None:
    """Masses on the arm line (assets/README.md, "The quanser preset"): the helicopter at
    (L_a, 0, 0), the arm's own mass as a point at (L_a, 0, 0) on the arm body (it
    elevates and travels but does not pitch; on the pitch axis it would add nothing to
    the pitch dynamics either way), the counterweight at (-L_w, 0, 0).

    The gravity torque is then ``-g M_x cos(eps)`` with
    ``M_x = (m_heli + m_arm) L_a - m_cw L_w`` (positive: nose heavy, it pulls the
    helicopter down): no pendulum term (``params.m_h`` is 0 for such a rig) and a
    constant moment that the motors trim. ``counterweight_offset`` moves the layout's
    counterweight towards the pivot (+: more nose heavy), as on the paper rig.
    """
    if params.m_h != 0.0:
        raise ValueError(
            f"HeliParams.m_h={params.m_h}: a rig with its masses on the arm line "
            "has no pendulum term (m_h = 0)"
        )
    arm = spec.body("arm")
    heli = spec.body("helicopter")
    cw = spec.body("counterweight")
    arm.mass = layout.m_arm
    arm.ipos = [params.L_a, 0.0, 0.0]
    arm.inertia = [0.0, 0.0, 0.0]  # a point mass
    heli.pos = [params.L_a, 0.0, 0.0]
    heli.mass = layout.m_heli
    heli.inertia = [params.J_p, layout.heli_iyy, params.J_p]
    _place_rotors(spec, params.L_h)
    old_m = float(cw.mass)
    cw.mass = layout.m_cw
    cw.inertia = np.array(cw.inertia, dtype=float) * (layout.m_cw / old_m)
    cw.pos = [-layout.L_w + mismatch.counterweight_offset, 0.0, 0.0]
    spec.delete(spec.geom("counterweight_link"))
    # The tube, visual only: from behind the counterweight to the pitch clamp.
    radius = float(spec.geom("counterweight_mass").size[0])
    spec.geom("arm_tube").fromto = [-layout.L_w - radius, 0.0, 0.0, params.L_a - 0.06, 0.0, 0.0]


def _lumped_layout(
    spec: mujoco.MjSpec, params: HeliParams, layout: Any, mismatch: Mismatch
) -> None:
    """The point masses of the Trento/LAAS benchmark (Brentari et al. 2018, Section II;
    :class:`heli_mj.plants.presets.LumpedLayout`): ``m1`` at (-l1, 0, -d1) and ``m2`` at
    (l2, 0, 0) in the arm frame, ``m3`` in two halves at (0, +-l3, -d2) in the helicopter
    frame (origin on the pitch axis at l2). Our arm frame is the benchmark's (elevation
    about -y lifts +x, pitch about +x lifts the front motor at +y, travel about +z), so
    q = [travel, elevation, pitch] maps one to one onto its [lambda, epsilon, theta].

    Every mass is a point: the arm's at l2 on the arm body, the counterweight's on its
    body, the helicopter's halves as one body of mass m3 at (0, 0, -d2) with
    ``diaginertia (m3 l3^2, 0, m3 l3^2)``. The travel yoke of the XML stays (0.00025 kg
    m^2 about the travel axis, on it).
    """
    arm = spec.body("arm")
    heli = spec.body("helicopter")
    cw = spec.body("counterweight")
    arm.mass = layout.m2
    arm.ipos = [layout.l2, 0.0, 0.0]
    arm.inertia = [0.0, 0.0, 0.0]
    heli.pos = [layout.l2, 0.0, 0.0]
    heli.mass = layout.m3
    heli.ipos = [0.0, 0.0, -layout.d2]
    i_half = layout.m3 * layout.l3**2
    heli.inertia = [i_half, 1e-12, i_half]  # 1e-12: as the counterweight's (below)
    _place_rotors(spec, layout.l3)
    cw.mass = layout.m1
    # MuJoCo refuses a moving body whose welded subtree has no inertia: 1e-12 kg m^2 (1e-12
    # of the rig's inertias, below every test tolerance) stands for the point.
    cw.inertia = [1e-12, 1e-12, 1e-12]
    cw.pos = [-layout.l1 + mismatch.counterweight_offset, 0.0, -layout.d1]
    spec.geom("counterweight_link").fromto = [0.0, 0.0, 0.0, 0.0, 0.0, layout.d1]
    radius = float(spec.geom("counterweight_mass").size[0])
    spec.geom("arm_tube").fromto = [-layout.l1 - radius, 0.0, 0.0, layout.l2 - 0.06, 0.0, 0.0]


def _angle(spec: mujoco.MjSpec, deg: float) -> float:
    """An angle in the unit the spec's compiler expects."""
    return deg if spec.compiler.degree else math.radians(deg)


def build_spec(
    params: HeliParams = NOMINAL,
    mismatch: Mismatch = NO_MISMATCH,
    timestep: float | None = None,
    *,
    scene: bool = False,
    preset: RigPreset | str = PAPER,
) -> mujoco.MjSpec:
    """The rig's ``MjSpec`` for ``params`` and ``mismatch``.

    Args:
        params: the plant's parameters (Table 2 and the limits of Section 6, or a
            preset's: ``get_preset(preset).plant_params(...)``).
        mismatch: model mismatch; the default has none.
        timestep: physics timestep in s; ``None`` keeps the XML's (:func:`mjcf_timestep`).
        scene: load ``assets/scene.xml`` (floor, light, sky) instead of the bare rig.
        preset: the rig (:mod:`heli_mj.plants.presets`, a name or a ``RigPreset``):
            ``paper`` solves the hanging counterweight for ``params``; a preset with a
            mass layout (``quanser``) puts its masses on the arm line.

    Raises:
        ValueError: an invalid timestep or preset, or parameters the rig cannot realise.
    """
    from heli_mj.plants.presets import get_preset

    layout = get_preset(preset).layout
    if not isinstance(params, HeliParams):
        raise ValueError(f"params: expected HeliParams, found {type(params).__name__}")
    if not isinstance(mismatch, Mismatch):
        raise ValueError(f"mismatch: expected Mismatch, found {type(mismatch).__name__}")
    spec = mujoco.MjSpec.from_file(str(SCENE_XML if scene else MODEL_XML))

    if timestep is not None:
        if not (math.isfinite(timestep) and timestep > 0.0):
            raise ValueError(f"timestep must be a positive number of seconds, got {timestep!r}")
        spec.option.timestep = float(timestep)
    spec.option.gravity = [0.0, 0.0, -params.g]

    # Joints: stops, friction, damping.
    elevation = spec.joint("elevation")
    pitch = spec.joint("pitch")
    travel = spec.joint("travel")
    elevation.range = [-_angle(spec, params.elev_limit_deg), _angle(spec, params.elev_limit_deg)]
    pitch.range = [-_angle(spec, params.pitch_limit_deg), _angle(spec, params.pitch_limit_deg)]
    for joint, friction, damping in (
        (elevation, mismatch.elev_friction, mismatch.elev_damping),
        (pitch, mismatch.pitch_friction, mismatch.pitch_damping),
    ):
        joint.frictionloss = friction
        joint.damping = [damping, 0.0, 0.0]
        joint.solref_limit = [mismatch.stop_timeconst, mismatch.stop_dampratio]
    travel.damping = [mismatch.travel_damping, 0.0, 0.0]
    if mismatch.travel_friction > 0.0:
        travel.frictionloss = mismatch.travel_friction

    # Motors: thrust K_f along the rotor axis, reaction torque about it, optional lag.
    # RK4 integrates the plain filter to ~2e-9 V after a 10 V step (tests/test_rig.py,
    # the motor-lag test); ``filterexact`` is meant for the
    # Euler-type integrators (under RK4 in MuJoCo 4.0 it lags by a further half step).
    if spec.option.integrator == mujoco.mjtIntegrator.mjINT_RK4:
        lag_dyntype = mujoco.mjtDyn.mjDYN_FILTER
    else:
        lag_dyntype = mujoco.mjtDyn.mjDYN_FILTEREXACT
    # The thrust map (heli_mj.actuation.thrust_map) turns the applied voltage into an
    # equivalent voltage in the period function; the gear carries K_f times its scale,
    # and the drag torque per N of thrust: rotor_torque_ratio (+front / -back, a
    # counter-rotating pair) plus each propeller's own drag torque (its handedness).
    gain = params.K_f * mismatch.thrust_scale
    for name, sign, drag in (
        ("front", 1.0, mismatch.drag_torque_front),
        ("back", -1.0, mismatch.drag_torque_back),
    ):
        act = spec.actuator(name)
        act.ctrlrange = [-params.u_max, params.u_max]
        act.gear = [0.0, 0.0, gain, 0.0, 0.0, (sign * mismatch.rotor_torque_ratio + drag) * gain]
        if mismatch.motor_lag_s > 0.0:
            act.dyntype = lag_dyntype
            dynprm = np.zeros(len(act.dynprm))
            dynprm[0] = mismatch.motor_lag_s
            act.dynprm = dynprm

    if layout is None:
        _mass_layout(spec, params, mismatch)
    elif hasattr(layout, "m1"):
        _lumped_layout(spec, params, layout, mismatch)
    else:
        _arm_line_layout(spec, params, layout, mismatch)
    if mismatch.counterweight_drop != 0.0:
        cw = spec.body("counterweight")
        pos = np.array(cw.pos, dtype=float)
        pos[2] -= mismatch.counterweight_drop
        cw.pos = pos
    if mismatch.helicopter_drop != 0.0:
        heli = spec.body("helicopter")
        ipos = np.array(heli.ipos, dtype=float)
        ipos[2] -= mismatch.helicopter_drop
        heli.ipos = ipos
    return spec


def build_model(
    params: HeliParams = NOMINAL,
    mismatch: Mismatch = NO_MISMATCH,
    timestep: float | None = None,
    scene: bool = False,
    preset: RigPreset | str = PAPER,
) -> mujoco.MjModel:
    """The compiled rig; see :func:`build_spec`."""
    return build_spec(params, mismatch, timestep, scene=scene, preset=preset).compile()


# ---------------------------------------------------------------------------
# Named read-outs
# ---------------------------------------------------------------------------


@plain_dataclass(frozen=True)
class RigIndex:
    """Addresses of the rig's joints, actuators and sensors, looked up once by name."""

    qpos: dict[str, int]  # joint name -> qpos address
    qvel: dict[str, int]  # joint name -> qvel (dof) address
    actuator: dict[str, int]  # actuator name -> id
    sensor: dict[str, slice]  # sensor name -> slice of data.sensordata
    K_f: float  # N/V, thrust per applied volt (gear of the front motor)

    @classmethod
    def of(cls, model: mujoco.MjModel) -> RigIndex:
        qpos = {name: int(model.joint(name).qposadr[0]) for name in JOINTS}
        qvel = {name: int(model.joint(name).dofadr[0]) for name in JOINTS}
        actuator = {name: int(model.actuator(name).id) for name in ACTUATORS}
        sensor = {}
        for i in range(model.nsensor):
            s = model.sensor(i)
            adr = int(s.adr[0])
            sensor[s.name] = slice(adr, adr + int(s.dim[0]))
        return cls(qpos, qvel, actuator, sensor, float(model.actuator_gear[actuator["front"], 2]))

    @property
    def front(self) -> int:
        return self.actuator["front"]

    @property
    def back(self) -> int:
        return self.actuator["back"]

    @property
    def elevation(self) -> int:
        """qvel (dof) address of the elevation hinge (also its row in qacc, qfrc_*)."""
        return self.qvel["elevation"]

    @property
    def pitch(self) -> int:
        """qvel (dof) address of the pitch hinge."""
        return self.qvel["pitch"]

    @property
    def travel(self) -> int:
        """qvel (dof) address of the travel hinge."""
        return self.qvel["travel"]

    def state(self, data: mujoco.MjData) -> np.ndarray:
        """[eps, p, eps', p'] (rad, rad/s), the state of eq. (1)."""
        return np.array(
            [
                data.qpos[self.qpos["elevation"]],
                data.qpos[self.qpos["pitch"]],
                data.qvel[self.qvel["elevation"]],
                data.qvel[self.qvel["pitch"]],
            ]
        )

    def travel_state(self, data: mujoco.MjData) -> tuple[float, float]:
        """(travel angle, travel rate) in rad, rad/s."""
        return float(data.qpos[self.qpos["travel"]]), float(data.qvel[self.qvel["travel"]])

    def set_ctrl(self, data: mujoco.MjData, u: np.ndarray | tuple[float, float]) -> None:
        """Write the command [front, back] in volts (MuJoCo clamps it, not this)."""
        data.ctrl[self.front] = u[0]
        data.ctrl[self.back] = u[1]

    def applied_input(self, data: mujoco.MjData) -> np.ndarray:
        """[front, back] applied input in V: clamped (and lagged) command, data.actuator_force."""
        return np.array([data.actuator_force[self.front], data.actuator_force[self.back]])

    def thrust(self, data: mujoco.MjData) -> np.ndarray:
        """[front, back] rotor thrust in N (K_f times the applied input)."""
        return self.K_f * self.applied_input(data)

    def read(self, data: mujoco.MjData, name: str) -> np.ndarray:
        """The value of the sensor ``name`` (a copy)."""
        return np.array(data.sensordata[self.sensor[name]])

    def limit_force(self, data: mujoco.MjData) -> np.ndarray:
        """[elevation, pitch] stop torque in N m from the jointlimitfrc sensors (0 off the stops)."""
        return np.array(
            [
                data.sensordata[self.sensor["elevation_limit_force"]][0],
                data.sensordata[self.sensor["pitch_limit_force"]][0],
            ]
        )

    def at_stop(self, data: mujoco.MjData) -> np.ndarray:
        """[elevation, pitch] booleans: the hinge presses into a stop."""
        return self.limit_force(data) != 0.0


def set_state(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    index: RigIndex,
    eps: float,
    p: float,
    deps: float = 0.0,
    dp: float = 0.0,
    travel: float = 0.0,
    dtravel: float = 0.0,
) -> None:
    """Put the rig at a state (rad, rad/s) and run ``mj_forward`` so every read-out matches it.

    Motor activations (with a motor lag) and ``ctrl`` are left as they are.
    """
    data.qpos[index.qpos["elevation"]] = eps
    data.qpos[index.qpos["pitch"]] = p
    data.qpos[index.qpos["travel"]] = travel
    data.qvel[index.qvel["elevation"]] = deps
    data.qvel[index.qvel["pitch"]] = dp
    data.qvel[index.qvel["travel"]] = dtravel
    mujoco.mj_forward(model, data)
