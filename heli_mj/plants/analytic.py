r"""The analytic plant: the nonlinear model (1) with travel, integrated with fixed-step RK4.

Elevation and pitch follow eq. (1) of the paper; travel follows the standard
3-DOF helicopter equation (the thrust tilted by pitch turns the arm about the
vertical axis), driven by the other two axes and feeding nothing back into them:

.. math::

    J_\varepsilon \ddot\varepsilon &= K_f L_a \cos p\,(F_f + F_b) - m_h g L_a \sin\varepsilon
        - M_x g \cos\varepsilon + w_\varepsilon \\
    J_p \ddot p &= K_f L_h (F_f - F_b) + w_p \\
    \frac{d}{dt}\bigl(J_\lambda(\varepsilon) \dot\lambda\bigr) &=
        -K_f L_a \cos\varepsilon \sin p\,(F_f + F_b) + K_f L_h \sin\varepsilon\,(F_f - F_b)
        - b_\lambda \dot\lambda,
    \qquad J_\lambda(\varepsilon) = J_0 + J_c \cos 2\varepsilon + J_s \sin 2\varepsilon .

``M_x`` (kg m) is the arm's moment along the arm at elevation 0, the term eq. (1)
leaves out: 0 on the paper's balanced rig, ``sum m x`` on a rig whose masses lie on the
arm line (the ``quanser`` preset, :mod:`heli_mj.plants.presets`, where ``m_h`` of eq. (1)
is 0 and ``M_x = 0.119253`` kg m > 0: nose heavy, the term pulls the helicopter down);
``AnalyticPlant(arm_moment=...)`` sets it.

The sign follows the rig's axes (positive pitch tilts the thrust towards -y of the
arm, which turns the arm clockwise seen from above). The travel equation is Lagrange's
for the travel angle: the left side is the rate of the vertical angular momentum, so it
holds ``J_lambda'(eps) eps' lambda'`` (an arm that swings up turns faster, as a skater
pulling in her arms), and the torque holds the component of the pitch torque about the
vertical (the pitch axis is the arm, tilted by eps). Both were missing until issue 18:
without them travel on this plant ended at 48.8 deg against 18.3 deg on the MuJoCo rig
in the main job (``docs/tracking.md``). What is still left out: the rig's off-diagonal
inertia between travel and elevation/pitch and the pitch dependence of ``J_lambda``
(0.3 deg RMS of travel along the main job's rig trajectory), and travel acting back on
elevation and pitch (the centrifugal term), so eq. (1) stays the paper's
(``tests/test_physics.py`` checks the rest of the equation against the rig).
``J_lambda(eps)`` is the inertia of the arm about the travel axis: a
rigid arm turning about the elevation axis has exactly this form; :class:`TravelModel`
holds its three coefficients and the travel damping (defaults: the nominal rig,
``docs/tracking.md``).

Mechanical stops at +-elev_limit and +-pitch_limit are inelastic: when a step
carries an angle past its stop, the angle is put back on the stop and the
outward velocity is removed; the contact is recorded. Disturbances are the
paper's ``w_eps = 0.01 sin(10 t)``, ``w_p = 0.01 sin(5 t)`` (scaled by
``disturbance_scale``; :func:`heli_mj_controllers.model.disturbance_torques`), evaluated at the RK4 stages.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from heli_mj.actuation.thrust_map import (
    TABLE_BLOCK,
    TABLE_EXCLUDES_C1,
    ThrustTable,
    equivalent_voltage,
    table_voltage,
)
from heli_mj.plants.base import (
    ANALYTIC_STEP_S,
    Plant,
    PlantKernel,
    divergence_code,
    full_state,
    steps_per_period,
)
from heli_mj_controllers._jit import jit
from heli_mj_controllers.model import disturbance_torques
from heli_mj_controllers.params import NOMINAL, HeliParams

# Offsets of the packed float parameters of analytic_period.
# P_CM and after: the reduced control model of a rig that has one (0: eq. (1) with travel;
# heli_mj.plants.control_model): its nine coefficients and its thrust map.
(
    P_JEPS,
    P_JP,
    P_KF,
    P_MH,
    P_LA,
    P_LH,
    P_G,
    P_UMAX,
    P_ELIM,
    P_PLIM,
    P_DS,
    P_H,
    P_SUB,
    P_J0,
    P_JC,
    P_JS,
    P_BL,
    P_MX,
    P_CM,
    P_CL,
    P_BLAM,
    P_AE1,
    P_AE2,
    P_CE,
    P_BE,
    P_AT,
    P_CT,
    P_BT,
    P_FSLOPE,
    P_KNEE,
    P_KNEE_R,
    P_RATIO,
    P_TABLE,
) = range(33)
P_LEN = P_TABLE + TABLE_BLOCK
# P_TABLE: the control model's thrust map as a table (heli_mj.actuation.thrust_map), its
# point count first (0: the C1 map of P_KNEE .. P_RATIO).


@dataclass(frozen=True)
class TravelModel:
    """Travel inertia ``J0 + Jc cos 2eps + Js sin 2eps`` (kg m^2) and damping (N m s/rad).

    The defaults are the nominal rig's (``assets/heli3dof.xml``): its mass matrix at
    pitch 0 fits this form exactly in elevation (``tests/test_physics.py``).
    """

    J0: float = 0.4917212402
    Jc: float = 0.2393669286
    Js: float = -0.2212130029
    damping: float = 0.1

    def inertia(self, eps: float) -> float:
        return self.J0 + self.Jc * math.cos(2.0 * eps) + self.Js * math.sin(2.0 * eps)


NOMINAL_TRAVEL = TravelModel()


@dataclass(frozen=True)
class ControlModel:
    """The reduced "control model" of the Trento/LAAS benchmark (Brentari, Bosetti,
    Queinnec, Zaccarian 2018, eq. 5, Table I): lumped coefficients in 1/s and 1/s^2 per
    scaled unit of force, and the thrust map that makes the scaled forces
    (``force_slope`` scaled units per motor volt above the knee, :mod:`heli_mj.actuation.thrust_map`)::

        lambda'' = -c_l lambda' - b_l cos(eps) sin(theta) f~_s
        eps''    = -a_e1 sin(eps) - a_e2 sin(eps) cos(theta) - c_e eps' + b_e cos(theta) f~_s
        theta''  = -a_t cos(eps) sin(theta) - c_t theta' + b_t f~_d
    """

    c_l: float
    b_l: float
    a_e1: float
    a_e2: float
    c_e: float
    b_e: float
    a_t: float
    c_t: float
    b_t: float
    force_slope: float
    knee: float = 0.0
    knee_reverse: float = 0.0
    reverse_ratio: float = 1.0
    table: ThrustTable | None = None
    """A measured map in place of the C1 one (its knees then 0 and its ratio 1)."""


def apply_stops(x: np.ndarray, elev_limit: float, pitch_limit: float) -> tuple[bool, bool]:
    """Project ``x`` (in place) onto the stops; return (elevation contact, pitch contact)."""
    ce = cp = False
    if x[0] >= elev_limit:
        x[0] = elev_limit
        x[2] = min(x[2], 0.0)
        ce = True
    elif x[0] <= -elev_limit:
        x[0] = -elev_limit
        x[2] = max(x[2], 0.0)
        ce = True
    if x[1] >= pitch_limit:
        x[1] = pitch_limit
        x[3] = min(x[3], 0.0)
        cp = True
    elif x[1] <= -pitch_limit:
        x[1] = -pitch_limit
        x[3] = max(x[3], 0.0)
        cp = True
    return ce, cp


apply_stops = jit(apply_stops)


def accelerations(
    eps: float,
    p: float,
    eps_rate: float,
    lam_rate: float,
    u0: float,
    u1: float,
    t: float,
    pf: np.ndarray,
) -> tuple[float, float, float]:
    """``(eps'', p'', lambda'')`` of the model above, with the paper's disturbance.

    ``eps_rate`` enters travel alone (the ``J_lambda'(eps) eps' lambda'`` term); elevation
    and pitch are eq. (1) and do not depend on it.
    """
    ds = pf[P_DS]
    w0, w1 = disturbance_torques(t, ds)
    K_f, L_a = pf[P_KF], pf[P_LA]
    # M_x = 0 (the paper's rig) subtracts an exact 0.0: the same numbers bit for bit.
    a_eps = (
        K_f * L_a * math.cos(p) * (u0 + u1)
        - pf[P_MH] * pf[P_G] * L_a * math.sin(eps)
        - pf[P_MX] * pf[P_G] * math.cos(eps)
        + w0
    ) / pf[P_JEPS]
    a_p = (K_f * pf[P_LH] * (u0 - u1) + w1) / pf[P_JP]
    c2, s2 = math.cos(2.0 * eps), math.sin(2.0 * eps)
    J_lam = pf[P_J0] + pf[P_JC] * c2 + pf[P_JS] * s2
    dJ_lam = 2.0 * (pf[P_JS] * c2 - pf[P_JC] * s2)  # d J_lambda / d eps
    torque = (
        -K_f * L_a * math.cos(eps) * math.sin(p) * (u0 + u1)
        + K_f * pf[P_LH] * math.sin(eps) * (u0 - u1)
        - pf[P_BL] * lam_rate
    )
    a_lam = (torque - dJ_lam * eps_rate * lam_rate) / J_lam
    return a_eps, a_p, a_lam


accelerations = jit(accelerations)


def control_model_accelerations(
    eps: float,
    p: float,
    eps_rate: float,
    p_rate: float,
    lam_rate: float,
    fs: float,
    fd: float,
    t: float,
    pf: np.ndarray,
) -> tuple[float, float, float]:
    """``(eps'', p'', lambda'')`` of the benchmark's reduced control model (Brentari et al.
    2018, eq. 5) with the scaled forces ``fs = f~1 + f~2``, ``fd = f~1 - f~2`` and the
    paper's disturbance torques over the rig's inertias."""
    ds = pf[P_DS]
    w_eps, w_p = disturbance_torques(t, ds)
    w0 = w_eps / pf[P_JEPS]
    w1 = w_p / pf[P_JP]
    a_eps = (
        -pf[P_AE1] * math.sin(eps)
        - pf[P_AE2] * math.sin(eps) * math.cos(p)
        - pf[P_CE] * eps_rate
        + pf[P_BE] * math.cos(p) * fs
        + w0
    )
    a_p = -pf[P_AT] * math.cos(eps) * math.sin(p) - pf[P_CT] * p_rate + pf[P_BT] * fd + w1
    a_lam = -pf[P_CL] * lam_rate - pf[P_BLAM] * math.cos(eps) * math.sin(p) * fs
    return a_eps, a_p, a_lam


control_model_accelerations = jit(control_model_accelerations)


def _accelerations(
    eps: float,
    p: float,
    eps_rate: float,
    p_rate: float,
    lam_rate: float,
    ua: float,
    ub: float,
    fs: float,
    fd: float,
    t: float,
    pf: np.ndarray,
) -> tuple[float, float, float]:
    """The model of ``pf``: eq. (1) with travel, or a rig's reduced control model."""
    if pf[P_CM] != 0.0:
        return control_model_accelerations(eps, p, eps_rate, p_rate, lam_rate, fs, fd, t, pf)
    return accelerations(eps, p, eps_rate, lam_rate, ua, ub, t, pf)


_accelerations = jit(_accelerations)


def analytic_period(
    t: float,
    v: np.ndarray,
    x: np.ndarray,
    pf: np.ndarray,
    stops: bool,
    x_next: np.ndarray,
    u_out: np.ndarray,
    contact: np.ndarray,
) -> int:
    """One control period from ``x`` with ``v`` held: RK4 substeps, stops, saturation.

    Writes the state at the end of the period into ``x_next``, the saturated input into
    ``u_out`` and the stop contact during the period into ``contact``; returns 0 (the
    divergence rules are the loop's, :func:`~heli_mj.plants.base.divergence_code`).
    """
    umax = pf[P_UMAX]
    ua = min(max(v[0], -umax), umax)
    ub = min(max(v[1], -umax), umax)
    u_out[0] = ua
    u_out[1] = ub
    h = pf[P_H]
    fs = 0.0
    fd = 0.0
    if pf[P_CM] != 0.0:  # the scaled forces of the control model, held over the period
        if pf[P_TABLE] != 0.0:
            fa = pf[P_FSLOPE] * table_voltage(ua, pf, P_TABLE)
            fb = pf[P_FSLOPE] * table_voltage(ub, pf, P_TABLE)
        else:
            fa = pf[P_FSLOPE] * equivalent_voltage(ua, pf[P_KNEE], pf[P_KNEE_R], pf[P_RATIO])
            fb = pf[P_FSLOPE] * equivalent_voltage(ub, pf[P_KNEE], pf[P_KNEE_R], pf[P_RATIO])
        fs = fa + fb
        fd = fa - fb
    for i in range(6):
        x_next[i] = x[i]
    c0 = False
    c1 = False
    for sidx in range(int(pf[P_SUB])):
        ts = t + sidx * h
        e0, e1, e2, e3, e4, e5 = x_next[0], x_next[1], x_next[2], x_next[3], x_next[4], x_next[5]
        a2, a3, a5 = _accelerations(e0, e1, e2, e3, e5, ua, ub, fs, fd, ts, pf)
        k20, k21, k25 = e2 + 0.5 * h * a2, e3 + 0.5 * h * a3, e5 + 0.5 * h * a5
        b2, b3, b5 = _accelerations(
            e0 + 0.5 * h * e2, e1 + 0.5 * h * e3, k20, k21, k25, ua, ub, fs, fd, ts + 0.5 * h, pf
        )
        k30, k31, k35 = e2 + 0.5 * h * b2, e3 + 0.5 * h * b3, e5 + 0.5 * h * b5
        c2, c3, c5 = _accelerations(
            e0 + 0.5 * h * k20, e1 + 0.5 * h * k21, k30, k31, k35, ua, ub, fs, fd, ts + 0.5 * h, pf
        )
        k40, k41, k45 = e2 + h * c2, e3 + h * c3, e5 + h * c5
        d2, d3, d5 = _accelerations(
            e0 + h * k30, e1 + h * k31, k40, k41, k45, ua, ub, fs, fd, ts + h, pf
        )
        x_next[0] = e0 + (h / 6.0) * (e2 + 2.0 * k20 + 2.0 * k30 + k40)
        x_next[1] = e1 + (h / 6.0) * (e3 + 2.0 * k21 + 2.0 * k31 + k41)
        x_next[2] = e2 + (h / 6.0) * (a2 + 2.0 * b2 + 2.0 * c2 + d2)
        x_next[3] = e3 + (h / 6.0) * (a3 + 2.0 * b3 + 2.0 * c3 + d3)
        x_next[4] = e4 + (h / 6.0) * (e5 + 2.0 * k25 + 2.0 * k35 + k45)
        x_next[5] = e5 + (h / 6.0) * (a5 + 2.0 * b5 + 2.0 * c5 + d5)
        if stops:
            ce, cp = apply_stops(x_next, pf[P_ELIM], pf[P_PLIM])
            c0 = c0 or ce
            c1 = c1 or cp
    contact[0] = c0
    contact[1] = c1
    return 0


analytic_period = jit(analytic_period)


def pack_params(
    params: HeliParams,
    travel: TravelModel,
    dt: float,
    substeps: int,
    disturbance_scale: float,
    arm_moment: float = 0.0,
    control_model: ControlModel | None = None,
) -> np.ndarray:
    pf = np.zeros(P_LEN)
    pf[[P_JEPS, P_JP, P_KF, P_MH, P_LA, P_LH, P_G]] = (
        params.J_eps,
        params.J_p,
        params.K_f,
        params.m_h,
        params.L_a,
        params.L_h,
        params.g,
    )
    pf[P_UMAX], pf[P_ELIM], pf[P_PLIM] = params.u_max, params.elev_limit, params.pitch_limit
    pf[P_DS], pf[P_H], pf[P_SUB] = disturbance_scale, dt, substeps
    pf[P_J0], pf[P_JC], pf[P_JS], pf[P_BL] = travel.J0, travel.Jc, travel.Js, travel.damping
    pf[P_MX] = arm_moment
    if control_model is not None:
        cm = control_model
        pf[P_CM] = 1.0
        pf[[P_CL, P_BLAM, P_AE1, P_AE2, P_CE, P_BE, P_AT, P_CT, P_BT]] = (
            cm.c_l,
            cm.b_l,
            cm.a_e1,
            cm.a_e2,
            cm.c_e,
            cm.b_e,
            cm.a_t,
            cm.c_t,
            cm.b_t,
        )
        pf[[P_FSLOPE, P_KNEE, P_KNEE_R, P_RATIO]] = (
            cm.force_slope,
            cm.knee,
            cm.knee_reverse,
            cm.reverse_ratio,
        )
        if cm.table is not None:
            if (cm.knee, cm.knee_reverse, cm.reverse_ratio) != (0.0, 0.0, 1.0):
                raise ValueError(TABLE_EXCLUDES_C1)
            pf[P_TABLE:] = cm.table.packed()
    return pf


def _placeholders() -> tuple:
    """MuJoCo arguments of the loop that the analytic plant does not use (typed alike)."""
    from heli_mj.plants.mujoco_rig import mujoco_placeholders

    return mujoco_placeholders()


class AnalyticPlant:
    """Eq. (1) and travel with RK4, saturation, disturbances and stops (module docstring)."""

    name = "analytic"
    extra_signals: dict[str, tuple[int, ...]] = {}

    def __init__(
        self,
        params: HeliParams = NOMINAL,
        dt_control: float = 1e-3,
        dt: float = ANALYTIC_STEP_S,
        disturbance_scale: float = 1.0,
        stops: bool = True,
        travel: TravelModel = NOMINAL_TRAVEL,
        arm_moment: float = 0.0,
        control_model: ControlModel | None = None,
    ) -> None:
        substeps = steps_per_period(dt_control, dt)
        self.params = params
        self.travel = travel
        self.dt_control = float(dt_control)
        self.dt = float(dt)
        self.substeps = substeps
        self.disturbance_scale = float(disturbance_scale)
        self.stops = stops
        self.arm_moment = float(arm_moment)
        self.control_model = control_model
        self.pf = pack_params(
            params,
            travel,
            self.dt,
            self.substeps,
            self.disturbance_scale,
            self.arm_moment,
            control_model,
        )
        self.x = np.zeros(6)
        self._x_next = np.zeros(6)
        self._u = np.zeros(2)
        self._contact = np.zeros(2, dtype=np.bool_)
        self._mj: tuple | None = None

    def reset(self, x0: np.ndarray) -> None:
        self.x = full_state(x0)
        self._u = np.zeros(2)
        self._contact = np.zeros(2, dtype=np.bool_)
        if self.stops:
            ce, cp = apply_stops(self.x, self.params.elev_limit, self.params.pitch_limit)
            self._contact[:] = (ce, cp)

    def state(self) -> np.ndarray:
        return self.x.copy()

    def kernel(self) -> PlantKernel:
        if self._mj is None:
            self._mj = _placeholders()
        return PlantKernel(False, self.pf, self.x, self.stops, self._mj)

    def step(self, t: float, v: np.ndarray) -> None:
        """Advance one control period with ``v`` held (the loop's own period function)."""
        analytic_period(
            float(t),
            np.ascontiguousarray(v, dtype=np.float64),
            self.x,
            self.pf,
            self.stops,
            self._x_next,
            self._u,
            self._contact,
        )
        self.x, self._x_next = self._x_next, self.x

    def applied(self) -> np.ndarray:
        return self._u.copy()

    def contact(self) -> np.ndarray:
        return self._contact.copy()

    def diverged(self) -> str | None:
        from heli_mj.plants.base import divergence_reason

        return divergence_reason(divergence_code(self.x, 0.0, 0.0, self.stops))

    def extras(self) -> dict[str, np.ndarray]:
        return {}


if TYPE_CHECKING:  # mypy checks here that the class is a Plant

    def _is_plant(plant: AnalyticPlant) -> Plant:
        return plant
