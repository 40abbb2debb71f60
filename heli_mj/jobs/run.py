"""``heli-mj run``: one recorded run -- metrics, plots, MCAP log and (MuJoCo) video.

:func:`record_run` is a transaction. Its phases are ``setup`` (scenario, controller,
model, MCAP opened), ``simulate`` (the loop, streaming the MCAP block by block),
``outputs`` (``metrics.json``, ``config.json``, ``gains.json``, ``scenario.toml``),
``plots``, ``overlay`` (the same run on the analytic model) and ``video``. Between
and inside phases it polls ``stop_requested`` (the CLI's Ctrl-C / SIGTERM flag); when
it says stop, the current phase ends at its next safe point, the remaining heavy
phases are skipped, and the run closes what it opened:

- every file is written under a temporary name and renamed when complete, so no
  partial file ever sits under a final name (``records/files.py``);
- the MCAP streams to ``run.mcap.partial`` and is renamed ``run.mcap`` when closed
  (with its summary and index); a ``kill -9`` leaves ``run.mcap.partial``, which
  ``heli-mj inspect`` (``heli_mj.records.mcap.read_summary``) recovers up to its
  last complete chunk;
- ``metrics.json`` says ``interrupted: true`` wherever the job was cut short, with
  ``interrupted_in`` naming the first phase that did not complete (a signal during
  the plots lets them finish and cuts the overlay), and is rewritten at the end if a
  later phase was; the MCAP's ``/log`` says the same;
- the video exists whole or not at all.

``tests/test_run_signals.py`` signals the real CLI at each phase, with SIGINT and
SIGTERM, and reads every file back.

The folder must be new or empty, dotfiles included (a run never mixes its files with
another's), unless ``replace=True``, which first removes the files a heli-mj run
writes (studies use it to redo a run that a kill left half written); the run holds
the folder's lock for its life (``records/folders.py``), so a second run started on
the same folder is refused. Nothing here prints; progress goes to
the ``progress(phase, done, total)`` callback.
"""

from __future__ import annotations

import contextlib
import errno
import functools
import json
import math
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from heli_mj.jobs.experiment import (
    Experiment,
    RunConfig,
    run_experiment,
    write_outputs,
)
from heli_mj.jobs.resources import check as check_resources
from heli_mj.jobs.resources import run_needs
from heli_mj.records.files import atomic_write
from heli_mj.records.folders import FolderClaim, FolderError, claim_folder
from heli_mj.resolved import ResolvedRun, resolve_run

PHASES = ("setup", "simulate", "outputs", "plots", "overlay", "video")
#: The files a run writes (what ``replace`` removes, never anything else).
RUN_FILES = (
    "run.mcap",
    "run.mcap.partial",
    "video.mp4",
    "metrics.json",
    "config.json",
    "rig.toml",
    "gains.json",
    "scenario.toml",
    "angles.png",
    "efforts.png",
    "fault_estimates.png",
    "overlay_mujoco_vs_analytic.png",
    "foxglove-layout.json",
    "controller.py",
    "controller.fmu",
    "controller.toml",
)

Progress = Callable[[str, int, int], None]


class RunFolderError(FolderError):
    """A run folder that cannot take this run (one line)."""


@dataclass
class RunResult:
    """What :func:`record_run` did."""

    out: Path
    files: dict[str, Path] = field(default_factory=dict)
    experiment: Experiment | None = None
    interrupted_in: str | None = None  # the phase a stop request cut short, if any
    notes: list[str] = field(default_factory=list)  # what was skipped and why
    failed_in: str | None = None  # the phase an error ended, if any
    error: BaseException | None = None  # that error

    @property
    def interrupted(self) -> bool:
        return self.interrupted_in is not None

    @property
    def failed(self) -> bool:
        return self.experiment is not None and self.experiment.trajectory.diverged


def prepare_folder(out: Path, replace: bool = False) -> FolderClaim:
    """Claim ``out`` for a run (``records/folders.py``): new or empty (dotfiles count),
    or (``replace``) a run folder cleaned of its run files; the claim holds the folder's
    lock until released, so a second run on the same folder is refused."""
    claim = claim_folder(out, "run", replace=RUN_FILES if replace else None)
    try:
        probe = Path(out) / f".write-test.{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        claim.release()
        raise RunFolderError(f"--out {out}: cannot write there ({exc.strerror or exc})") from None
    return claim


def record_run(cfg: RunConfig | ResolvedRun, out: str | Path, **options: Any) -> RunResult:
    """:func:`_record_run` holding the claim of ``out`` (``records/folders.py``) for its
    whole life: a second run on the same folder is refused while this one writes."""
    held: list[FolderClaim] = []
    try:
        return _record_run(cfg, out, held=held, **options)
    finally:
        for claim in held:
            claim.release()


def _record_run(
    cfg: RunConfig | ResolvedRun,
    out: str | Path,
    *,
    video: bool = True,
    mcap: bool = True,
    overlay: bool = True,
    plots: bool = True,
    gains: Any = None,
    replace: bool = False,
    progress: Progress | None = None,
    stop_requested: Callable[[], bool] | None = None,
    prepare: Callable[[], None] | None = None,
    worker_init: Callable[[], None] | None = None,
    realtime: float | None = None,
    live: Any = None,
    held: list[FolderClaim] | None = None,
) -> RunResult:
    """Run ``cfg`` and write everything a researcher opens afterwards into ``out``.

    Args:
        cfg: The run, or the run already resolved (:func:`heli_mj.resolved.resolve_run`:
            then nothing of it is parsed or looked up again).
        out: The run folder (new or empty unless ``replace``).
        video, mcap, overlay, plots: Write the video (MuJoCo), the MCAP log, the analytic
            overlay, the plots.
        gains: Already resolved gains for ``cfg`` (a study ships them to its workers).
        replace: Remove the files of an earlier run in ``out`` first.
        progress: ``progress(phase, done, total)``.
        stop_requested: Polled often; True ends the job cleanly (see the module docstring).
        prepare: Called once the inputs are checked, before anything is written (the CLI
            compiles or loads the compiled loop there, after any input error).
        worker_init: Called first in each helper process (the video's render workers);
            the CLI passes one that leaves SIGINT and SIGTERM to this process.
        realtime: Hold the simulation to this many times the wall clock
            (:class:`heli_mj.loop.pacing.Pacer`; the numbers do not change, the overruns
            go to ``metrics.json``); None: as fast as it goes.
        live: A :class:`heli_mj.records.live.LiveView` to stream the run to as it runs.
        held: Receives the claim of ``out`` (released by :func:`record_run`).

    A failure in any phase after setup (a full disk, a render error) finalises what
    was written: the MCAP is closed under its final name, or removed where the disk is
    full or it cannot be closed (a partial log must not hold the space), no file is
    left under a temporary name, and ``metrics.json`` (once the simulation ran) says
    ``failed_in`` (the phase) and ``error``; then the error is raised, naming the file.

    Raises:
        ConfigError: Bad input (one line), before anything is written; its subclass
            :class:`heli_mj.jobs.resources.ResourceError` for a run larger than this
            machine's memory or ``out``'s free disk.
        heli_mj.loop.controller.ControllerError: A user controller that cannot run.
    """
    stop = stop_requested or (lambda: False)
    out = Path(out)
    result = RunResult(out)
    report = progress or (lambda phase, done, total: None)

    # -- setup: everything that can be refused is refused before a file is written
    report("setup", 0, 1)
    # the scenario parsed, the rig looked up, the gains resolved: once
    run = resolve_run(cfg, gains=gains)
    cfg, gains = run.config, run.gains
    controller = run.make_controller()
    run = run.with_model()  # the MuJoCo model, built once (also the MCAP's and video's)
    from heli_mj.loop.controller import signal_shapes

    check_resources(
        run_needs(
            cfg.duration,
            cfg.dt_control,
            mcap=mcap,
            video=video and cfg.plant == "mujoco",
            runs_in_memory=2 if overlay and cfg.plant == "mujoco" else 1,
            plots=(3 + (overlay and cfg.plant == "mujoco")) if plots else 0,
            signal_values=sum(math.prod(s) for s in signal_shapes(controller).values()),
        ),
        out,
    )
    claim = prepare_folder(out, replace)
    if held is not None:
        held.append(claim)
    if prepare is not None:
        prepare()
    if stop():
        result.interrupted_in = "setup"
        return result
    logger = None
    if mcap:
        try:
            logger = _open_log(run, out, controller)
        except OSError as exc:
            with contextlib.suppress(OSError):
                (out / "run.mcap.partial").unlink()
            raise _naming(exc, out / "run.mcap.partial") from None
        result.files["mcap"] = out / "run.mcap"
    live_log = None if live is None else _open_log(run, out, controller, live=live)
    sinks = [log for log in (logger, live_log) if log is not None]

    def on_block(traj: Any, start: int, stop_row: int) -> None:
        for log in sinks:
            log.write(traj, start, stop_row)

    pacer = None
    if realtime is not None:
        from heli_mj.loop.pacing import Pacer

        pacer = Pacer(realtime)
    exp: Experiment | None = None
    phase = "simulate"
    try:
        # -- simulate
        n = int(round(cfg.duration / cfg.dt_control))

        def on_progress(done: int, total: int) -> None:
            report("simulate", done, total)

        exp = run_experiment(
            run,
            controller=controller,
            on_block=on_block if sinks else None,
            progress=on_progress,
            stop_requested=stop,
            pacer=pacer,
        )
        result.experiment = exp
        traj = exp.trajectory
        if traj.interrupted or (stop() and traj.n < n):
            result.interrupted_in = "simulate"
        # -- outputs: written now, complete, so a later kill loses none of them
        phase = "outputs"
        result.files.update(_write_outputs(exp, out, cfg, result))
        # -- plots, overlay, video: each skipped once a stop is requested
        video_phase = functools.partial(_video, worker_init=worker_init)
        for phase, fn in (("plots", _plots), ("overlay", _overlay), ("video", video_phase)):
            if result.interrupted:
                break
            if stop():
                result.interrupted_in = phase
                break
            if phase == "plots" and not plots:
                continue
            if phase == "overlay" and not (overlay and plots and cfg.plant == "mujoco"):
                continue
            if phase == "video" and not (video and cfg.plant == "mujoco"):
                continue
            report(phase, 0, 1)
            done = fn(exp, out, gains, logger, stop, report)
            if done is None:  # the phase saw the stop request and gave up
                result.interrupted_in = phase
            else:
                result.files.update(done)
            report(phase, 1, 1)
        # -- the live view ends with the run
        if live_log is not None:
            closing_live, live_log = live_log, None
            try:
                _finish_log(closing_live, exp, result, layout_file=False)
            finally:
                closing_live.close()
        # -- the MCAP's summary and index (a full disk may strike here too)
        phase = "log"
        if logger is not None:
            closing, logger = logger, None
            try:
                _close_log(closing, exp, result)
            except Exception:
                logger = closing
                raise
    except Exception as exc:
        if live_log is not None:
            with contextlib.suppress(Exception):
                live_log.close()
        result.failed_in = phase
        result.error = _naming(exc, _phase_file(out, phase))
        _finalise_failed(logger, exp, cfg, result)
        if result.error is not exc:
            raise result.error from None
        raise
    finally:
        if logger is not None and result.failed_in is None:  # a KeyboardInterrupt
            _close_log(logger, exp, result)
    if result.interrupted and exp is not None:
        # metrics.json and config.json say the job was cut short, and where
        result.files.update(_write_outputs(exp, out, cfg, result))
    return result


def _open_log(run: ResolvedRun, out: Path, controller: Any, live: Any = None) -> Any:
    """The run's MCAP log (``run.mcap.partial``), or with ``live`` its live view."""
    from heli_mj.records.mcap import RunLogger, default_metadata

    cfg = run.config
    attachments: dict[str, str | bytes] = {"config.json": json.dumps(cfg.to_dict(), indent=2)}
    if run.gains is not None:
        attachments["gains.json"] = json.dumps(run.gains.to_dict(), indent=2)
    if run.xml is not None:
        attachments["heli3dof.xml"] = run.xml
    attachments["scenario.toml"] = run.scenario.to_toml()
    from heli_mj.loop.controller import signal_shapes

    metadata = default_metadata(
        seed=str(cfg.seed),
        plant=cfg.plant,
        case=cfg.case,
        design=cfg.controller or cfg.design,
        gains=cfg.gains,
    )
    shapes = signal_shapes(controller)
    if live is not None:
        return live.logger(
            metadata=metadata, attachments=attachments, model=run.model, signal_shapes=shapes
        )
    return RunLogger(
        out / "run.mcap.partial",
        metadata=metadata,
        attachments=attachments,
        model=run.model,
        signal_shapes=shapes,
    )


def _naming(exc: BaseException, path: Path | None) -> BaseException:
    """``exc``, or for an OSError that names no file the same error naming ``path``
    (a full disk in the MCAP writer or the video muxer says which file it was writing)."""
    if isinstance(exc, OSError) and not exc.filename and path is not None and exc.errno:
        return OSError(exc.errno, exc.strerror or os.strerror(exc.errno), str(path))
    return exc


def _phase_file(out: Path, phase: str) -> Path | None:
    """The file a phase writes most of (what a full disk there is charged to)."""
    return {
        "simulate": out / "run.mcap.partial",
        "log": out / "run.mcap.partial",
        "outputs": out / "metrics.json",
        "plots": out / "angles.png",
        "overlay": out / "overlay_mujoco_vs_analytic.png",
        "video": out / "video.mp4",
    }.get(phase)


def _finalise_failed(
    logger: Any, exp: Experiment | None, cfg: RunConfig, result: RunResult
) -> None:
    """After an error in ``result.failed_in``: close or remove the MCAP, then say in
    ``metrics.json`` what failed (best effort: the error itself is what is raised)."""
    partial = result.out / "run.mcap.partial"
    if logger is not None:
        err = result.error
        # a disk that filled while the log was written: the log is not the run's (the
        # run did not finish) and holding its megabytes helps no one; a later phase's
        # failure leaves a whole simulation worth closing, if the disk takes its summary
        full = (
            isinstance(err, OSError)
            and err.errno in (errno.ENOSPC, errno.EDQUOT)
            and result.failed_in in ("simulate", "log")
        )
        closed = False
        if not full and not getattr(logger, "_closed", False):
            with contextlib.suppress(Exception):
                logger.log(
                    float(exp.trajectory.t[-1]) if exp is not None and exp.trajectory.n else 0.0,
                    "ERROR",
                    f"run failed during {result.failed_in}: {err}",
                )
                _close_log(logger, exp, result)
                closed = True
        if not closed:
            with contextlib.suppress(Exception):
                logger.close()
            with contextlib.suppress(OSError):
                partial.unlink()
            result.files.pop("mcap", None)
            result.files.pop("layout", None)
    error = " ".join(str(result.error).split())
    with contextlib.suppress(Exception):
        if exp is not None:
            exp.metrics["failed_in"] = result.failed_in
            exp.metrics["error"] = error
            result.files.update(_write_outputs(exp, result.out, cfg, result))
        else:  # nothing simulated to describe: what failed, and where
            result.files["metrics"] = atomic_write(
                result.out / "metrics.json",
                json.dumps(
                    {"failed_in": result.failed_in, "error": error, "interrupted": False}, indent=2
                )
                + "\n",
            )


def _close_log(logger: Any, exp: Experiment | None, result: RunResult) -> None:
    try:
        _finish_log(logger, exp, result)
    finally:
        logger.close()
        os.replace(result.out / "run.mcap.partial", result.out / "run.mcap")


def _finish_log(
    logger: Any, exp: Experiment | None, result: RunResult, layout_file: bool = True
) -> None:
    """The layout, the events, the interruption and the metrics at the end of a log
    (``layout_file``: also write the layout beside the run)."""
    if exp is None:
        return
    from heli_mj.records.events import run_events
    from heli_mj.records.foxglove_layout import LAYOUT_FILE, run_layout, write_layout

    traj = exp.trajectory
    cfg = exp.config
    layout = run_layout(
        {k: v.shape[1:] for k, v in traj.signals.items()},
        camera="video" in result.files or cfg.plant == "mujoco",
    )
    if layout_file:
        result.files["layout"] = write_layout(result.out / LAYOUT_FILE, layout)
    logger.attach_layout(layout)
    if traj.n:
        logger.log_events(run_events(traj, exp.scenario.faults, u_max=exp.run.params.u_max))
    t_end = float(traj.t[-1]) if traj.n else 0.0
    if result.interrupted:
        logger.log(
            t_end, "WARNING", f"run interrupted during {result.interrupted_in} at t = {t_end:.3f} s"
        )
    if traj.diverged:
        logger.log(t_end, "ERROR", f"run diverged: {traj.meta['diverged_reason']}")
    logger.log(t_end, "INFO", "metrics " + json.dumps(exp.metrics))


def _write_outputs(
    exp: Experiment, out: Path, cfg: RunConfig, result: RunResult
) -> dict[str, Path]:
    exp.metrics["interrupted"] = bool(result.interrupted or exp.trajectory.interrupted)
    exp.metrics["interrupted_in"] = result.interrupted_in
    extra: dict[str, Any] = {}
    replay: dict[str, Any] = {}
    if cfg.controller is not None:
        from heli_mj.loop.factory import source_info

        extra["controller"] = info = source_info(cfg.controller)
        copy = _copy_controller(cfg.controller, out)
        if copy is not None:  # the run replays from its own copy, wherever it is opened
            info["copy"] = copy
            replay["controller"] = (
                copy if copy.endswith(".fmu") else f"{copy}:{cfg.controller.rpartition(':')[2]}"
            )
    files = write_outputs(exp, out, extra, replay)
    if replay:
        files["controller"] = out / replay["controller"].partition(":")[0]
    return files


CONTROLLER_COPY = "controller.py"
FMU_COPY = "controller.fmu"  # and its sidecar, if any, as controller.toml


def _copy_controller(spec: str, out: Path) -> str | None:
    """Copy the file of a ``path/file.py:factory`` controller, or an FMU with its sidecar,
    into the run folder (once); its name there, or None for a controller imported as a
    module or served by another process."""
    from heli_mj.loop.factory import external_kind, is_path, load_module, split_spec

    kind = external_kind(spec)
    if kind == "lockstep":
        return None
    if kind == "fmu":
        from heli_mj.loop.fmu_controller import sidecar_path

        fmu = Path(spec).resolve()
        if not (out / FMU_COPY).exists():
            atomic_write(out / FMU_COPY, fmu.read_bytes())
            if sidecar_path(fmu).is_file():
                atomic_write(
                    out / sidecar_path(Path(FMU_COPY)).name, sidecar_path(fmu).read_bytes()
                )
        return FMU_COPY
    if not is_path(split_spec(spec)[0]):
        return None
    _, path = load_module(spec)
    if path is None or not path.is_file():
        return None
    if not (out / CONTROLLER_COPY).exists():
        atomic_write(out / CONTROLLER_COPY, path.read_bytes())
    return CONTROLLER_COPY


def _plots(
    exp: Experiment, out: Path, gains: Any, logger: Any, stop: Callable[[], bool], report: Progress
) -> dict[str, Path] | None:
    from heli_mj.records.plots import plot_run

    cfg = exp.config
    who = cfg.controller or f"{cfg.design} design, {cfg.gains} gains"
    return plot_run(
        exp.trajectory,
        out,
        cfg.plant,
        title=f"{cfg.case}, {who}, {cfg.plant} plant",
        scenario=exp.scenario.faults,
        u_max=exp.run.params.u_max,
    )


def _overlay(
    exp: Experiment, out: Path, gains: Any, logger: Any, stop: Callable[[], bool], report: Progress
) -> dict[str, Path] | None:
    from heli_mj.records.plots import plot_angles

    ref = run_experiment(exp.run.reference(), stop_requested=stop)
    if ref.trajectory.interrupted:
        return None
    path = plot_angles(
        {"mujoco": exp.trajectory, "analytic": ref.trajectory},
        out / "overlay_mujoco_vs_analytic.png",
        title="MuJoCo rig vs analytic model: the difference is model mismatch",
        scenario=exp.scenario.faults,
    )
    return {"overlay": path}


def _video(
    exp: Experiment,
    out: Path,
    gains: Any,
    logger: Any,
    stop: Callable[[], bool],
    report: Progress,
    *,
    worker_init: Callable[[], None] | None = None,
) -> dict[str, Path] | None:
    """The video of the run's own rig in the scene; None if a stop request cut it short
    (then no video file exists: render_video writes it under a temporary name)."""
    from heli_mj.records.video import render_video, scene_model

    xml = exp.run.xml
    model = scene_model(xml) if xml is not None else exp.plant.model
    info = render_video(
        model,
        exp.trajectory,
        out / "video.mp4",
        u_max=exp.run.params.u_max,
        on_frame=logger.write_camera_h264 if logger is not None else None,
        stop_requested=stop,
        worker_init=worker_init,
        scenario=exp.scenario.faults,
    )
    if info.interrupted:
        return None
    return {"video": info.path}


__all__ = [
    "PHASES",
    "RUN_FILES",
    "RunFolderError",
    "RunResult",
    "atomic_write",
    "prepare_folder",
    "record_run",
]
