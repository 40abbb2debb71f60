"""Run the closed loop: build the stage arrays, run blocks, stream, stop, return the record.

:func:`simulate` is the one entry point for every plant and controller. It runs
:func:`heli_mj.loop.kernel.run_block` block by block (``block_size`` control periods,
one simulated second by default); between blocks it hands the rows done to
``on_block`` (the MCAP log), reports ``progress`` and polls ``stop_requested``
(Ctrl-C), so every run, analytic or MuJoCo, streams and can be stopped.

``loop`` chooses how a block runs: ``"compiled"`` (the controller's ``kernel()``
in compiled code), ``"plain"`` (the same loop as Python, any controller), or
``"auto"`` (the default, what production uses: compiled when the controller offers
a kernel, else plain). Both give the same numbers (``tests/test_loop.py``).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from heli_mj.actuation.command import PAPER as NO_COMMAND_PATH
from heli_mj.actuation.command import CommandPath
from heli_mj.loop.controller import (
    Controller,
    ControllerError,
    PythonTick,
    check_controller,
    controller_name,
    signal_shapes,
    user_code_error,
)
from heli_mj.loop.kernel import (
    V_DATA,
    V_EXTRA,
    V_LEN,
    V_MODEL,
    V_MUJOCO,
    V_SIG,
    V_STEP,
    V_STOPS,
    V_TRAVEL,
    W_R,
    W_SIG,
    W_U0,
    W_UC,
    W_XN,
    W_Y,
    actuate,
    compiled_run_block,
    compiled_tick,
    observe,
    plain_run_block,
)
from heli_mj.loop.modes import LOOPS
from heli_mj.loop.usercode import USER_CODE, SignalInterrupt
from heli_mj.plants.base import Plant, divergence_reason
from heli_mj.records.trajectory import RecordLayout, Trajectory
from heli_mj.sensing import faults as sensor_faults_module
from heli_mj.sensing.chain import PAPER as PAPER_SENSOR
from heli_mj.sensing.chain import SensorChain
from heli_mj.tasks import reference as reference_module
from heli_mj_controllers.faults import Scenario

BlockCallback = Callable[[Trajectory, int, int], None]


def control_periods(Ts: float, plant_dt: float, duration: float) -> int:
    """The number of control periods of a run; ``ValueError`` if the rates disagree."""
    if abs(Ts - plant_dt) > 1e-12:
        raise ValueError(f"controller period {Ts} s differs from the plant's {plant_dt} s")
    if not (duration > 0 and math.isfinite(duration)):
        raise ValueError(f"duration must be a positive number of seconds, got {duration!r}")
    return int(round(duration / Ts))


def _controller_stage(
    controller: Controller, loop: str, reference: object = None
) -> tuple[Any, np.ndarray, np.ndarray, bool]:
    """``(tick, constants, state, compiled)`` for ``loop``.

    ``reference``: a Python callable reference (runs in the plain loop), or None.
    """
    kernel = getattr(controller, "kernel", None)
    if loop not in LOOPS:
        raise ValueError(f"loop must be one of {', '.join(LOOPS)}, got {loop!r}")
    if reference is not None and loop == "compiled":
        raise ValueError(
            "loop = 'compiled' cannot call a reference given as a Python "
            "callable; it runs in the plain loop (loop = 'auto' or 'plain')"
        )
    if (
        loop != "plain"
        and callable(kernel)
        and reference is None
        and getattr(controller, "reference_order", 1) == 1
    ):
        try:
            with USER_CODE:
                made = kernel()
            tick, cc, cs = made
            return (
                compiled_tick(tick),
                np.ascontiguousarray(cc, dtype=np.float64),
                np.ascontiguousarray(cs, dtype=np.float64),
                True,
            )
        except BaseException as exc:  # noqa: BLE001 - user code: one line
            err = user_code_error(controller_name(controller), "kernel()", exc)
            raise ControllerError(
                f"{err}; kernel() must return (tick, constants, state): a "
                "numba function of the tick signature and two float "
                "arrays (heli_mj.loop.kernel.tick_signature)"
            ) from None
    if loop == "compiled":
        raise ValueError(
            "loop = 'compiled' needs a controller with kernel() (a compiled "
            "tick) and reference_order 1; Python controllers run in the plain "
            "loop"
        )
    return PythonTick(controller, reference), np.zeros(0), np.zeros(0), False


def _split_reference(
    reference: Any, reference_table: np.ndarray | None
) -> tuple[np.ndarray | None, Any]:
    """``(segment table, Python callable)`` of ``simulate``'s ``reference`` argument."""
    if reference is None:
        return reference_table, None
    if reference_table is not None and np.asarray(reference_table).size:
        raise ValueError("give the reference once: reference or reference_table, not both")
    table = getattr(reference, "table", None)
    if callable(table) and hasattr(reference, "knots") and not callable(reference):
        return table(), None  # a profile (heli_mj.tasks.reference.Reference): compiled
    return None, reference


class Episode:
    """The arrays of one run of the loop, and its stages one period at a time.

    :func:`simulate` hands them to :func:`heli_mj.loop.kernel.run_block`; the
    environments (:mod:`heli_mj.envs`) step the same stages period by period, with an
    agent's action as the controller's output: the same numbers either way.
    """

    def __init__(
        self,
        plant: Plant,
        faults: Scenario,
        x0: np.ndarray,
        n: int,
        *,
        Ts: float,
        sensor: SensorChain = PAPER_SENSOR,
        seed: int = 0,
        command_path: CommandPath = NO_COMMAND_PATH,
        sensor_fault_table: np.ndarray | None = None,
        reference_table: np.ndarray | None = None,
        signal_shapes: dict[str, tuple[int, ...]] | None = None,
    ) -> None:
        sft = (
            sensor_faults_module.empty_table() if sensor_fault_table is None else sensor_fault_table
        )
        ref = reference_module.empty_table() if reference_table is None else reference_table
        self.sft = np.ascontiguousarray(sft, dtype=np.float64).reshape(
            -1, sensor_faults_module.TABLE_COLUMNS
        )
        ref = np.asarray(ref, dtype=np.float64)
        sampled = ref.ndim == 2 and ref.shape[1] == 6  # tasks.reference.sampled
        self.ref = np.ascontiguousarray(ref if sampled else ref.reshape(-1, 5))
        self.Ts = float(Ts)
        self.n = int(n)
        self.layout = RecordLayout(signal_shapes or {}, plant.extra_signals)
        plant.reset(np.asarray(x0, dtype=np.float64))
        self.plant = plant
        self.pk = pk = plant.kernel()
        self.noise = sensor.noise(n, seed)
        if np.any(self.sft[:, 1] == sensor_faults_module.NOISE_BURST):
            self.burst = sensor.burst(n, seed)
        else:
            self.burst = np.zeros((0, 6))
        self.sc = sensor.constants(Ts)
        self.ss = np.zeros(sensor.state_size(self.sft.shape[0]))
        self.mc = command_path.constants(Ts)
        self.ms = np.zeros(command_path.state_size())
        self.table = np.ascontiguousarray(faults.to_array(), dtype=np.float64)
        self.rec = np.empty((n, self.layout.width))
        self.contact = np.zeros((n, 2), dtype=np.bool_)
        self.ws = np.zeros(W_SIG + self.layout.signal_width)
        self.cflags = np.zeros(4, dtype=np.bool_)
        self.cflags[2:] = np.asarray(plant.contact(), dtype=np.bool_)
        self.iv = iv = np.zeros(V_LEN, dtype=np.int64)
        iv[[V_STEP, V_MODEL, V_DATA]] = pk.addresses
        iv[V_SIG], iv[V_EXTRA] = self.layout.signal_offset, self.layout.extra_offset
        iv[V_MUJOCO], iv[V_STOPS] = int(pk.is_mujoco), int(pk.stops)
        iv[V_TRAVEL] = 1  # simulate() clears it for a controller that leaves travel free

    def stage_args(self) -> tuple:
        """The arguments of :func:`run_block` after the controller's."""
        mj_arrays, warn, ix = self.pk.mj
        return (
            self.sc,
            self.ss,
            self.noise,
            self.sft,
            self.burst,
            self.ref,
            self.mc,
            self.ms,
            self.table,
            self.pk.pf,
            self.pk.x,
            self.ws,
            mj_arrays,
            warn,
            ix,
            self.iv,
            self.cflags,
            self.rec,
            self.contact,
        )

    def plain_block(self) -> Callable[..., tuple[int, int]]:
        """:func:`~heli_mj.loop.kernel.run_block` as Python for these arrays (its stages
        called through their compiled entry points, :func:`~heli_mj.loop.kernel.plain_run_block`)."""
        mj_arrays, warn, ix = self.pk.mj
        return plain_run_block(
            (
                0,
                0.0,
                self.pk.x,
                self.sc,
                self.ss,
                self.noise,
                self.sft,
                self.burst,
                self.ref,
                self.ws[W_Y:W_R],
                self.ws[W_R:W_XN],
            ),
            (
                0,
                0.0,
                self.ws,
                self.mc,
                self.ms,
                self.table,
                self.pk.pf,
                self.pk.x,
                mj_arrays,
                warn,
                ix,
                self.iv,
                self.cflags,
                self.rec,
                self.contact,
            ),
        )

    # -- one period at a time (environments) ---------------------------------------

    @property
    def y(self) -> np.ndarray:
        return self.ws[W_Y:W_R]

    @property
    def r(self) -> np.ndarray:
        return self.ws[W_R:W_XN]

    def observe(self, k: int) -> None:
        """The measurement and reference of period ``k`` into :attr:`y` and :attr:`r`."""
        observe(
            k,
            k * self.Ts,
            self.pk.x,
            self.sc,
            self.ss,
            self.noise,
            self.sft,
            self.burst,
            self.ref,
            self.ws[W_Y:W_R],
            self.ws[W_R:W_XN],
        )

    def actuate(self, k: int, u_ctrl: np.ndarray) -> int:
        """Period ``k`` with the controller's output ``u_ctrl``; returns the divergence code."""
        self.ws[W_UC:W_U0] = u_ctrl
        mj_arrays, warn, ix = self.pk.mj
        return actuate(
            k,
            k * self.Ts,
            self.ws,
            self.mc,
            self.ms,
            self.table,
            self.pk.pf,
            self.pk.x,
            mj_arrays,
            warn,
            ix,
            self.iv,
            self.cflags,
            self.rec,
            self.contact,
        )

    def trajectory(self, rows: int) -> Trajectory:
        traj = self.layout.trajectory(self.rec, self.contact, rows, self.Ts)
        traj.x_final = self.pk.x.copy()
        return traj


class _BlockAhead:
    """One compiled block computed in a second thread (the compiled block is ``nogil``)."""

    def __init__(self, block: Callable[..., tuple[int, int]], args: tuple) -> None:
        from concurrent.futures import ThreadPoolExecutor

        self.block, self.args = block, args
        self.pool = ThreadPoolExecutor(1, thread_name_prefix="heli-mj-block")
        self.future: Any = None

    def start(self, first: int, last: int) -> None:
        self.future = self.pool.submit(self.block, first, last, *self.args)

    def result(self) -> tuple[int, int]:
        future, self.future = self.future, None
        return future.result()

    def close(self) -> None:
        if self.future is not None:  # an exception in on_block: let the block finish
            self.future.exception()
        self.pool.shutdown(wait=True)


def simulate(
    plant: Plant,
    controller: Controller,
    faults: Scenario,
    x0: np.ndarray,
    duration: float,
    *,
    sensor: SensorChain = PAPER_SENSOR,
    seed: int = 0,
    command_path: CommandPath = NO_COMMAND_PATH,
    sensor_fault_table: np.ndarray | None = None,
    reference_table: np.ndarray | None = None,
    reference: Any = None,
    loop: str = "auto",
    on_block: BlockCallback | None = None,
    block_size: int = 1000,
    progress: Callable[[int, int], None] | None = None,
    stop_requested: Callable[[], bool] | None = None,
    pacer: Any = None,
) -> Trajectory:
    """Run the closed loop for ``duration`` seconds and return every signal.

    Args:
        plant: an :class:`~heli_mj.plants.analytic.AnalyticPlant` or
            :class:`~heli_mj.plants.mujoco_rig.MujocoPlant` (reset here to ``x0``).
        controller: any controller of the public interface (:mod:`heli_mj.loop.controller`).
        faults: the actuator faults (a :class:`heli_mj_controllers.faults.Scenario`).
        x0: the initial state, 4 or 6 values (rad, rad/s).
        sensor, seed: the measurement chain and its noise seed.
        command_path: limit, slew and delay of the command (none by default).
        sensor_fault_table, reference_table: (K, 8) sensor faults and (K, 5) reference
            segments (none by default: healthy sensors, regulation to zero).
        reference: the reference of this run instead of ``reference_table``: a profile
            (:class:`heli_mj.tasks.reference.Reference`) or a Python callable ``f(t)``
            returning 6 or 15 values (:mod:`heli_mj.tasks.derivatives`; it runs the
            plain loop). A controller with ``reference_order`` gets the derivatives.
        loop: ``"auto"``, ``"compiled"`` or ``"plain"`` (module docstring).
        on_block: called with ``(traj, start, stop)`` after each block of rows.
        block_size: control periods per block.
        progress: called with ``(rows done, rows total)`` after each block.
        stop_requested: polled after each block; True ends the run (interrupted).
        pacer: a :class:`heli_mj.loop.pacing.Pacer` to hold the run to the wall clock
            (blocks of its size, a wait after each; the numbers do not change).

    Raises:
        ValueError: rates that disagree, a bad ``loop``.
        heli_mj.loop.controller.ControllerError: a controller that cannot run.
    """
    check_controller(controller, plant.dt_control)
    Ts = float(controller.Ts)
    n = control_periods(Ts, plant.dt_control, duration)
    if block_size < 1:
        raise ValueError(f"block_size must be >= 1, got {block_size}")
    reference_table, reference_fn = _split_reference(reference, reference_table)
    if pacer is not None:
        block_size = pacer.block_size(Ts)
    try:
        with USER_CODE:
            controller.reset()
    except BaseException as exc:  # noqa: BLE001 - user code: one line
        raise user_code_error(controller_name(controller), "reset()", exc) from None
    tick, cc, cs, compiled = _controller_stage(controller, loop, reference_fn)
    ep = Episode(
        plant,
        faults,
        x0,
        n,
        Ts=Ts,
        sensor=sensor,
        seed=seed,
        command_path=command_path,
        sensor_fault_table=sensor_fault_table,
        reference_table=reference_table,
        signal_shapes=signal_shapes(controller),
    )
    # a travel runaway is a divergence unless the controller leaves travel free (the
    # paper's designs in the paper's task) and no reference asks for travel
    steered = reference_fn is not None or bool(np.any(ep.ref[:, 0] == 2))
    if getattr(controller, "travel_free", False) is True and not steered:
        ep.iv[V_TRAVEL] = 0
    args = (Ts, tick, cc, cs, *ep.stage_args())
    block = compiled_run_block() if compiled else ep.plain_block()
    layout, rec, contact, pk = ep.layout, ep.rec, ep.contact, ep.pk
    wall0 = time.perf_counter()
    if pacer is not None:
        pacer.start(Ts)
    done = 0
    code = 0
    interrupted = False
    flushed = 0
    failed: str | None = None  # the controller ended the run itself (sys.exit() in step())
    # The compiled block releases the GIL: while it computes block k + 1 in a second
    # thread, this one hands block k to on_block (the MCAP log's encoding and
    # compression). The two touch disjoint rows of the record, so the numbers are those
    # of the sequential loop; the plain loop (Python controllers) stays sequential.
    ahead = _BlockAhead(block, args) if compiled and on_block is not None else None
    try:
        if stop_requested is not None and stop_requested():  # stopped before the loop ran
            rows, interrupted = 0, True
        else:
            rows, code = block(done, min(done + block_size, n), *args)
        while not interrupted:
            done += rows
            if code != 0 or done >= n:
                break
            if ahead is not None:
                ahead.start(done, min(done + block_size, n))
            if on_block is not None:
                on_block(layout.trajectory(rec, contact, done, Ts), flushed, done)
                flushed = done
            if progress is not None:
                progress(done, n)
            if pacer is not None:
                pacer.wait(done)
            stop_now = stop_requested is not None and stop_requested()
            rows, code = (
                ahead.result()
                if ahead is not None
                else (0, 0)
                if stop_now
                else block(done, min(done + block_size, n), *args)
            )
            if stop_now:
                done += rows  # a block already computed ahead is kept: its rows are whole
                interrupted = done < n  # unless it finished the run
                break
    except SignalInterrupt as exc:
        # A signal while a Python controller ran (a hung step() never returns to be
        # polled): a stop at that period, whose predecessors are whole.
        t_hit = getattr(exc, "t", None)
        if not exc.first or t_hit is None or stop_requested is None or not stop_requested():
            raise
        done, interrupted = int(round(t_hit / Ts)), True
    except ControllerError as exc:
        # A Python controller failed in a period (the plain loop is sequential): the
        # periods before it are whole; hand them to on_block so the log keeps them.
        kept = done if exc.t is None else int(round(exc.t / Ts))
        if exc.exited:  # SystemExit / KeyboardInterrupt of its own: a failed run, whole
            done, failed = kept, str(exc)
        else:
            if on_block is not None and kept > flushed:
                on_block(layout.trajectory(rec, contact, kept, Ts), flushed, kept)
            raise
    finally:
        if ahead is not None:
            ahead.close()
    traj = layout.trajectory(rec, contact, done, Ts)
    traj.x_final = pk.x.copy()
    traj.interrupted = interrupted
    traj.diverged = code != 0 or failed is not None
    traj.meta.update(
        {
            "diverged_reason": failed or divergence_reason(code),
            "controller_failed": failed,
            "wall_s": time.perf_counter() - wall0,
            "dt_control": Ts,
            "duration_requested": float(duration),
            "loop": "compiled" if compiled else "plain",
        }
    )
    if pacer is not None:
        traj.meta["realtime"] = pacer.metrics()
    if on_block is not None and flushed < traj.n:
        on_block(traj, flushed, traj.n)
    if progress is not None:
        progress(traj.n, n)
    return traj
