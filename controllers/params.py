"""Physical parameters of the Quanser 3-DOF helicopter (Table 2 of the paper).

State, input and fault vectors used throughout heli-mj:

=====  ==========  ===========================  ================  ======
index  symbol      meaning                      MuJoCo name       unit
=====  ==========  ===========================  ================  ======
x[0]   epsilon     elevation angle              joint elevation   rad
x[1]   p           pitch angle                  joint pitch       rad
x[2]   epsilon'    elevation rate               joint elevation   rad/s
x[3]   p'          pitch rate                   joint pitch       rad/s
u[0]   F_f         front motor voltage          actuator front    V
u[1]   F_b         back motor voltage           actuator back     V
f[0]   f_01        composite fault, front       --                V
f[1]   f_02        composite fault, back        --                V
=====  ==========  ===========================  ================  ======

Positive pitch is produced by ``F_f > F_b``; positive elevation by ``F_f + F_b > 0``.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Annotated

from pydantic.dataclasses import dataclass

from heli_mj_controllers.validation import FINITE, STRICT_DATACLASS, bounds, one_line_errors


@one_line_errors(ValueError)
@dataclass(frozen=True, config=STRICT_DATACLASS)
class HeliParams:
    """Table 2 of the paper, plus the limits of Section 6.

    Derived quantities (b1, b2, Lipschitz constant) are properties so that no
    default is repeated anywhere else. Every field is a strictly positive finite
    number below a physical bound, except ``m_h``, which may be 0 (validated on
    construction, one line naming the field otherwise; a boolean is not a number).

    ``m_h`` is the mass of eq. (1)'s gravity term ``-m_h g L_a sin(eps)``: a pendulum
    moment ``m_h L_a`` below the elevation axis. On the paper's rig it is the
    helicopter's mass; a rig whose masses all lie on the arm line (the ``quanser``
    preset, :mod:`heli_mj.plants.presets`) has no such term, ``m_h = 0``, and a
    ``cos(eps)`` gravity torque instead, which eq. (1) leaves out.
    """

    J_eps: Annotated[float, bounds(0.0, 100.0, lo_open=True, unit="kg m^2"), FINITE] = 0.91
    """Moment of inertia about the elevation axis."""
    J_p: Annotated[float, bounds(0.0, 10.0, lo_open=True, unit="kg m^2"), FINITE] = 0.0364
    """Moment of inertia about the pitch axis."""
    K_f: Annotated[float, bounds(0.0, 100.0, lo_open=True, unit="N/V"), FINITE] = 0.5
    """Propeller force-thrust constant."""
    m_h: Annotated[float, bounds(0.0, 100.0, unit="kg"), FINITE] = 1.01
    """Pendulum mass of eq. (1)'s gravity term (0 on a rig whose masses lie on the arm line)."""
    L_a: Annotated[float, bounds(0.0, 10.0, lo_open=True, unit="m"), FINITE] = 0.66
    """Distance from the travel axis to the helicopter body."""
    L_h: Annotated[float, bounds(0.0, 10.0, lo_open=True, unit="m"), FINITE] = 0.177
    """Distance from the pitch axis to each motor."""
    g: Annotated[float, bounds(0.0, 100.0, lo_open=True, unit="m/s^2"), FINITE] = 9.81
    """Gravity."""
    u_max: Annotated[float, bounds(0.0, 1000.0, lo_open=True, unit="V"), FINITE] = 12.0
    """Motor voltage limit (+-)."""
    elev_limit_deg: Annotated[
        float, bounds(0.0, 90.0, lo_open=True, hi_open=True, unit="deg"), FINITE
    ] = 31.75
    """Mechanical stop of the elevation axis (+-), deg."""
    pitch_limit_deg: Annotated[
        float, bounds(0.0, 90.0, lo_open=True, hi_open=True, unit="deg"), FINITE
    ] = 32.0
    """Mechanical stop of the pitch axis (+-), deg."""

    @property
    def b1(self) -> float:
        """Elevation input gain K_f L_a / J_eps, 1/(V s^2)."""
        return self.K_f * self.L_a / self.J_eps

    @property
    def b2(self) -> float:
        """Pitch input gain K_f L_h / J_p, 1/(V s^2)."""
        return self.K_f * self.L_h / self.J_p

    @property
    def gravity_gain(self) -> float:
        """m_h g L_a / J_eps, 1/s^2: g1(x) = -gravity_gain * sin(x1)."""
        return self.m_h * self.g * self.L_a / self.J_eps

    @property
    def lipschitz(self) -> float:
        """Lipschitz constant L_f of g(x) (Remark 2), 1/s^2."""
        return self.gravity_gain

    @property
    def elev_limit(self) -> float:
        """Elevation stop, rad."""
        return math.radians(self.elev_limit_deg)

    @property
    def pitch_limit(self) -> float:
        """Pitch stop, rad."""
        return math.radians(self.pitch_limit_deg)

    def replace(self, **changes: float) -> HeliParams:
        """A copy with some fields changed (unknown names raise ``TypeError``)."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, float]:
        return dataclasses.asdict(self)


NOMINAL = HeliParams()

# Section 6: initial state [eps, p, eps', p'] (rad, rad/s).
INITIAL_STATE_DEG = (30.0, 18.0, 0.0, 0.0)


def initial_state() -> tuple[float, float, float, float]:
    """The paper's initial state, eps(0) = 30 deg, p(0) = 18 deg, at rest (rad, rad/s)."""
    e, p, de, dp = INITIAL_STATE_DEG
    return (math.radians(e), math.radians(p), math.radians(de), math.radians(dp))
