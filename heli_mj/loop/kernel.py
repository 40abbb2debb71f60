"""The closed loop of one block of control periods: its one definition.

Per control period ``k`` (``t = k Ts``), :func:`run_block` does::

    observe(...)        # y = sensor chain(x), r = reference(t)
    ctrl(t, y, r, ...)  # the controller: u_ctrl (and its named signals)
    actuate(...)        # u0 = command path(u_ctrl), v = faults(t, u0), plant period, record

Every stage is a pure, compiled function of arrays (:mod:`heli_mj.sensing.chain`,
:mod:`heli_mj.tasks.reference`, :mod:`heli_mj.actuation.command`,
:func:`heli_mj_controllers.faults.apply_fault_table`, the plants' period functions).
:func:`run_block` runs in two ways, from the same source:

- **compiled** (:func:`compiled_run_block`): numba compiles it whole, with the
  controller passed as a compiled function of the signature :data:`TICK`; the
  built-in designs' :func:`heli_mj_controllers.designs.ftc_tick` is one. MuJoCo's ``mj_step``
  is called from compiled code through ctypes, so a period never returns to Python.
- **plain** (``run_block`` itself, as Python): the same statements, calling the same
  compiled stages, with any Python callable as the controller. This is the loop of
  user controllers written in Python; it costs a few microseconds per period beyond
  the controller's own code (``heli-mj bench``).

The compiled code is cached on disk by numba; ``prepare`` compiles or loads it
on first use (:mod:`heli_mj.loop.prepare`, with a progress callback), so a second process compiles nothing.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from heli_mj.actuation.command import command
from heli_mj.plants.analytic import analytic_period
from heli_mj.plants.base import divergence_code
from heli_mj.plants.mujoco_rig import mujoco_period
from heli_mj.sensing.chain import sense
from heli_mj.tasks.reference import reference_at
from heli_mj_controllers._jit import jit
from heli_mj_controllers.faults import apply_fault_table_into


@jit
def observe(
    k: int,
    t: float,
    x: np.ndarray,
    sc: np.ndarray,
    ss: np.ndarray,
    noise: np.ndarray,
    sfaults: np.ndarray,
    burst: np.ndarray,
    ref: np.ndarray,
    y: np.ndarray,
    r: np.ndarray,
) -> None:
    """The measurement ``y`` and the reference ``r`` of period ``k``: ``ref`` is a (K, 5)
    segment table (:func:`heli_mj.tasks.reference.reference_at`) or, with 6 columns, the
    reference sampled at every period (:func:`heli_mj.tasks.reference.sampled`; row ``k``,
    the last row after the end)."""
    sense(k, t, x, sc, ss, noise, sfaults, burst, y)
    if ref.shape[1] == 6:
        i = min(k, ref.shape[0] - 1)
        for j in range(6):
            r[j] = ref[i, j]
    else:
        reference_at(t, ref, r)


# Scratch space of run_block (ws): y(6) r(6) x_next(6) u_ctrl(2) u0(2) u(2) extra(4) v(2),
# then the controller's signals. Integer settings (iv): mj_step address, model and data
# addresses, record offsets of the signals and of the plant's extras, is_mujoco, stops.
W_Y, W_R, W_XN, W_UC, W_U0, W_U, W_EX, W_V, W_SIG = 0, 6, 12, 18, 20, 22, 24, 28, 30
V_STEP, V_MODEL, V_DATA, V_SIG, V_EXTRA, V_MUJOCO, V_STOPS, V_TRAVEL, V_LEN = range(9)


@jit
def actuate(
    k: int,
    t: float,
    ws: np.ndarray,
    mc: np.ndarray,
    ms: np.ndarray,
    faults: np.ndarray,
    pf: np.ndarray,
    x: np.ndarray,
    mj: tuple,
    warn: np.ndarray,
    ix: np.ndarray,
    iv: np.ndarray,
    cflags: np.ndarray,
    rec: np.ndarray,
    contact: np.ndarray,
) -> int:
    """Command path, fault, plant period, divergence check and the record of row ``k``.

    Returns 0 or the divergence code; ``x`` holds the state after the period.
    ``cflags``: contact now (2) and in the previous period (2).
    """
    uc = ws[W_UC:W_U0]
    u0 = ws[W_U0:W_U]
    u = ws[W_U:W_EX]
    x_next = ws[W_XN:W_UC]
    extra = ws[W_EX:W_V]
    cnow = cflags[0:2]
    v = ws[W_V:W_SIG]
    command(k, uc, mc, ms, u0)
    apply_fault_table_into(faults, t, u0, v)
    is_mujoco = iv[V_MUJOCO] != 0
    stops = iv[V_STOPS] != 0
    travel = iv[V_TRAVEL] != 0  # the travel runaway rules apply
    if not (math.isfinite(uc[0]) and math.isfinite(uc[1])):
        # the run ends here ("controller output is not finite", below) before a plant sees
        # the command: MuJoCo would print its own warning and write MUJOCO_LOG.TXT
        for i in range(x_next.shape[0]):
            x_next[i] = math.nan
        for i in range(2):
            u[i] = math.nan
        plant_code = 0
    elif is_mujoco:
        plant_code = mujoco_period(
            t,
            v,
            iv[V_STEP],
            iv[V_MODEL],
            iv[V_DATA],
            mj[0],
            mj[1],
            mj[2],
            mj[3],
            mj[4],
            mj[5],
            warn,
            ix,
            pf,
            x_next,
            u,
            cnow,
            extra,
        )
    else:
        plant_code = analytic_period(t, v, x, pf, stops, x_next, u, cnow)
    # heli-mj's rules first (the controller's output, then the state), then the plant's own
    # (a MuJoCo warning): the same reason on both plants for the same cause
    code = divergence_code(x_next, uc[0], uc[1], stops, travel)
    if code == 0:
        code = plant_code
    row = rec[k]
    for i in range(6):
        row[i] = x[i]
        row[6 + i] = ws[W_Y + i]
        row[12 + i] = ws[W_R + i]
        x[i] = x_next[i]
    for i in range(2):
        row[18 + i] = uc[i]
        row[20 + i] = u0[i]
        row[22 + i] = v[i]
        row[24 + i] = u[i]
        contact[k, i] = cflags[2 + i] or cflags[i]
        cflags[2 + i] = cflags[i]
    sig_off = iv[V_SIG]
    for i in range(ws.shape[0] - W_SIG):
        row[sig_off + i] = ws[W_SIG + i]
    if is_mujoco:
        extra_off = iv[V_EXTRA]
        for i in range(4):
            row[extra_off + i] = extra[i]
    return code


def run_block(
    k0: int,
    k1: int,
    Ts: float,
    ctrl: Any,
    cc: np.ndarray,
    cs: np.ndarray,
    sc: np.ndarray,
    ss: np.ndarray,
    noise: np.ndarray,
    sfaults: np.ndarray,
    burst: np.ndarray,
    ref: np.ndarray,
    mc: np.ndarray,
    ms: np.ndarray,
    faults: np.ndarray,
    pf: np.ndarray,
    x: np.ndarray,
    ws: np.ndarray,
    mj: tuple,
    warn: np.ndarray,
    ix: np.ndarray,
    iv: np.ndarray,
    cflags: np.ndarray,
    rec: np.ndarray,
    contact: np.ndarray,
) -> tuple[int, int]:
    """Periods ``k0 .. k1 - 1`` of the loop; returns ``(rows done, divergence code)``.

    ``ctrl(t, y, r, cc, cs, u_ctrl, sig)`` is the controller (:func:`tick_signature`);
    ``ws`` its scratch space and ``iv`` the integer settings (``W_*``, ``V_*`` above);
    ``mj`` the MuJoCo arrays (qpos, qvel, ctrl, qfrc_applied, sensordata,
    actuator_force) or placeholders.
    """
    y = ws[W_Y:W_R]
    r = ws[W_R:W_XN]
    uc = ws[W_UC:W_U0]
    sig = ws[W_SIG:]
    for k in range(k0, k1):
        t = k * Ts
        observe(k, t, x, sc, ss, noise, sfaults, burst, ref, y, r)
        ctrl(t, y, r, cc, cs, uc, sig)
        code = actuate(k, t, ws, mc, ms, faults, pf, x, mj, warn, ix, iv, cflags, rec, contact)
        if code != 0:
            return k + 1 - k0, code
    return k1 - k0, 0


_COMPILED: dict[str, Callable[..., tuple[int, int]]] = {}


def _entry_point(fn: Any, args: tuple) -> Any:
    """The compiled entry point of the numba dispatcher ``fn`` for the types of ``args``,
    or ``fn`` itself when it has none yet (not compiled or loaded for them in this
    process; ``NUMBA_DISABLE_JIT=1``). Calling it skips the dispatcher's per-call overload
    resolution; the machine code, and so every number, is the same."""
    overloads = getattr(fn, "overloads", None)
    if overloads is None:
        return fn
    result = overloads.get(tuple(fn.typeof_pyval(a) for a in args))
    return fn if result is None else result.entry_point


def plain_run_block(observe_args: tuple, actuate_args: tuple) -> Callable[..., tuple[int, int]]:
    """:func:`run_block` as Python (the plain loop): the very same code object, with its
    two compiled stages bound to their entry points for this run's argument types
    (``observe_args``, ``actuate_args``: one period's arguments, only their types are
    read), so a period spends no time in numba's dispatch (``heli-mj bench``, the Python
    controller row)."""
    import types

    scope = dict(run_block.__globals__)
    scope["observe"] = _entry_point(observe, observe_args)
    scope["actuate"] = _entry_point(actuate, actuate_args)
    return types.FunctionType(run_block.__code__, scope, "run_block", run_block.__defaults__)


def tick_signature() -> Any:
    """The numba signature of a compiled controller: ``ctrl(t, y, r, cc, cs, u_ctrl, sig)``."""
    from numba import types

    a = types.float64[::1]
    return types.void(types.float64, a, a, a, a, a, a)


def _block_signature() -> Any:
    import numba
    from numba import types

    from heli_mj.plants.mujoco_rig import mujoco_placeholders

    a, a2 = types.float64[::1], types.float64[:, ::1]
    mj, warn, ix = mujoco_placeholders()
    i8, f8 = types.int64, types.float64
    args = (
        i8,
        i8,
        f8,
        types.FunctionType(tick_signature()),
        a,
        a,
        a,
        a,
        a2,
        a2,
        a2,
        a2,
        a,
        a,
        a2,
        a,
        a,
        a,
        numba.typeof(mj),
        numba.typeof(warn),
        numba.typeof(ix),
        types.int64[::1],
        types.boolean[::1],
        a2,
        types.boolean[:, ::1],
    )
    return types.UniTuple(i8, 2)(*args)


def compiled_run_block() -> Callable[..., tuple[int, int]]:
    """:func:`run_block` compiled (loaded from numba's cache after the first time)."""
    fn = _COMPILED.get("block")
    if fn is None:
        import numba

        # nogil: simulate() computes the next block while the MCAP log encodes this one
        fn = numba.njit(_block_signature(), cache=True, nogil=True)(run_block)
        _COMPILED["block"] = fn
    return fn


def compiled_tick(fn: Any) -> Any:
    """``fn`` (a numba dispatcher) compiled for :data:`TICK`, usable by the compiled block."""
    from heli_mj_controllers._jit import disabled

    if disabled():  # NUMBA_DISABLE_JIT=1: the tick is a Python function, run as it is
        return fn
    key = f"tick:{fn.__module__}.{fn.__qualname__}" if hasattr(fn, "__qualname__") else repr(fn)
    done = _COMPILED.get(key)
    if done is None:
        sig = tick_signature()
        if sig.args not in fn.overloads:
            fn.compile(sig)
        _COMPILED[key] = fn
    return fn
