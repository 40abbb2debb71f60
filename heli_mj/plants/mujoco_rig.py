"""The MuJoCo plant: the whole rig of ``assets/heli3dof.xml`` behind the plant interface.

- The control period must be a whole number of physics steps (a ``ValueError``
  says so otherwise); defaults: physics 0.5 ms, control 1 kHz.
- The fault acts between the controller and the actuator: ``data.ctrl = u0 + fa``
  and MuJoCo clamps it to ``ctrlrange`` itself; the applied input is the clamped
  command in volts, ``extra["actuator_force"]`` the thrust MuJoCo applied (N),
  which lags the command when the motor-lag mismatch is on.
- The paper's disturbance torques act on the elevation and pitch joints through
  ``qfrc_applied``, held over each control period like the command (10 rad/s at
  1 kHz: a negligible hold).
- One period is :func:`mujoco_period`: set ``ctrl`` and the disturbance, call
  MuJoCo's own ``mj_step`` (the C function, through ctypes, so that compiled code
  calls it directly) once per physics step, read the state, the stops and the
  warnings. MuJoCo warnings (bad qacc, instability) end the run as ``diverged``.
- Contact with a stop is read from the ``jointlimitfrc`` sensors once per control
  period (after ``mj_step`` they hold the state before its last physics step).
- ``extra["actuator_force"]`` is the thrust in N: MuJoCo's ``actuator_force`` is the
  clamped (and, with motor lag, filtered) command in volts times the unit gain, and
  the gear (``K_f`` along the rotor axis) turns it into newtons.
"""

from __future__ import annotations

import ctypes
import functools
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import mujoco
import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic

from heli_mj.actuation.thrust_map import (
    TABLE_BLOCK,
    TABLE_EXCLUDES_C1,
    equivalent_voltage,
    table_voltage,
)
from heli_mj.plants.base import (
    Plant,
    PlantKernel,
    divergence_code,
    divergence_reason,
    full_state,
    steps_per_period,
)
from heli_mj.plants.presets import PAPER, RigPreset
from heli_mj_controllers._jit import disabled as jit_disabled
from heli_mj_controllers._jit import jit
from heli_mj_controllers.model import disturbance_torques
from heli_mj_controllers.params import NOMINAL, HeliParams

# Offsets of the float parameters of mujoco_period.
# Q_MAP: 1 when the thrust map is the C1 map (heli_mj.actuation.thrust_map), its knees
# and reverse slope ratio after it; 2 when it is a table, packed from Q_TABLE on
# (ThrustTable.packed, TABLE_BLOCK floats).
(
    Q_DS,
    Q_SUB,
    Q_LO0,
    Q_HI0,
    Q_LO1,
    Q_HI1,
    Q_GAIN0,
    Q_GAIN1,
    Q_MAP,
    Q_KNEE,
    Q_KNEE_R,
    Q_RATIO,
    Q_TABLE,
) = range(13)
Q_LEN = Q_TABLE + TABLE_BLOCK
# Integer indices: qpos elevation, pitch, travel; qvel elevation, pitch, travel;
# actuator front, back; sensordata elevation limit, pitch limit.
I_QE, I_QP, I_QT, I_VE, I_VP, I_VT, I_AF, I_AB, I_LE, I_LP, I_LEN = range(11)
EXTRA_SIGNALS: dict[str, tuple[int, ...]] = {"actuator_force": (2,), "limit_force": (2,)}


@functools.cache
def mj_step_c() -> int:
    """The address of MuJoCo's C ``mj_step(const mjModel*, mjData*)``.

    The library is the one the ``mujoco`` package loaded (the same file is the same
    library), so the model and data addresses of the Python objects are valid for it.
    """
    lib = ctypes.CDLL(str(_libmujoco()))
    address = ctypes.cast(lib.mj_step, ctypes.c_void_p).value
    if address is None:  # pragma: no cover - a loaded library has its symbols
        raise RuntimeError(f"{_libmujoco()} has no mj_step")
    return int(address)


def _mj_step_intrinsic(typingctx, fn, m, d):
    """``((void (*)(void*, void*)) fn)(m, d)`` from compiled code (all three are addresses)."""

    def codegen(context, builder, signature, args):
        ptr = ir.IntType(8).as_pointer()
        fnty = ir.FunctionType(ir.VoidType(), [ptr, ptr])
        f = builder.inttoptr(args[0], fnty.as_pointer())
        builder.call(f, [builder.inttoptr(args[1], ptr), builder.inttoptr(args[2], ptr)])
        return context.get_dummy_value()

    return types.void(types.int64, types.int64, types.int64), codegen


_MJ_STEP_TYPE = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p)


def _mj_step_ctypes(fn: int, m: int, d: int) -> None:
    """The same call as the intrinsic above, through ctypes."""
    _MJ_STEP_TYPE(int(fn))(int(m), int(d))


_call_mj_step: Callable[[int, int, int], None]
if jit_disabled():  # NUMBA_DISABLE_JIT=1: the period functions run as Python, and so does this
    _call_mj_step = _mj_step_ctypes
else:
    # numba types an intrinsic's call with its typing context as the first argument,
    # which compiled callers never pass
    _call_mj_step = intrinsic(_mj_step_intrinsic)  # type: ignore[assignment]


def _libmujoco() -> Path:
    folder = Path(mujoco.__file__).parent
    found = sorted(folder.glob("libmujoco.so*")) + sorted(folder.glob("libmujoco*.dylib"))
    if not found:
        raise RuntimeError(f"libmujoco not found beside the mujoco package in {folder}")
    return found[0]


def mujoco_placeholders() -> tuple:
    """``(arrays, warnings, indices)`` of the MuJoCo side of the loop, typed alike, for
    plants without MuJoCo."""
    arrays = (np.zeros(6), np.zeros(6), np.zeros(2), np.zeros(6), np.zeros(2), np.zeros(2))
    return arrays, np.zeros(16, dtype=np.int32)[::2], np.zeros(I_LEN, dtype=np.int64)


def mujoco_before(
    t: float,
    v: np.ndarray,
    ctrl: np.ndarray,
    qfrc: np.ndarray,
    ix: np.ndarray,
    pf: np.ndarray,
    u_out: np.ndarray,
) -> None:
    """What a period sets before MuJoCo steps: ``ctrl = v``, the disturbance torques, and
    the applied (clamped) input into ``u_out``."""
    u_out[0] = min(max(v[0], pf[Q_LO0]), pf[Q_HI0])
    u_out[1] = min(max(v[1], pf[Q_LO1]), pf[Q_HI1])
    if pf[Q_MAP] == 1.0:  # the equivalent voltage of the clamped input (MuJoCo's clamp: a no-op)
        ctrl[ix[I_AF]] = equivalent_voltage(u_out[0], pf[Q_KNEE], pf[Q_KNEE_R], pf[Q_RATIO])
        ctrl[ix[I_AB]] = equivalent_voltage(u_out[1], pf[Q_KNEE], pf[Q_KNEE_R], pf[Q_RATIO])
    elif pf[Q_MAP] == 2.0:
        ctrl[ix[I_AF]] = table_voltage(u_out[0], pf, Q_TABLE)
        ctrl[ix[I_AB]] = table_voltage(u_out[1], pf, Q_TABLE)
    else:
        ctrl[ix[I_AF]] = v[0]
        ctrl[ix[I_AB]] = v[1]
    ds = pf[Q_DS]
    w_eps, w_p = disturbance_torques(t, ds)
    qfrc[ix[I_VE]] = w_eps
    qfrc[ix[I_VP]] = w_p


mujoco_before = jit(mujoco_before)


def mujoco_after(
    qpos: np.ndarray,
    qvel: np.ndarray,
    sdata: np.ndarray,
    actf: np.ndarray,
    warn: np.ndarray,
    ix: np.ndarray,
    pf: np.ndarray,
    x_next: np.ndarray,
    contact: np.ndarray,
    extra: np.ndarray,
) -> int:
    """What a period reads after MuJoCo stepped: the state, the stops, the rig's signals.

    Returns 0, or ``MUJOCO_WARNING + i`` when MuJoCo raised warning ``i``.
    """
    x_next[0] = qpos[ix[I_QE]]
    x_next[1] = qpos[ix[I_QP]]
    x_next[2] = qvel[ix[I_VE]]
    x_next[3] = qvel[ix[I_VP]]
    x_next[4] = qpos[ix[I_QT]]
    x_next[5] = qvel[ix[I_VT]]
    le = sdata[ix[I_LE]]
    lp = sdata[ix[I_LP]]
    contact[0] = le != 0.0
    contact[1] = lp != 0.0
    extra[0] = actf[ix[I_AF]] * pf[Q_GAIN0]
    extra[1] = actf[ix[I_AB]] * pf[Q_GAIN1]
    extra[2] = le
    extra[3] = lp
    for i in range(warn.shape[0]):
        if warn[i] > 0:
            return 10 + i
    return 0


mujoco_after = jit(mujoco_after)


def mujoco_period(
    t: float,
    v: np.ndarray,
    step: int,
    m_addr: int,
    d_addr: int,
    qpos: np.ndarray,
    qvel: np.ndarray,
    ctrl: np.ndarray,
    qfrc: np.ndarray,
    sdata: np.ndarray,
    actf: np.ndarray,
    warn: np.ndarray,
    ix: np.ndarray,
    pf: np.ndarray,
    x_next: np.ndarray,
    u_out: np.ndarray,
    contact: np.ndarray,
    extra: np.ndarray,
) -> int:
    """One control period of the rig with ``v`` held (see the module docstring):
    :func:`mujoco_before`, MuJoCo's ``mj_step`` once per physics step, :func:`mujoco_after`.
    """
    mujoco_before(t, v, ctrl, qfrc, ix, pf, u_out)
    for _ in range(int(pf[Q_SUB])):
        _call_mj_step(step, m_addr, d_addr)
    return mujoco_after(qpos, qvel, sdata, actf, warn, ix, pf, x_next, contact, extra)


mujoco_period = jit(mujoco_period)


class MujocoPlant:
    """The rig in MuJoCo (see the module docstring)."""

    name = "mujoco"
    extra_signals = EXTRA_SIGNALS

    def __init__(
        self,
        params: HeliParams = NOMINAL,
        *,
        mismatch: Any = None,
        dt_control: float = 1e-3,
        timestep: float | None = None,
        disturbance_scale: float = 1.0,
        model: mujoco.MjModel | None = None,
        preset: RigPreset | str = PAPER,
    ) -> None:
        from heli_mj.plants.rig import build_model, effective_mismatch

        mm = effective_mismatch(preset, mismatch)
        if model is None:
            model = build_model(params, mm, timestep=timestep, preset=preset)
        self.model = model
        self.data = mujoco.MjData(model)
        self.params = params
        h = float(model.opt.timestep)
        substeps = steps_per_period(dt_control, h, "physics")
        self.dt_control = float(dt_control)
        self.h = h
        self.substeps = substeps
        self.disturbance_scale = float(disturbance_scale)
        j = {name: model.joint(name) for name in ("travel", "elevation", "pitch")}
        self.qadr = {name: int(jt.qposadr[0]) for name, jt in j.items()}
        self.vadr = {name: int(jt.dofadr[0]) for name, jt in j.items()}
        self.act = np.array([model.actuator("front").id, model.actuator("back").id])
        self.ctrlrange = model.actuator_ctrlrange[self.act].copy()
        self.limit_sensors = [
            self._sensor_slice(f"{name}_limit_force") for name in ("elevation", "pitch")
        ]
        self.thrust_gain = model.actuator_gear[self.act, 2].copy()  # N per unit actuator force
        self.ix = np.array(
            [
                self.qadr["elevation"],
                self.qadr["pitch"],
                self.qadr["travel"],
                self.vadr["elevation"],
                self.vadr["pitch"],
                self.vadr["travel"],
                self.act[0],
                self.act[1],
                self.limit_sensors[0],
                self.limit_sensors[1],
            ],
            dtype=np.int64,
        )
        pf = np.zeros(Q_LEN)
        pf[Q_DS], pf[Q_SUB] = self.disturbance_scale, self.substeps
        pf[Q_LO0], pf[Q_HI0] = self.ctrlrange[0]
        pf[Q_LO1], pf[Q_HI1] = self.ctrlrange[1]
        pf[Q_GAIN0], pf[Q_GAIN1] = self.thrust_gain
        from heli_mj.plants.presets import get_preset

        table = get_preset(preset).thrust_table
        if table is not None:
            if not mm.thrust_map_linear:
                raise ValueError(TABLE_EXCLUDES_C1)
            pf[Q_MAP] = 2.0
            pf[Q_TABLE:] = table.packed()
        elif not mm.thrust_map_linear:
            pf[Q_MAP] = 1.0
            pf[Q_KNEE], pf[Q_KNEE_R] = mm.thrust_knee_V, mm.thrust_knee_reverse_V
            pf[Q_RATIO] = mm.thrust_reverse_ratio
        self.pf = pf
        self.x = np.zeros(6)
        self._x_next = np.zeros(6)
        self._u = np.zeros(2)
        self._contact = np.zeros(2, dtype=np.bool_)
        self._extra = np.zeros(4)
        self._code = 0

    def _sensor_slice(self, name: str) -> int:
        try:
            s = self.model.sensor(name)
        except KeyError:
            raise ValueError(f"the rig has no sensor named {name!r}") from None
        return int(s.adr[0])

    def reset(self, x0: np.ndarray) -> None:
        m, d = self.model, self.data
        x0 = full_state(x0)
        mujoco.mj_resetData(m, d)
        for i, (name, arr, adr) in enumerate(
            (
                ("elevation", d.qpos, self.qadr),
                ("pitch", d.qpos, self.qadr),
                ("elevation", d.qvel, self.vadr),
                ("pitch", d.qvel, self.vadr),
                ("travel", d.qpos, self.qadr),
                ("travel", d.qvel, self.vadr),
            )
        ):
            arr[adr[name]] = x0[i]
        mujoco.mj_forward(m, d)
        self.x[:] = x0
        self._u[:] = 0.0
        self._contact[:] = self._limit_active()
        self._code = 0

    def state(self) -> np.ndarray:
        return self.x.copy()

    def _limit_active(self) -> np.ndarray:
        sd = self.data.sensordata
        return np.array([sd[a] != 0.0 for a in self.limit_sensors], dtype=bool)

    def kernel(self) -> PlantKernel:
        d = self.data
        arrays = (d.qpos, d.qvel, d.ctrl, d.qfrc_applied, d.sensordata, d.actuator_force)
        return PlantKernel(
            True,
            self.pf,
            self.x,
            True,
            (arrays, d.warning.number, self.ix),
            (mj_step_c(), self.model._address, d._address),
        )

    def step(self, t: float, v: np.ndarray) -> None:
        """Advance one control period with ``v`` held (the loop's own period function)."""
        d = self.data
        self._code = mujoco_period(
            float(t),
            np.ascontiguousarray(v, dtype=np.float64),
            mj_step_c(),
            self.model._address,
            d._address,
            d.qpos,
            d.qvel,
            d.ctrl,
            d.qfrc_applied,
            d.sensordata,
            d.actuator_force,
            d.warning.number,
            self.ix,
            self.pf,
            self._x_next,
            self._u,
            self._contact,
            self._extra,
        )
        self.x[:] = self._x_next

    def applied(self) -> np.ndarray:
        return self._u.copy()

    def contact(self) -> np.ndarray:
        return self._contact.copy()

    def diverged(self) -> str | None:
        return divergence_reason(self._code or divergence_code(self.x, 0.0, 0.0, True))

    def extras(self) -> dict[str, np.ndarray]:
        return {"actuator_force": self._extra[0:2].copy(), "limit_force": self._extra[2:4].copy()}


if TYPE_CHECKING:  # mypy checks here that the class is a Plant

    def _is_plant(plant: MujocoPlant) -> Plant:
        return plant
