"""The rig, told to a controller: :class:`RigInfo`, what a factory ``make(params, Ts, rig)`` gets.

A controller ported from a lab handout needs numbers that the design model
:class:`~heli_mj_controllers.params.HeliParams` does not carry: the trim voltage of a
nose-heavy rig, its arm moment, the travel inertia, the joint damping, the encoder
resolution. :class:`RigInfo` holds them, with units in every name, built from the run's
preset (:mod:`heli_mj.plants.presets`) and settings (:func:`describe_rig`).

It describes the *nominal* rig, what a lab knows from its data sheet: a run's
``mismatch`` (the model error a study varies, ``heli_mj.plants.rig.Mismatch``) and its
faults stay hidden from the controller, as they are on a real rig.

The rig's own effects (a preset's identified thrust map, friction and damping, or a rig
file's) are what the lab knows, so they are told: :attr:`RigInfo.thrust` is the rig's map
(linear, C1 or a table), :attr:`RigInfo.friction_Nm` and
:attr:`RigInfo.damping_Nms_per_rad` its joints'. New effects slot in as fields with
defaults; a controller that ignores them keeps working.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any, TypeVar

from heli_mj.actuation.thrust_map import ThrustTable, equivalent_voltage
from heli_mj_controllers.params import HeliParams

#: The three joints, in the order of every per-joint tuple below.
JOINTS = ("elevation", "pitch", "travel")


@dataclass(frozen=True)
class ThrustMap:
    """Thrust of one motor, N, as a function of its applied voltage ``v``, V.

    ``kind = "linear"``: ``F = K_f_N_per_V * v`` on both motors (the paper's and
    Quanser's model; negative volts push down). ``kind = "c1"``: the benchmark's C1
    piecewise map, ``F = K_f_N_per_V * q(v)`` with the knees ``knee_V``,
    ``knee_reverse_V`` and the reverse slope ratio ``reverse_ratio``
    (:mod:`heli_mj.actuation.thrust_map`). ``kind = "table"``: a measured map, ``F =
    K_f_N_per_V * q(v)`` with ``q`` interpolated in ``table``
    (:class:`~heli_mj.actuation.thrust_map.ThrustTable`). ``kind = "polynomial"``: per
    motor (front, back) ``F = sum c_i v^i`` (N, from i = 0) in ``coefficients``.
    ``K_f_N_per_V`` is the slope of the linear part (above the knee, for ``c1``), the one a
    linear design may use; ``scale`` is the rig's own ``thrust_scale``.
    """

    K_f_N_per_V: float
    kind: str = "linear"
    coefficients: tuple[tuple[float, ...], tuple[float, ...]] | None = None
    knee_V: float = 0.0
    knee_reverse_V: float = 0.0
    reverse_ratio: float = 1.0
    table: ThrustTable | None = None
    scale: float = 1.0

    def thrust_N(self, v_V: float, motor: int = 0) -> float:
        """The thrust of ``motor`` (0 front, 1 back) at ``v_V`` volts, N."""
        if self.coefficients is not None:
            return sum(c * v_V**i for i, c in enumerate(self.coefficients[motor]))
        if self.table is not None:
            q = self.table.equivalent_voltage(v_V)
        else:
            q = float(
                equivalent_voltage(float(v_V), self.knee_V, self.knee_reverse_V, self.reverse_ratio)
            )
        return self.scale * self.K_f_N_per_V * q


@dataclass(frozen=True)
class RigInfo:
    """The rig a controller drives (module docstring); every number in SI units.

    Angles follow ``docs/controllers.md`` ("Conventions"): ``x = [eps, p, eps', p',
    lambda, lambda']``, input ``u = [front, back]`` volts.
    """

    preset: str
    """The rig preset's name (``--rig``): ``paper``, ``quanser``, ..."""
    plant: str
    """The plant the run simulates: ``mujoco`` or ``analytic``."""
    params: HeliParams
    """The design model's parameters (the same object as the factory's ``params``)."""
    Ts_s: float
    """The control period, s (the factory's ``Ts``)."""
    trim_voltage_V: float
    """Voltage per motor that holds the rig level (eps = p = 0) at rest, V (0 on the paper rig)."""
    arm_moment_kg_m: float
    """``M_x``: sum of m x along the arm at elevation 0, kg m (positive: nose heavy; 0 on
    the paper rig, whose gravity is eq. (1)'s ``-m_h g L_a sin(eps)`` alone)."""
    J_eps_kg_m2: float
    """Inertia about the elevation axis, kg m^2."""
    J_p_kg_m2: float
    """Inertia about the pitch axis, kg m^2."""
    travel_inertia_kg_m2: tuple[float, float, float]
    """``(J0, Jc, Js)`` of the travel inertia ``J_lambda(eps) = J0 + Jc cos 2eps + Js sin 2eps``
    at pitch 0, kg m^2 (:meth:`J_lambda`)."""
    damping_Nms_per_rad: tuple[float, float, float]
    """Viscous damping of the elevation, pitch and travel joints, N m s/rad."""
    u_max_V: float
    """Motor voltage limit, V: the plant saturates each motor's input at +-u_max."""
    thrust: ThrustMap
    """Volts to newtons, per motor."""
    encoder_counts: tuple[int, int, int]
    """Counts per revolution the run's sensor chain quantises elevation, pitch, travel to
    (0: exact; :meth:`encoder_resolution_rad`)."""
    rig_encoder_counts: tuple[int, int, int]
    """The preset's encoders (what the lab's rig has; a run applies them when asked)."""
    command_limit_V: float | None
    """The run's command limit (DAC/amplifier), V; ``None``: none beyond ``u_max_V``."""
    lab_sample_rate_hz: float
    """The lab's control rate for this rig, Hz (information; runs keep ``Ts_s``)."""
    friction_Nm: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Dry (Coulomb) friction of the elevation, pitch and travel joints, N m."""
    gravity_m_s2: float = field(default=9.81)
    """Gravity, m/s^2."""

    def J_lambda(self, eps: float) -> float:
        """Travel inertia at elevation ``eps`` (rad) and pitch 0, kg m^2."""
        J0, Jc, Js = self.travel_inertia_kg_m2
        return J0 + Jc * math.cos(2.0 * eps) + Js * math.sin(2.0 * eps)

    def gravity_torque_Nm(self, eps: float) -> float:
        """Gravity torque on the elevation axis at rest, N m:
        ``-g (m_h L_a sin eps + M_x cos eps)``."""
        p = self.params
        return -self.gravity_m_s2 * (
            p.m_h * p.L_a * math.sin(eps) + self.arm_moment_kg_m * math.cos(eps)
        )

    def trim_at_V(self, eps: float) -> float:
        """Voltage per motor that holds the rig at elevation ``eps`` (rad), pitch 0, V."""
        p = self.params
        return -self.gravity_torque_Nm(eps) / (2.0 * self.thrust.K_f_N_per_V * p.L_a)

    def encoder_resolution_rad(self) -> tuple[float, float, float]:
        """One count of each encoder of the run, rad (0.0: exact)."""
        e, p, t = (0.0 if c == 0 else 2.0 * math.pi / c for c in self.encoder_counts)
        return (e, p, t)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready (``config.json``, logs)."""
        return {
            "preset": self.preset,
            "plant": self.plant,
            "params": self.params.to_dict(),
            "Ts_s": self.Ts_s,
            "trim_voltage_V": self.trim_voltage_V,
            "arm_moment_kg_m": self.arm_moment_kg_m,
            "J_eps_kg_m2": self.J_eps_kg_m2,
            "J_p_kg_m2": self.J_p_kg_m2,
            "travel_inertia_kg_m2": list(self.travel_inertia_kg_m2),
            "damping_Nms_per_rad": list(self.damping_Nms_per_rad),
            "friction_Nm": list(self.friction_Nm),
            "u_max_V": self.u_max_V,
            "thrust": {
                "kind": self.thrust.kind,
                "K_f_N_per_V": self.thrust.K_f_N_per_V,
                "coefficients": self.thrust.coefficients,
                "knee_V": self.thrust.knee_V,
                "knee_reverse_V": self.thrust.knee_reverse_V,
                "reverse_ratio": self.thrust.reverse_ratio,
                "table": None
                if self.thrust.table is None
                else {
                    "voltage_V": list(self.thrust.table.voltage_V),
                    "equivalent_V": list(self.thrust.table.equivalent_V),
                },
                "scale": self.thrust.scale,
            },
            "encoder_counts": list(self.encoder_counts),
            "rig_encoder_counts": list(self.rig_encoder_counts),
            "command_limit_V": self.command_limit_V,
            "lab_sample_rate_hz": self.lab_sample_rate_hz,
            "gravity_m_s2": self.gravity_m_s2,
        }


def describe_rig(
    preset: Any,
    params: HeliParams,
    Ts: float,
    *,
    plant: str = "mujoco",
    encoder_counts: tuple[int, int, int] = (0, 0, 0),
    command_limit_V: float | None = None,
) -> RigInfo:
    """The :class:`RigInfo` of ``preset`` (a :class:`~heli_mj.plants.presets.RigPreset` or its
    name) with the design parameters ``params``, the control period ``Ts`` and the run's
    hardware settings (the encoders its sensor chain applies, its command limit).

    Numbers a preset does not state take the nominal MuJoCo rig's (``assets/heli3dof.xml``):
    the travel inertia fitted to its mass matrix, its joint damping. A preset that adds an
    effect (a thrust map, friction) hands it over through the optional attributes
    ``thrust_map``, ``joint_damping`` and ``joint_friction``.
    """
    from heli_mj.plants.analytic import NOMINAL_TRAVEL
    from heli_mj.plants.presets import get_preset
    from heli_mj.plants.rig import effective_mismatch

    preset = get_preset(preset)
    travel = preset.travel_inertia(params)
    if travel is None:
        travel = (NOMINAL_TRAVEL.J0, NOMINAL_TRAVEL.Jc, NOMINAL_TRAVEL.Js)
    own = effective_mismatch(preset)  # the rig's own effects, without a run's mismatch
    damping = (own.elev_damping, own.pitch_damping, own.travel_damping)
    friction = (own.elev_friction, own.pitch_friction, own.travel_friction)
    kind = "linear"
    if preset.thrust_table is not None:
        kind = "table"
    elif not own.thrust_map_linear:
        kind = "c1"
    thrust = ThrustMap(
        K_f_N_per_V=params.K_f,
        kind=kind,
        knee_V=own.thrust_knee_V,
        knee_reverse_V=own.thrust_knee_reverse_V,
        reverse_ratio=own.thrust_reverse_ratio,
        table=preset.thrust_table,
        scale=own.thrust_scale,
    )
    return RigInfo(
        preset=preset.name,
        plant=plant,
        params=params,
        Ts_s=float(Ts),
        trim_voltage_V=preset.trim_voltage(0.0, params),
        arm_moment_kg_m=preset.arm_moment,
        J_eps_kg_m2=params.J_eps,
        J_p_kg_m2=params.J_p,
        travel_inertia_kg_m2=_per_joint(float, travel),
        damping_Nms_per_rad=_per_joint(float, damping),
        u_max_V=params.u_max,
        thrust=thrust,
        encoder_counts=_per_joint(int, encoder_counts),
        rig_encoder_counts=_per_joint(int, preset.encoder_counts),
        command_limit_V=command_limit_V,
        lab_sample_rate_hz=preset.sample_rate_hz,
        friction_Nm=_per_joint(float, friction),
        gravity_m_s2=params.g,
    )


T = TypeVar("T")


def _per_joint(kind: Callable[[Any], T], values: Iterable[Any]) -> tuple[T, T, T]:
    """Three values, one per joint, each converted by ``kind`` (``float`` or ``int``)."""
    a, b, c = values
    return (kind(a), kind(b), kind(c))


__all__ = ["JOINTS", "RigInfo", "ThrustMap", "describe_rig"]
