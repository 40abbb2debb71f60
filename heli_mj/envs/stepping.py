"""An environment step: the loop's own periods with the agent's action held, compiled whole.

:func:`held_step` runs ``m`` control periods of :func:`heli_mj.loop.kernel.actuate` and
:func:`heli_mj.loop.kernel.observe` (the very functions of ``heli-mj run``'s loop, in
the same order) with the agent's action as the controller's output, and sums the
reward of :class:`heli_mj.envs.core.Reward` over them. A non-finite action ends the
episode before anything reaches the actuators (so MuJoCo never sees it and prints
nothing) with the reward's finite divergence penalty.

One episode's arrays travel as one tuple (:func:`episode_tuple`) inside a numba typed
list, so a call from Python costs one argument's dispatch; :func:`held_steps` steps a
list of N episodes in one call (the native vector environment).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from heli_mj.loop.kernel import W_R, W_UC, W_XN, W_Y, actuate, observe
from heli_mj.plants.base import CONTROL_NOT_FINITE
from heli_mj_controllers._jit import jit

# out[] of held_step: the summed reward, the divergence code, periods done this step, and
# whether the episode has reached its last period (1.0) or not (0.0)
O_REWARD, O_CODE, O_PERIODS, O_AT_END, O_LEN = 0, 1, 2, 3, 4
# wr[] (reward weights): w_travel, w_effort, divergence penalty
DEG2 = (180.0 / math.pi) ** 2
REC_APPLIED = 24  # the applied input's columns in the loop's record (24, 25)


@jit
def held_step(e: Any, u: np.ndarray, scale: float, m: int, out: np.ndarray) -> None:
    """Up to ``m`` periods of episode ``e`` with ``u * scale`` (V) held; results in ``out``."""
    (
        kk,
        n,
        Ts,
        sc,
        ss,
        noise,
        sft,
        burst,
        ref,
        mc,
        ms,
        table,
        pf,
        x,
        ws,
        mj,
        warn,
        ix,
        iv,
        cflags,
        rec,
        contact,
        wr,
    ) = e
    k = kk[0]
    u0 = u[0] * scale
    u1 = u[1] * scale
    total = 0.0
    code = 0
    done = 0
    if not (math.isfinite(u0) and math.isfinite(u1)):
        code = CONTROL_NOT_FINITE
        total = -wr[2]
    else:
        y = ws[W_Y:W_R]
        r = ws[W_R:W_XN]
        for _ in range(m):
            if k >= n:
                break
            ws[W_UC] = u0
            ws[W_UC + 1] = u1
            code = actuate(
                k, k * Ts, ws, mc, ms, table, pf, x, mj, warn, ix, iv, cflags, rec, contact
            )
            k += 1
            done += 1
            if code != 0:
                total -= wr[2]
                break
            observe(k, k * Ts, x, sc, ss, noise, sft, burst, ref, y, r)
            ue = rec[k - 1, REC_APPLIED]
            uf = rec[k - 1, REC_APPLIED + 1]
            de = x[0] - r[0]
            dp = x[1] - r[1]
            dl = x[4] - r[4]
            total -= Ts * (
                DEG2 * (de * de + dp * dp + wr[0] * dl * dl) + wr[1] * (ue * ue + uf * uf)
            )
    kk[0] = k
    out[O_REWARD] = total
    out[O_CODE] = code
    out[O_PERIODS] = done
    out[O_AT_END] = 1.0 if k >= n else 0.0


@jit
def held_steps(
    es: Any,
    u: np.ndarray,
    scale: np.ndarray,
    m: int,
    ended: np.ndarray,
    out: np.ndarray,
    flat: np.ndarray,
    reward: np.ndarray,
    terminated: np.ndarray,
    truncated: np.ndarray,
) -> bool:
    """:func:`held_step` of each episode of the list ``es`` not ``ended`` (the vector env).

    ``u`` (N, 2) the actions, ``scale`` (N,), ``out`` (N, :data:`O_LEN`), ``flat``
    (N, 13): each episode's flat observation after the step
    (:data:`heli_mj.envs.core.FLAT_SIZE`); ``reward``, ``terminated``, ``truncated``
    (N,): the step's results (0 and False for an episode that had ``ended``, which the
    caller resets). ``ended`` is updated to the episodes that end at this step; returns
    whether any does.
    """
    any_ended = False
    for i in range(len(es)):
        e = es[i]
        if ended[i]:
            reward[i] = 0.0
            terminated[i] = False
            truncated[i] = False
            ended[i] = False
        else:
            held_step(e, u[i], scale[i], m, out[i])
            reward[i] = out[i, O_REWARD]
            terminated[i] = out[i, O_CODE] != 0
            truncated[i] = (not terminated[i]) and out[i, O_AT_END] != 0
            ended[i] = terminated[i] or truncated[i]
            any_ended = any_ended or ended[i]
        ws = e[14]
        for j in range(12):
            flat[i, j] = ws[W_Y + j]
        flat[i, 12] = e[0][0] * e[2]
    return any_ended


def episode_tuple(ep: Any, n: int, weights: np.ndarray) -> tuple:
    """The arrays of a :class:`heli_mj.loop.simulate.Episode` as :func:`held_step` reads them.

    ``n``: the number of periods of the episode (its record holds ``n + 1`` rows);
    ``weights``: ``[w_travel, w_effort, divergence_penalty]``.
    """
    mj_arrays, warn, ix = ep.pk.mj
    return (
        np.zeros(1, dtype=np.int64),
        int(n),
        float(ep.Ts),
        ep.sc,
        ep.ss,
        ep.noise,
        ep.sft,
        ep.burst,
        ep.ref,
        ep.mc,
        ep.ms,
        ep.table,
        ep.pk.pf,
        ep.pk.x,
        ep.ws,
        mj_arrays,
        warn,
        ix,
        ep.iv,
        ep.cflags,
        ep.rec,
        ep.contact,
        np.ascontiguousarray(weights, dtype=np.float64),
    )


def typed_list(items: list[tuple]) -> Any:
    """A numba typed list of episode tuples (one dispatch per call from Python)."""
    from heli_mj_controllers._jit import disabled

    if disabled():
        return list(items)
    from numba.typed import List

    out = List()
    for item in items:
        out.append(item)
    return out


@jit
def held_first(
    es: Any, u: np.ndarray, scale: float, m: int, out: np.ndarray, flat: np.ndarray
) -> None:
    """:func:`held_step` of the list's one episode, and its flat observation into ``flat``."""
    e = es[0]
    held_step(e, u, scale, m, out)
    ws = e[14]
    for i in range(12):
        flat[i] = ws[W_Y + i]
    flat[12] = e[0][0] * e[2]


def entry_point(fn: Any, *args: Any) -> Any:
    """The compiled entry of ``fn`` for arguments typed as ``args``, bypassing the dispatcher.

    Calling it skips numba's type dispatch (about 1.5-2.5 us of a step here, more than
    the rest of the Python step): the caller must pass arguments of those same types.
    Under ``NUMBA_DISABLE_JIT=1`` it is ``fn`` itself.
    """
    from heli_mj_controllers._jit import disabled

    if disabled():
        return fn
    sig = tuple(fn.typeof_pyval(a) for a in args)
    if sig not in fn.overloads:
        fn.compile(sig)
    return fn.overloads[sig].entry_point
