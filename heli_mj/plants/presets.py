r"""Rig presets: which helicopter the plants are built as (``--rig paper|quanser``).

A :class:`RigPreset` holds the plant's nominal parameters (a
:class:`~heli_mj_controllers.params.HeliParams`, the numbers the controllers may be designed
on), what the MuJoCo builder needs beyond them (the mass layout), the rig's
measurement and command hardware (encoder counts, amplifier limit, lab sample rate)
and where each number comes from. ``assets/README.md`` derives every number and
cites its source; ``The quanser preset`` there lists the disagreements between the
published figures and which were chosen.

============  ==============================================================
preset        rig
============  ==============================================================
``paper``     Table 2 of the paper: the arm balanced, the counterweight hanging
              below it, so gravity is eq. (1)'s ``-m_h g L_a sin(eps)``
              (``assets/heli3dof.xml``; the default, every result unchanged)
``quanser``   Quanser's compiled model of its 3-DOF helicopter: helicopter, arm and
              counterweight on the arm line, nose heavy as the lab's rig, so gravity
              is ``-g M_x cos(eps)`` with ``M_x > 0`` and the rig needs +7.4556 V
              per motor at level
============  ==============================================================

The gravity torque about the elevation axis of a rigid arm whose masses have the
moments :math:`\sum m x` along the arm and :math:`\sum m z` above it (arm frame, at
elevation 0) is

.. math::

    \tau_g(\varepsilon) = -g\Big(\sum m x\,\cos\varepsilon - \sum m z\,\sin\varepsilon\Big)
      = -g\,(m_h L_a \sin\varepsilon + M_x \cos\varepsilon),

written here with the pendulum moment ``m_h L_a`` (:attr:`HeliParams.m_h`, 0 on the
quanser rig) and the arm moment ``M_x`` (:attr:`RigPreset.arm_moment`, 0 on the
paper rig). The preset carries its encoder counts and command limit
(:meth:`RigPreset.sensor_settings`, :meth:`RigPreset.command_settings`) but a run
applies them only when its settings say so.

This module is a leaf: it imports only :mod:`heli_mj_controllers.params`, so that the
settings, both plants and the MuJoCo builder can import it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from heli_mj.actuation.thrust_map import ThrustTable
from heli_mj.errors import InputError
from heli_mj_controllers.params import NOMINAL, HeliParams

INCH = 0.0254  # m

#: The travel yoke's inertia about the travel axis, kg m^2 (``assets/heli3dof.xml``:
#: the ``travel`` body; it turns with the arm about the vertical and nothing else).
YOKE_IZZ = 0.00025
#: Own inertia per unit mass of the counterweight about its lateral and vertical axes,
#: m^2: the XML's cylinder r = 45 mm, h = 60 mm, (3 r^2 + h^2) / 12 and r^2 / 2.
CW_K2_LATERAL = 0.00080625
CW_K2_AXIAL = 0.0010125


class PresetError(ValueError, InputError):
    """An unknown preset, or a parameter a preset cannot take (one line)."""


@dataclass(frozen=True)
class ArmLayout:
    """Point masses on the arm line (Quanser's model of its rig), arm frame at elevation 0.

    The helicopter (both propeller assemblies, ``m_heli``) sits at ``x = L_a`` on the
    pitch axis, its motors at ``+-L_h``; the arm's own mass ``m_arm`` (the
    helicopter-side tube, bearings, wiring) is a point at ``x = L_a`` on the pitch axis
    too, so it adds to the elevation and travel inertias and to the arm moment but not
    to the pitch inertia or a pitch gravity torque; the counterweight ``m_cw`` sits at
    ``x = -L_w``. :func:`fit_arm` solves ``m_arm`` and ``m_cw`` from an inertia and a
    moment. The own inertias are not published either: ``heli_iyy`` (the helicopter
    about the arm's lateral axis: the motors sit on that axis, so only the body's
    extent along the arm counts; the paper rig's estimate) and the counterweight's,
    from the XML's cylinder.
    """

    m_heli: float  # kg, helicopter body with both propeller assemblies
    m_cw: float  # kg, counterweight
    L_w: float  # m, elevation axis to the counterweight
    heli_iyy: float = 0.002  # kg m^2, helicopter about the arm's lateral axis (estimate)
    m_arm: float = 0.0  # kg, the arm's own mass, a point on the pitch axis at L_a

    def moment(self, L_a: float) -> float:
        """sum m x along the arm, kg m (positive: nose heavy)."""
        return (self.m_heli + self.m_arm) * L_a - self.m_cw * self.L_w

    def point_inertia(self, L_a: float) -> float:
        """sum m x^2 along the arm, kg m^2: the point masses' elevation inertia at level."""
        return (self.m_heli + self.m_arm) * L_a**2 + self.m_cw * self.L_w**2


def fit_arm(m_heli: float, L_a: float, L_w: float, J_eps: float, M_x: float) -> ArmLayout:
    """The layout with the helicopter ``m_heli`` (kg) at ``L_a`` whose arm mass ``m_arm``
    (at ``L_a``) and counterweight ``m_cw`` (at ``L_w``, m) give the point-mass elevation
    inertia ``J_eps`` (kg m^2) and the arm moment ``M_x`` (kg m, positive: nose heavy)::

        (m_heli + m_arm) L_a^2 + m_cw L_w^2 = J_eps
        (m_heli + m_arm) L_a   - m_cw L_w   = M_x

    solved exactly: ``m_heli + m_arm = (J_eps + M_x L_w) / (L_a (L_a + L_w))``. Raises
    :class:`PresetError` (one line) when the lengths are not positive or the solution
    needs a negative arm mass or a counterweight of no mass.
    """
    if not all(math.isfinite(v) for v in (m_heli, L_a, L_w, J_eps, M_x)):
        raise PresetError(
            f"fit_arm: expected finite numbers, got m_heli={m_heli}, L_a={L_a}, "
            f"L_w={L_w}, J_eps={J_eps}, M_x={M_x}"
        )
    if L_a <= 0.0 or L_w <= 0.0:
        raise PresetError(f"fit_arm: L_a={L_a} m and L_w={L_w} m must be positive")
    front = (J_eps + M_x * L_w) / (L_a * (L_a + L_w))  # kg at L_a
    m_cw = (front * L_a - M_x) / L_w
    if front < m_heli or m_cw <= 0.0:
        raise PresetError(
            f"fit_arm: J_eps={J_eps} kg m^2 and M_x={M_x} kg m need {front:.6g} kg at L_a "
            f"(helicopter {m_heli} kg) and {m_cw:.6g} kg at L_w: no layout with a "
            f"non-negative arm mass and a counterweight"
        )
    return ArmLayout(m_heli=m_heli, m_cw=m_cw, L_w=L_w, m_arm=front - m_heli)


@dataclass(frozen=True)
class LumpedLayout:
    """The point masses of the Trento/LAAS benchmark (Brentari, Bosetti, Queinnec, Zaccarian
    2018, LAAS report 18040, Section II, Table II), kg and m: ``m1`` at (-l1, 0, -d1) and
    ``m2`` at (l2, 0, 0) in the arm frame, ``m3`` split in halves at (0, +-l3, -d2) in the
    helicopter frame (on the pitch axis at l2). ``m1 = (l2 / l1)(m2 + m3)`` balances the
    arm at level (:func:`balanced_lumped`)."""

    m1: float
    m2: float
    m3: float
    l1: float
    l2: float
    l3: float
    d1: float
    d2: float

    def pendulum_moment(self) -> float:
        """sum m (-z) at level, kg m: ``m1 d1 + m3 d2`` (the gravity torque is ``-g`` times
        it times ``sin(eps)`` at pitch 0)."""
        return self.m1 * self.d1 + self.m3 * self.d2

    def elevation_inertia(self) -> float:
        """About the elevation axis at pitch 0, kg m^2."""
        return (
            self.m1 * (self.l1**2 + self.d1**2)
            + self.m2 * self.l2**2
            + self.m3 * (self.l2**2 + self.d2**2)
        )

    def pitch_inertia(self) -> float:
        """About the pitch axis, kg m^2: ``m3 (l3^2 + d2^2)``."""
        return self.m3 * (self.l3**2 + self.d2**2)


def balanced_lumped(
    m2: float, m3: float, l1: float, l2: float, l3: float, d1: float, d2: float
) -> LumpedLayout:
    """The layout with ``m1 = (l2 / l1)(m2 + m3)`` (level at rest without thrust)."""
    return LumpedLayout(m1=l2 / l1 * (m2 + m3), m2=m2, m3=m3, l1=l1, l2=l2, l3=l3, d1=d1, d2=d2)


@dataclass(frozen=True)
class RigPreset:
    """One rig: its nominal model, its mass layout, its hardware and its sources."""

    name: str
    params: HeliParams
    """The nominal plant in eq. (1)'s terms (what ``heli-mj synth --rig NAME`` designs on)."""
    layout: ArmLayout | LumpedLayout | None
    """Masses on the arm line (or the Trento point masses); ``None``: the paper rig
    (counterweight hanging, solved)."""
    encoder_counts: tuple[int, int, int]
    """Counts per revolution, elevation, pitch, travel (0: exact)."""
    command_limit_V: float | None
    """The amplifier's output limit, V (``None``: no limit beyond ``u_max``)."""
    sample_rate_hz: float
    """The lab's control rate, Hz (information: runs keep their own ``dt_control``)."""
    fixed: tuple[str, ...]
    """HeliParams fields that follow from the layout (``plant_params`` cannot change them)."""
    about: str
    """One line: what the rig is and where its numbers come from."""
    effects: tuple[tuple[str, float], ...] = ()
    """The rig's own MuJoCo options (``heli_mj.plants.rig.Mismatch`` names and values):
    identified friction, drag torque, thrust map. A run's ``mismatch`` overrides them."""
    control_model: tuple[tuple[str, float], ...] = ()
    """The lumped coefficients of a reduced control model that the analytic plant of this
    rig is (``heli_mj.plants.control_model``); empty: eq. (1) with travel."""
    force_scale: float = 1.0
    """N of thrust per scaled unit of force, for rigs whose map is in scaled units."""
    thrust_table: ThrustTable | None = None
    """A measured voltage-to-thrust map of the motors as a table (a rig file's
    ``[thrust_table]``), in place of the linear or C1 map of :attr:`effects`."""

    def mismatch_defaults(self) -> dict[str, float]:
        """:attr:`effects` as a table."""
        return dict(self.effects)

    def control_model_terms(self) -> dict[str, Any] | None:
        """The fields of the analytic plant's :class:`heli_mj.plants.analytic.ControlModel`:
        the coefficients and this rig's thrust map (its effects); ``None``: eq. (1) with
        travel."""
        if not self.control_model:
            return None
        e = self.mismatch_defaults()
        return {
            **dict(self.control_model),
            "force_slope": self.params.K_f / self.force_scale,
            "knee": e.get("thrust_knee_V", 0.0),
            "knee_reverse": e.get("thrust_knee_reverse_V", 0.0),
            "reverse_ratio": e.get("thrust_reverse_ratio", 1.0),
            "table": self.thrust_table,
        }

    # -- the model -------------------------------------------------------------

    def plant_params(self, overrides: dict[str, float] | None = None) -> HeliParams:
        """The nominal parameters with ``overrides``; :class:`PresetError` for a fixed field."""
        overrides = dict(overrides or {})
        fixed = [k for k in overrides if k in self.fixed]
        if fixed:
            raise PresetError(
                f"{', '.join(fixed)}: the {self.name} rig's "
                f"{'inertia and geometry follow' if len(fixed) > 1 else 'value follows'} from "
                f"its masses (assets/README.md); it takes {', '.join(self.free)}"
            )
        return self.params.replace(**overrides) if overrides else self.params

    @property
    def free(self) -> tuple[str, ...]:
        """The HeliParams fields ``plant_params`` may change."""
        return tuple(k for k in self.params.to_dict() if k not in self.fixed)

    @property
    def arm_moment(self) -> float:
        """``M_x``, sum m x of the arm at elevation 0, kg m (0 on the paper rig and on a
        balanced lumped layout)."""
        if self.layout is None or isinstance(self.layout, LumpedLayout):
            return 0.0
        return self.layout.moment(self.params.L_a)

    def gravity_torque(self, eps: float, params: HeliParams | None = None) -> float:
        """Gravity torque on the elevation axis at rest, N m (module docstring)."""
        p = params or self.params
        return -p.g * (p.m_h * p.L_a * math.sin(eps) + self.arm_moment * math.cos(eps))

    def trim_voltage(self, eps: float = 0.0, params: HeliParams | None = None) -> float:
        """Input per motor, V, that holds the rig at ``eps`` with pitch 0 and at rest."""
        p = params or self.params
        return -self.gravity_torque(eps, p) / (2.0 * p.K_f * p.L_a)

    def inertias(self, params: HeliParams | None = None) -> dict[str, float]:
        """The layout's point-mass inertias at elevation = pitch = 0, kg m^2.

        ``J_eps = (m_heli + m_arm) L_a^2 + m_cw L_w^2``, ``J_p = m_heli L_h^2`` (the arm
        mass is on the pitch axis), ``J_travel = J_eps + J_p`` (the two motors at +-L_h:
        Quanser's ``2 m_f (L_a^2 + L_h^2)`` with ``m_f = m_heli / 2``). The paper rig:
        Table 2 (no travel inertia there).
        """
        p = params or self.params
        if self.layout is None:
            return {"J_eps": p.J_eps, "J_p": p.J_p}
        if isinstance(self.layout, LumpedLayout):
            lumped = self.layout
            J_travel = (
                YOKE_IZZ
                + lumped.m1 * lumped.l1**2
                + (lumped.m2 + lumped.m3) * lumped.l2**2
                + lumped.m3 * lumped.l3**2
            )
            return {
                "J_eps": lumped.elevation_inertia(),
                "J_p": lumped.pitch_inertia(),
                "J_travel": J_travel,
            }
        arm = self.layout
        J_eps = arm.point_inertia(p.L_a)
        J_p = arm.m_heli * p.L_h**2
        return {"J_eps": J_eps, "J_p": J_p, "J_travel": J_eps + J_p}

    def travel_inertia(self, params: HeliParams | None = None) -> tuple[float, float, float] | None:
        """``(J0, Jc, Js)`` of the travel inertia ``J0 + Jc cos 2eps + Js sin 2eps`` at pitch
        0, kg m^2, for :class:`heli_mj.plants.analytic.TravelModel`; ``None``: the paper
        rig's (the analytic plant's default, fitted to ``assets/heli3dof.xml``).

        Masses on the arm line at ``x_i`` with own inertias ``Ixx_i`` (along the arm) and
        ``Izz_i`` (up) give ``J(eps) = J_yoke + sum (m x^2 + Izz) cos^2 eps + Ixx sin^2 eps``,
        so ``J0 = J_yoke + sum (m x^2 + Izz + Ixx) / 2``, ``Jc = sum (m x^2 + Izz - Ixx) / 2``
        and ``Js = 0``.
        """
        if self.layout is None:
            return None
        p = params or self.params
        lay = self.layout
        if isinstance(lay, LumpedLayout):
            # Points at x_i, z_i (arm frame, pitch 0): r^2 = (x cos eps - z sin eps)^2 +
            # y^2, so J0 = J_yoke + sum (m (x^2 + z^2) / 2 + m y^2), Jc = sum m (x^2 - z^2) / 2,
            # Js = -sum m x z.
            pts = (
                (lay.m1, -lay.l1, 0.0, -lay.d1),
                (lay.m2, lay.l2, 0.0, 0.0),
                (lay.m3, lay.l2, lay.l3, -lay.d2),
            )
            J0 = YOKE_IZZ + sum(m * (x * x + z * z) / 2.0 + m * y * y for m, x, y, z in pts)
            Jc = sum(m * (x * x - z * z) / 2.0 for m, x, y, z in pts)
            Js = -sum(m * x * z for m, x, y, z in pts)
            return (J0, Jc, Js)
        # (m x^2, Ixx, Izz) of the helicopter (ixx = izz = J_p: motors at +-y), the arm's
        # point mass and the counterweight (a cylinder with its axis vertical).
        parts = (
            (lay.m_heli * p.L_a**2, p.J_p, p.J_p),
            (lay.m_arm * p.L_a**2, 0.0, 0.0),
            (lay.m_cw * lay.L_w**2, lay.m_cw * CW_K2_LATERAL, lay.m_cw * CW_K2_AXIAL),
        )
        J0 = YOKE_IZZ + sum(mx2 + ixx + izz for mx2, ixx, izz in parts) / 2.0
        Jc = sum(mx2 + izz - ixx for mx2, ixx, izz in parts) / 2.0
        return (J0, Jc, 0.0)

    # -- hardware (exposed, applied only where a run's settings ask) ------------

    def sensor_settings(self) -> dict[str, Any]:
        """The rig's encoders as a ``RunConfig.sensor`` table (``SensorSettings``)."""
        return {"encoder_counts": list(self.encoder_counts)}

    def command_settings(self) -> dict[str, Any]:
        """The amplifier's output limit as a ``RunConfig.command`` table (``CommandSettings``)."""
        return {"limit_V": self.command_limit_V}

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "params": self.params.to_dict(),
            "layout": None if self.layout is None else vars(self.layout).copy(),
            **({"effects": dict(self.effects)} if self.effects else {}),
            "arm_moment_kg_m": self.arm_moment,
            "trim_voltage_V": self.trim_voltage(),
            "encoder_counts": list(self.encoder_counts),
            "command_limit_V": self.command_limit_V,
            "sample_rate_hz": self.sample_rate_hz,
            "about": self.about,
        }


# ---------------------------------------------------------------------------
# The presets (assets/README.md, "The quanser preset", cites every number)
# ---------------------------------------------------------------------------

PAPER = RigPreset(
    name="paper",
    params=NOMINAL,
    layout=None,
    encoder_counts=(0, 0, 0),
    command_limit_V=None,
    sample_rate_hz=1000.0,
    fixed=(),
    about="Table 2 of Lan et al. (2017), u_max of Section 6; the rig of assets/heli3dof.xml",
)

#: Quanser's setup_heli_3d_configuration.m (the version with m_h = 1.15 kg, the only one
#: that reproduces Quanser's own linear model and trim voltage; assets/README.md): the
#: helicopter's and the counterweight's point masses, kg, and the lengths, m.
QUANSER_M_HELI, QUANSER_M_CW = 1.15, 1.87
QUANSER_L_A, QUANSER_L_H, QUANSER_L_W = 26.0 * INCH, 7.0 * INCH, 18.5 * INCH
#: Quanser's J_e = m_w L_w^2 + 2 m_f L_a^2 at the published masses, kg m^2 (0.914455).
QUANSER_J_EPS = QUANSER_M_CW * QUANSER_L_W**2 + QUANSER_M_HELI * QUANSER_L_A**2
#: Quanser's arm moment in magnitude, kg m (0.119253): its compiled trim Vo = +7.4556 V is
#: g |M_x| / (2 K_f L_a). The published point masses alone give it with the wrong sign
#: (tail heavy); the lab's rig is nose heavy (assets/README.md), so the preset takes it
#: positive and fits the arm's unpublished mass distribution to it (:func:`fit_arm`).
QUANSER_ARM_MOMENT = abs(QUANSER_M_HELI * QUANSER_L_A - QUANSER_M_CW * QUANSER_L_W)

#: The helicopter as published (1.15 kg at L_a), an arm mass at L_a (0.150 kg) and the
#: counterweight (1.573 kg at L_w) that keep Quanser's J_e and give +|M_x|.
QUANSER_LAYOUT = fit_arm(
    QUANSER_M_HELI, QUANSER_L_A, QUANSER_L_W, QUANSER_J_EPS, QUANSER_ARM_MOMENT
)


def _quanser_params() -> HeliParams:
    return HeliParams(
        J_eps=QUANSER_J_EPS,  # Quanser's J_e, 0.91445 (the layout's, to rounding)
        J_p=QUANSER_M_HELI * QUANSER_L_H**2,  # Quanser's J_p = 2 m_f L_h^2, 0.036355
        K_f=0.1188,  # "found experimentally" (Quanser's configuration file)
        m_h=0.0,  # no pendulum: every mass lies on the arm line
        L_a=QUANSER_L_A,
        L_h=QUANSER_L_H,
        g=9.81,
        u_max=24.0,  # amplifier output limit (VMAX_AMP)
        elev_limit_deg=31.75,  # the published 63.5 deg range, split evenly (see README)
        pitch_limit_deg=32.0,  # +-32 deg (product sheet)
    )


QUANSER = RigPreset(
    name="quanser",
    params=_quanser_params(),
    layout=QUANSER_LAYOUT,
    encoder_counts=(4096, 4096, 8192),
    command_limit_V=24.0,
    sample_rate_hz=500.0,
    fixed=("J_eps", "m_h", "L_a"),
    about="Quanser's published 3-DOF helicopter: configuration file (helicopter mass, arms, "
    "K_f, encoders, J_e), compiled model (trim +7.46 V: nose heavy; arm and "
    "counterweight masses fitted to it), lab set-up file (amplifier, rate), product "
    "sheet (ranges)",
)

# -- trento: the identified benchmark rig (Brentari, Bosetti, Queinnec, Zaccarian 2018,
#    "Benchmark model of Quanser's 3 DOF Helicopter", LAAS report 18040, HAL hal-01711135;
#    numbers of its parameters.mat, docs/rigs.md) ---------------------------------------

#: Table II / parameters.mat: lengths m, masses kg.
TRENTO_LAYOUT = balanced_lumped(
    m2=1.00337277, m3=0.77109008, l1=0.52, l2=0.65, l3=0.18, d1=0.192, d2=0.00285
)
#: Input scale c: N of thrust per scaled unit (parameters.mat ``input``). The benchmark's
#: scaled force is 1 at 10 V total; c f~ in N (not f~ / c) is what makes its mechanical
#: and control models agree statically (b~_e = l2 c / J_eps to 2 %, docs/rigs.md).
TRENTO_FORCE_SCALE = 1.2722661
#: Table I, the C1 thrust map of the total voltage: linear slopes (scaled units per V) and
#: knees (V); the quadratic coefficients p1 = p2 / (2 v_th) follow (0.0277778, -0.0120542).
TRENTO_P2_POS, TRENTO_V_SP = 0.111111, 2.0
TRENTO_P2_NEG, TRENTO_V_SN = 0.0241083, -1.0
#: Table II: joint viscous friction, N m s (per rad), and the drag torque per N, m.
TRENTO_R_LAMBDA, TRENTO_R_EPS, TRENTO_R_THETA = 0.25, 0.05, 0.0031
TRENTO_K_GF = -0.0676
#: Table I: the reduced control model's lumped coefficients (eq. 5).
TRENTO_CONTROL_MODEL = (
    ("c_l", 0.27372405),
    ("b_l", 0.25748517),
    ("a_e1", 2.35558829),
    ("a_e2", 0.79899417),
    ("c_e", 0.05373498),
    ("b_e", 0.56496232),
    ("a_t", 0.85866291),
    ("c_t", 0.04816904),
    ("b_t", 7.33999296),
)


def _trento_map() -> tuple[float, float, float, float]:
    from heli_mj.actuation.thrust_map import benchmark_map

    return benchmark_map(TRENTO_P2_POS, TRENTO_V_SP, TRENTO_P2_NEG, TRENTO_V_SN)


def _trento_params() -> HeliParams:
    """Eq. (1)'s terms of the benchmark rig: ``K_f`` the forward slope of the thrust map
    above its knee (c p2+ N per motor volt), the pendulum ``m_h L_a = m1 d1 + m3 d2``
    with ``L_a = l2``, the inertias at pitch 0."""
    lay = TRENTO_LAYOUT
    slope = _trento_map()[0]
    return HeliParams(
        J_eps=lay.elevation_inertia(),
        J_p=lay.pitch_inertia(),
        K_f=TRENTO_FORCE_SCALE * slope,
        m_h=lay.pendulum_moment() / lay.l2,
        L_a=lay.l2,
        L_h=lay.l3,
        g=9.81,
        u_max=12.0,
        elev_limit_deg=31.75,
        pitch_limit_deg=32.0,
    )


def _trento_effects() -> tuple[tuple[str, float], ...]:
    _, knee, knee_rev, ratio = _trento_map()
    return (
        ("travel_damping", TRENTO_R_LAMBDA),
        ("elev_damping", TRENTO_R_EPS),
        ("pitch_damping", TRENTO_R_THETA),
        ("drag_torque_front", TRENTO_K_GF),
        ("drag_torque_back", TRENTO_K_GF),
        ("thrust_knee_V", knee),
        ("thrust_knee_reverse_V", knee_rev),
        ("thrust_reverse_ratio", ratio),
    )


TRENTO = RigPreset(
    name="trento",
    params=_trento_params(),
    layout=TRENTO_LAYOUT,
    encoder_counts=(4189, 4189, 4189),
    command_limit_V=12.0,
    sample_rate_hz=1000.0,
    fixed=("J_eps", "J_p", "m_h", "L_a", "L_h"),
    about="The Trento/LAAS benchmark rig identified from a real Quanser 3-DOF helicopter "
    "(Brentari, Bosetti, Queinnec, Zaccarian 2018, LAAS report 18040): point masses, "
    "viscous friction, same-handed drag torque, C1 thrust map",
    effects=_trento_effects(),
    control_model=TRENTO_CONTROL_MODEL,
    force_scale=TRENTO_FORCE_SCALE,
)

PRESETS: dict[str, RigPreset] = {p.name: p for p in (PAPER, QUANSER, TRENTO)}
RIGS: tuple[str, ...] = tuple(PRESETS)


def get_preset(name: str | RigPreset) -> RigPreset:
    """The preset ``name``, or the rig of a rig file (a path ending in ``.toml``,
    :mod:`heli_mj.plants.rigfile`); :class:`PresetError` (one line) for an unknown name."""
    if isinstance(name, RigPreset):
        return name
    if isinstance(name, str) and name.endswith(".toml"):
        import os

        if _RIG_FILE_LOADER is None:  # heli_mj.plants/__init__ registers it
            raise PresetError(f"{name}: rig files need heli_mj.plants.rigfile")
        try:
            st = os.stat(name)
        except (OSError, ValueError):  # ValueError: a NUL in the name
            raise PresetError(f"{name!r}: rig file not found") from None
        return _rig_file_preset(name, st.st_mtime_ns, st.st_size, _RIG_FILE_LOADER)
    try:
        return PRESETS[name]
    except (KeyError, TypeError):
        raise PresetError(
            f"unknown rig {name!r}; expected one of {', '.join(RIGS)} or a rig file (.toml)"
        ) from None


_RIG_FILES: dict[tuple[str, int, int], RigPreset] = {}
_RIG_FILE_LOADER: Any = None


def register_rig_file_loader(load: Any) -> None:
    """``load(path) -> RigPreset`` reads rig files for :func:`get_preset`
    (:mod:`heli_mj.plants.rigfile` registers itself: it imports this module, not back)."""
    global _RIG_FILE_LOADER
    _RIG_FILE_LOADER = load


def _rig_file_preset(name: str, mtime_ns: int, size: int, load: Any) -> RigPreset:
    """A rig file's preset, read once per version of the file (settings look it up often)."""
    key = (name, mtime_ns, size)
    if key not in _RIG_FILES:
        _RIG_FILES[key] = load(name)
    return _RIG_FILES[key]


__all__ = [
    "ArmLayout",
    "LumpedLayout",
    "PAPER",
    "TRENTO",
    "balanced_lumped",
    "PRESETS",
    "PresetError",
    "QUANSER",
    "RIGS",
    "RigPreset",
    "fit_arm",
    "get_preset",
]
