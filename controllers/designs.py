"""The three designs of Section 6 behind the public controller interface.

Every controller is digital: it samples the measured output every ``Ts`` seconds
(1 kHz by default) and its command is held until the next sample (zero-order
hold). The interface (``docs/controllers.md``) is the one every controller on the
rig implements, these included::

    controller.Ts                       # s, sample time
    controller.reset()                  # before a run
    u0 = controller.step(t, y, r)       # y: measured output, r: reference; u0: (2,) V
    controller.signal_shapes            # optional: {name: shape} of named internal signals
    controller.signals()                # optional: their values after the last step
    controller.kernel()                 # optional: (compiled tick, constants, state)

``y`` is ``[eps, p, eps', p', lambda, lambda']`` as the sensor chain delivers it (the
paper's designs read the first four), ``r`` the reference in the same order (zero
for the paper's regulation task).

Designs:

- ``integrated``: NUIO + adaptive SMC with gains from Theorem 4 (single-step LMI).
- ``separated``: the same structure with the observer from Theorem 2 and ``Kx``
  from Theorem 3, designed apart.
- ``nominal``: our reading of the paper's "nominal control design (without FE/FTC
  and the state observer and controller are designed separately)": observer-based
  state feedback ``u0 = -Kx xhat`` with ``xhat`` from the same observer, no fault
  estimate fed back (``Kf = 0``) and no switching term. With ``--gains corrected``
  it uses the separated gains; with ``--gains paper`` the printed (integrated)
  ``Kx`` and observer, since the paper prints no other gains.

One controller sample is :func:`ftc_tick`, a pure function of a packed constant
array and a state array; :class:`FTCController` calls it, and heli-mj's compiled
loop calls the very same function, so both give the same numbers bit for bit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, get_args

import numpy as np

from heli_mj_controllers._jit import jit
from heli_mj_controllers.gains import Gains
from heli_mj_controllers.nuio import NUIO, nuio_estimate, nuio_update
from heli_mj_controllers.params import NOMINAL, HeliParams
from heli_mj_controllers.smc import eta_update, smc_law

DesignName = Literal["nominal", "separated", "integrated"]
"""A design's name (the paper's three, Sec. 5)."""
DESIGNS: tuple[DesignName, ...] = get_args(DesignName)

# Offsets in the packed constants of ftc_tick.
C_PHI, C_GAM, C_G, C_N, C_L, C_H, C_KX, C_N1 = 0, 36, 72, 84, 120, 144, 168, 176
C_VARPHI, C_EPS, C_THETA0, C_SIGMA, C_GG, C_TS, C_COMP, C_SWITCH = (
    184,
    185,
    186,
    187,
    188,
    189,
    190,
    191,
)
# Tracking (docs/tracking.md): b1, the travel loop's switch, inertia, gains, pitch limit,
# the smallest thrust it divides by.
C_B1, C_TRAVEL, C_JLAM, C_KLAM, C_DLAM, C_SINPLIM, C_UMIN, C_KFLA = (
    192,
    193,
    194,
    195,
    196,
    197,
    198,
    199,
)
C_LEN = 200
# Controller state: z(6) eta(1), then scratch: xbar_hat(6) drive(6) z_next(6) s(2) e(4).
S_Z, S_ETA, S_XB, S_DRIVE, S_ZNEXT, S_S, S_E, S_LEN = 0, 6, 7, 13, 19, 25, 27, 31
#: Named signals of the FE/FTC designs, in the order of the ``sig`` array of ftc_tick.
SIGNAL_SHAPES: dict[str, tuple[int, ...]] = {
    "xhat": (4,),
    "fhat": (2,),
    "s": (2,),
    "eta_hat": (),
    "pitch_ref": (),
}
N_SIGNALS = 10


def ftc_tick(
    t: float,
    y: np.ndarray,
    r: np.ndarray,
    c: np.ndarray,
    st: np.ndarray,
    u_out: np.ndarray,
    sig: np.ndarray,
) -> None:
    """One sample of NUIO (eq. 9) + adaptive SMC (eqs. 13-17) at time ``t``.

    Args:
        t: Sample time, s (unused by the time-invariant law).
        y: Measured output (>= 4 entries; the first four are read).
        r: Reference ``[eps_r, p_r, eps_r', p_r', lambda_r, lambda_r']`` (zero: the paper's
            regulation, bit for bit the paper's law).
        c: Packed constants (offsets ``C_*``, see :meth:`FTCController.constants`).
        st: State ``z``, ``eta_hat`` and scratch (offsets ``S_*``); updated in place.
        u_out: (2,) the command ``u0``, V.
        sig: (10,) the signals xhat(4), fhat(2), s(2), eta_hat after this sample, and the
            pitch reference the law tracked (the travel loop's, when it is on).
    """
    Phi = c[C_PHI:C_GAM]  # flat row-major views (see heli_mj_controllers.nuio)
    Gam = c[C_GAM:C_G]
    G = c[C_G:C_N]
    N = c[C_N:C_L]
    L = c[C_L:C_H]
    H = c[C_H:C_KX]
    Kx = c[C_KX:C_N1]
    N1 = c[C_N1:C_VARPHI]
    z = st[S_Z:S_ETA]
    xb = st[S_XB:S_DRIVE]
    s = st[S_S:S_E]
    e = st[S_E:S_LEN]
    switching = c[C_SWITCH] != 0.0
    nuio_estimate(z, y, H, xb)
    eta = st[S_ETA]
    # The error system of a reference (docs/tracking.md): the law acts on xhat - r, the
    # travel loop (when on) turns the travel error into the pitch reference, and the
    # gravity at the reference elevation is fed forward on both motors.
    p_ref, dp_ref = r[1], r[3]
    if c[C_TRAVEL] != 0.0:
        p_ref = travel_pitch_reference(
            y[0],
            y[4],
            y[5],
            r[4],
            r[5],
            c[C_GG],
            c[C_B1],
            c[C_KFLA],
            c[C_JLAM],
            c[C_KLAM],
            c[C_DLAM],
            c[C_SINPLIM],
            c[C_UMIN],
        )
        dp_ref = 0.0
    e[0] = xb[0] - r[0]
    e[1] = xb[1] - p_ref
    e[2] = xb[2] - r[2]
    e[3] = xb[3] - dp_ref
    smc_law(
        e,
        xb[4:],
        eta,
        Kx,
        N1,
        c[C_VARPHI],
        c[C_EPS],
        c[C_THETA0],
        c[C_COMP] != 0.0,
        switching,
        u_out,
        s,
    )
    if r[0] != 0.0:
        ff = gravity_feedforward(r[0], p_ref, c[C_GG], c[C_B1])
        u_out[0] += ff
        u_out[1] += ff
    z_next = st[S_ZNEXT:S_S]
    nuio_update(z, y, u_out, xb, Phi, Gam, G, N, L, c[C_GG], st[S_DRIVE:S_ZNEXT], z_next)
    for i in range(6):
        z[i] = z_next[i]
    if switching:
        st[S_ETA] = eta_update(eta, s, c[C_SIGMA], c[C_TS])
    for i in range(6):
        sig[i] = xb[i]
    sig[6] = s[0]
    sig[7] = s[1]
    sig[8] = st[S_ETA]
    sig[9] = p_ref


@jit
def gravity_feedforward(eps_r: float, p_r: float, gravity_gain: float, b1: float) -> float:
    """The input on each motor that holds elevation ``eps_r`` against gravity (eq. (1)):
    ``2 b1 cos(p_r) u = gravity_gain sin(eps_r)``."""
    return gravity_gain * math.sin(eps_r) / (2.0 * b1 * math.cos(p_r))


@jit
def travel_pitch_reference(
    eps: float,
    lam: float,
    dlam: float,
    lam_r: float,
    dlam_r: float,
    gravity_gain: float,
    b1: float,
    kf_la: float,
    J_lam: float,
    k_lam: float,
    d_lam: float,
    sin_plim: float,
    u_min: float,
) -> float:
    """The pitch that turns the travel error into the travel acceleration a PD asks for.

    Travel obeys ``J_lam lambda'' = -K_f L_a cos(eps) sin(p) U`` with ``U = u1 + u2`` the
    total thrust, about ``gravity_gain sin(eps) / b1`` near trim. Asking
    ``lambda'' = k (lambda_r - lambda) + d (lambda_r' - lambda')`` gives
    ``sin p = -J_lam lambda'' / (K_f L_a cos(eps) U)``, limited to ``+-sin_plim`` (the
    pitch stays inside its stops). Below ``u_min`` of thrust the loop lets go (pitch
    reference 0): near level the paper's balanced rig needs no thrust, and travel cannot
    be steered there.
    """
    thrust = gravity_gain * abs(math.sin(eps)) / b1
    if thrust < u_min:
        return 0.0
    acc = k_lam * (lam_r - lam) + d_lam * (dlam_r - dlam)
    sp = -J_lam * acc / (kf_la * math.cos(eps) * thrust)
    if sp > sin_plim:
        sp = sin_plim
    elif sp < -sin_plim:
        sp = -sin_plim
    return math.asin(sp)


@dataclass(frozen=True)
class TravelLoop:
    """The travel outer loop of the built-in designs (docs/tracking.md).

    Attributes:
        J_lam: Travel inertia the loop assumes, kg m^2 (the nominal rig at level).
        omega: Bandwidth of the travel loop, rad/s (the pitch loop is about 4x faster).
        zeta: Its damping ratio.
        pitch_limit_deg: The largest pitch reference, deg (inside the 32 deg stops).
        u_min: The smallest total thrust the loop divides by, V.
    """

    J_lam: float = 0.731
    omega: float = 0.8
    zeta: float = 0.9
    pitch_limit_deg: float = 20.0
    u_min: float = 1.0


ftc_tick = jit(ftc_tick)


class FTCController:
    """NUIO (eq. 9) + adaptive SMC (eqs. 13-17), sampled at ``Ts`` (see the module docstring).

    ``travel_loop``: a :class:`TravelLoop` to steer travel through the pitch reference
    (tracking of a travel reference); None (the default, the paper's task) leaves travel
    free and tracks elevation and pitch references only.
    """

    signal_shapes = SIGNAL_SHAPES

    def __init__(
        self,
        gains: Gains,
        design_params: HeliParams = NOMINAL,
        Ts: float = 1e-3,
        *,
        fault_compensation: bool = True,
        switching: bool = True,
        eta0: float = 0.0,
        name: str = "ftc",
        travel_loop: TravelLoop | None = None,
    ) -> None:
        if eta0 < 0.0:
            raise ValueError(f"eta_hat(0) must be >= 0 (eq. 17), got {eta0!r}")
        self.gains = gains
        self.design_params = design_params
        self.Ts = float(Ts)
        self.fault_compensation = fault_compensation
        self.switching = switching
        self.eta0 = float(eta0)
        self.name = name
        self.travel_loop = travel_loop
        #: without a travel loop the design leaves travel free (the paper's task): a
        #: spinning travel is then the task's, not a divergence (heli_mj.plants.base)
        self.travel_free = travel_loop is None
        self.observer = NUIO(gains, design_params.gravity_gain, self.Ts)
        self._c = self.constants()
        self._st = np.zeros(S_LEN)
        self._u = np.zeros(2)
        self._sig = np.zeros(N_SIGNALS)
        self.reset()

    def constants(self) -> np.ndarray:
        """The packed constants of :func:`ftc_tick` (offsets ``C_*``)."""
        g, obs = self.gains, self.observer
        c = np.zeros(C_LEN)
        c[C_PHI:C_GAM] = obs.Phi.ravel()
        c[C_GAM:C_G] = obs.Gam.ravel()
        c[C_G:C_N] = g.G.ravel()
        c[C_N:C_L] = g.N.ravel()
        c[C_L:C_H] = g.L.ravel()
        c[C_H:C_KX] = g.H.ravel()
        c[C_KX:C_N1] = g.Kx.ravel()
        c[C_N1:C_VARPHI] = g.N1.ravel()
        c[C_VARPHI], c[C_EPS], c[C_THETA0], c[C_SIGMA] = g.varphi, g.epsilon, g.theta0, g.sigma
        c[C_GG], c[C_TS] = obs.gravity_gain, self.Ts
        c[C_COMP], c[C_SWITCH] = float(self.fault_compensation), float(self.switching)
        p = self.design_params
        c[C_B1], c[C_KFLA] = p.b1, p.K_f * p.L_a
        tl = self.travel_loop
        if tl is not None:
            c[C_TRAVEL], c[C_JLAM] = 1.0, tl.J_lam
            c[C_KLAM], c[C_DLAM] = tl.omega**2, 2.0 * tl.zeta * tl.omega
            c[C_SINPLIM], c[C_UMIN] = math.sin(math.radians(tl.pitch_limit_deg)), tl.u_min
        return c

    def initial_state(self) -> np.ndarray:
        """The state array of :func:`ftc_tick` at t = 0: z(0) = 0 (Section 6), eta(0) = eta0."""
        st = np.zeros(S_LEN)
        st[S_ETA] = self.eta0
        return st

    def kernel(self) -> tuple:
        """The compiled fast path: ``(ftc_tick, constants, initial state)``.

        A loop that runs it leaves this object's own state untouched.
        """
        return ftc_tick, self._c.copy(), self.initial_state()

    def reset(self) -> None:
        self._st[:] = self.initial_state()
        self._sig[:] = 0.0
        self._sig[8] = self.eta0
        self._u[:] = 0.0

    def step(self, t: float, y: np.ndarray, r: np.ndarray | None = None) -> np.ndarray:
        """Sample ``y`` at time ``t``; return the command held until the next sample."""
        y = np.ascontiguousarray(y, dtype=np.float64)
        r = np.zeros(6) if r is None else np.ascontiguousarray(r, dtype=np.float64)
        ftc_tick(float(t), y, r, self._c, self._st, self._u, self._sig)
        return self._u.copy()

    def signals(self) -> dict[str, np.ndarray]:
        """The named signals after the last step (views: copy to keep)."""
        s = self._sig
        return {
            "xhat": s[0:4],
            "fhat": s[4:6],
            "s": s[6:8],
            "eta_hat": s[8:9].reshape(()),
            "pitch_ref": s[9:10].reshape(()),
        }

    # Read-outs of the last step, by name (the paper's symbols).
    @property
    def xhat(self) -> np.ndarray:
        return self._sig[0:4].copy()

    @property
    def fhat(self) -> np.ndarray:
        return self._sig[4:6].copy()

    @property
    def s(self) -> np.ndarray:
        return self._sig[6:8].copy()

    @property
    def eta_hat(self) -> float:
        return float(self._sig[8])


def make_controller(
    design: str,
    gains: Gains,
    design_params: HeliParams = NOMINAL,
    Ts: float = 1e-3,
    travel_loop: TravelLoop | None = None,
) -> FTCController:
    """The controller of ``design`` (one of :data:`DESIGNS`) with ``gains``."""
    if design not in DESIGNS:
        raise ValueError(f"unknown design {design!r}; expected one of {', '.join(DESIGNS)}")
    if design == "nominal":
        return FTCController(
            gains,
            design_params,
            Ts,
            fault_compensation=False,
            switching=False,
            name=design,
            travel_loop=travel_loop,
        )
    return FTCController(gains, design_params, Ts, name=design, travel_loop=travel_loop)
