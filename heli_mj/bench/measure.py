"""``heli-mj bench``: speeds measured in one run, as ratios, never as test assertions.

Each row simulates the paper's Case 3 (integrated design, corrected gains) unless it
says otherwise. A row's ratio compares it with a reference measured in the same run on
the same machine (bare ``mj_step`` on the rig for the loops, the single-run rate for
studies, the simulation itself for the whole job), so the targets (from the issues)
mean the same on any machine; the absolute figures do not. Nothing here prints:
:func:`run_bench` reports progress through a callback and returns the table.
"""

from __future__ import annotations

import functools
import importlib
import json
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import mujoco
import numpy as np

from heli_mj.bench.python_controller import lqr_example, python_controller_rows
from heli_mj.bench.rows import Row, best
from heli_mj.settings import PlantName

if TYPE_CHECKING:
    from heli_mj.resolved import ResolvedRun


def _case3(plant_name: PlantName, duration: float) -> ResolvedRun:
    """The paper's Case 3 (integrated design, corrected gains) on ``plant_name``,
    resolved once (:func:`heli_mj.resolved.resolve_run`)."""
    from heli_mj.jobs.experiment import RunConfig
    from heli_mj.resolved import resolve_run

    return resolve_run(RunConfig(plant=plant_name, duration=duration))


def bare_mj_step(duration: float, repeat: int) -> tuple[Row, Row]:
    """The rig alone: a Python loop of single ``mj_step`` calls, and one C call."""
    from heli_mj.plants.rig import build_model

    m = build_model()
    d = mujoco.MjData(m)
    n = int(round(duration / m.opt.timestep))
    key = m.keyframe("home").id

    def python_loop() -> None:
        mujoco.mj_resetDataKeyframe(m, d, key)
        for _ in range(n):
            mujoco.mj_step(m, d)

    def c_loop() -> None:
        mujoco.mj_resetDataKeyframe(m, d, key)
        mujoco.mj_step(m, d, n)

    note = f"{n} physics steps of {m.opt.timestep * 1e3:g} ms"
    return (
        Row(
            "bare mj_step (rig, Python loop of single steps)",
            best(python_loop, repeat),
            duration,
            note,
        ),
        Row("bare mj_step (rig, one C call for all steps)", best(c_loop, repeat), duration, note),
    )


def closed_loops(duration: float, repeat: int, tmp: Path, bare: Row) -> tuple[list[Row], Any]:
    from heli_mj.loop.simulate import simulate
    from heli_mj.records.mcap import RunLogger, default_metadata

    run = _case3("mujoco", duration).with_model()  # the model the MCAP attaches too
    cfg, plant, ctrl, sc = run.config, run.make_plant(), run.make_controller(), run.scenario
    x0 = cfg.x0()
    kw: dict[str, Any] = {"sensor": cfg.sensor_chain(), "seed": 0}
    simulate(plant, ctrl, sc.faults, x0, 0.1, **kw)  # compile or load
    traj = None

    def compiled() -> None:
        nonlocal traj
        traj = simulate(plant, ctrl, sc.faults, x0, duration, **kw)

    rows = []
    nolog = Row("MuJoCo closed loop, no logging (compiled)", best(compiled, repeat), duration)
    nolog.ratio, nolog.target = bare.wall_s / nolog.wall_s, (">=", 0.90)
    rows.append(nolog)

    def logged() -> None:
        with RunLogger(
            tmp / "bench.mcap", metadata=default_metadata(), attachments={}, model=run.model
        ) as log:

            def write(traj: Any, start: int, stop: int) -> None:
                log.write(traj, start, stop)

            simulate(plant, ctrl, sc.faults, x0, duration, on_block=write, **kw)

    row = Row(
        "MuJoCo closed loop, full-rate MCAP logging",
        best(logged, repeat),
        duration,
        f"{(tmp / 'bench.mcap').stat().st_size / 1e6:.1f} MB",
    )
    row.ratio, row.target = bare.wall_s / row.wall_s, (">=", 0.70)
    rows.append(row)

    def plain_builtin() -> None:
        simulate(plant, ctrl, sc.faults, x0, duration, loop="plain", **kw)

    row = Row(
        "MuJoCo closed loop, plain loop, built-in design",
        best(plain_builtin, 1),
        duration,
        "the loop of Python controllers, with the built-in one in it",
    )
    row.ratio = bare.wall_s / row.wall_s
    rows.append(row)

    user = lqr_example(cfg)
    if user is not None:
        rows += python_controller_rows(plant, user, sc.faults, x0, duration, kw, bare, repeat)

    arun = _case3("analytic", duration)
    aplant, actrl, asc = arun.make_plant(), arun.make_controller(), arun.scenario
    simulate(aplant, actrl, asc.faults, x0, 0.1, **kw)
    arow = Row(
        "analytic closed loop (compiled)",
        best(lambda: simulate(aplant, actrl, asc.faults, x0, duration, **kw), max(repeat, 5)),
        duration,
    )
    per20 = arow.wall_s * 20.0 / duration
    # an absolute time, not a ratio: a figure to read, never a target (machines differ)
    arow.note = f"{1e3 * per20:.1f} ms per 20 s run"
    rows.append(arow)
    return rows, traj


def environments(duration: float, bare: Row) -> list[Row]:
    """The environments against Gymnasium's InvertedPendulum-v5 and dm_control's cartpole."""
    try:
        from heli_mj.bench import env_speed as speed
    except ImportError:
        return []
    quick = duration < 10
    rows = []
    g = speed.gymnasium_overhead(500 if quick else 4000, 3 if quick else 5)
    ovh = {k: (g[f"{k}_step"] - g[f"{k}_bare"]) * 1e6 for k in ("pendulum", "rig")}
    row = Row(
        "Gymnasium env: step cost beyond physics vs InvertedPendulum-v5",
        0.0,
        note=f"{ovh['rig']:.1f} us vs {ovh['pendulum']:.1f} us a step (RL options, "
        "1 ms); ratio = rig / pendulum",
    )
    row.ratio, row.target = ovh["rig"] / ovh["pendulum"], ("<=", 2.0)
    rows.append(row)
    row = Row(
        "Gymnasium env at a 10 ms action period (share of bare)",
        0.0,
        note=f"{g['rig10_step'] * 1e6:.0f} us a step of {g['rig10_physics_steps']:.0f} "
        "physics steps",
    )
    row.ratio, row.target = g["rig10_bare"] / g["rig10_step"], (">=", 0.85)
    rows.append(row)
    try:
        d = speed.dm_control_steps(500 if quick else 2000, 3 if quick else 5)
    except ImportError:
        d = None
    if d is not None:
        row = Row(
            "dm_control env step vs dm_control's own cartpole",
            0.0,
            note=f"{d['rig'] * 1e6:.1f} us vs {d['cartpole'] * 1e6:.1f} us a step; "
            "ratio = cartpole / rig",
        )
        row.ratio, row.target = d["cartpole"] / d["rig"], (">=", 1.0)
        rows.append(row)
    v = speed.vector_rates(16, 100 if quick else 1000, 3 if quick else 5)
    row = Row(
        "native vector env, 16 rigs: physics steps/s per core vs bare",
        0.0,
        note=f"{v['vector']:.0f} vs bare {v['bare']:.0f} steps/s",
    )
    row.ratio, row.target = v["vector"] / v["bare"], (">=", 0.8)
    rows.append(row)
    row = Row(
        "native vector env, 16 rigs: speed-up over SyncVectorEnv",
        0.0,
        note=f"SyncVectorEnv {v['sync']:.0f} physics steps/s",
    )
    row.ratio = v["vector"] / v["sync"]
    rows.append(row)
    return rows


def toolchains(duration: float, bare: Row, tmp: Path) -> list[Row]:
    """The example law of ``examples/fmu`` in-process, as an FMU and in lockstep over TCP
    (a Python and a C server), on the MuJoCo rig in the plain loop: periods per second,
    and each as a fraction of bare ``mj_step``. Skipped where fmpy, gcc or the examples
    (a source checkout) are missing."""
    import shutil
    import signal

    from heli_mj.loop.simulate import simulate

    examples = Path(__file__).resolve().parents[2] / "examples"
    if shutil.which("gcc") is None or not (examples / "fmu" / "build.py").is_file():
        return [Row("toolchain controllers", 0.0, note="skipped: needs gcc and a checkout")]
    sys.path.insert(0, str(examples / "fmu"))
    try:  # the example's own modules (build.py, pid.py), not installed packages
        fmu_build = importlib.import_module("build")
        fmu_pid = importlib.import_module("pid")
    finally:
        sys.path.pop(0)
    run = _case3("mujoco", duration)
    cfg, plant, sc = run.config, run.make_plant(), run.scenario
    x0 = cfg.x0()
    kw: dict[str, Any] = {"loop": "plain"}
    rows = []

    simulate(plant, fmu_pid.PID(cfg.dt_control), sc.faults, x0, 0.1, **kw)  # warm up

    def row(name: str, controller: Any) -> None:
        wall = best(lambda: simulate(plant, controller, sc.faults, x0, duration, **kw), 1)
        r = Row(name, wall, duration, f"{duration / cfg.dt_control / wall:,.0f} periods/s")
        r.ratio = bare.wall_s / wall
        rows.append(r)

    row(
        "MuJoCo plain loop, the example law in Python (examples/fmu/pid.py)",
        fmu_pid.PID(cfg.dt_control),
    )
    try:
        from heli_mj.loop.fmu_controller import FmuController

        fmu = FmuController(fmu_build.build_fmu(tmp, 2), cfg.dt_control)
        row("MuJoCo plain loop, the same law as an FMI 2.0 FMU (fmpy)", fmu)
    except Exception as exc:  # noqa: BLE001 - a missing extra skips the row
        rows.append(Row("FMU controller", 0.0, note=f"skipped: {exc}"))
    from heli_mj.loop.lockstep import LockstepController

    exe = tmp / "pid_server"
    subprocess.run(
        [
            "gcc",
            "-O2",
            "-ffp-contract=off",
            f"-I{examples / 'fmu'}",
            "-o",
            str(exe),
            str(examples / "lockstep" / "pid_server.c"),
        ],
        check=True,
    )
    for what, cmd in (
        ("Python", [sys.executable, str(examples / "lockstep" / "pid_server.py")]),
        ("C", [str(exe)]),
    ):
        proc = subprocess.Popen(
            [*cmd, "0"], stdout=subprocess.PIPE, text=True, start_new_session=True
        )
        try:
            port = int(proc.stdout.readline().split()[-1])  # type: ignore[union-attr]
            row(
                f"MuJoCo plain loop, the same law in lockstep over TCP ({what} process)",
                LockstepController(f"tcp://127.0.0.1:{port}", cfg.dt_control),
            )
        finally:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    return rows


def video(traj: Any, tmp: Path) -> Row:
    from heli_mj.plants.rig import build_spec
    from heli_mj.records.video import render_video, scene_model

    scene = scene_model(build_spec())  # what the run job renders: the rig in its scene
    t0 = time.perf_counter()
    info = render_video(scene, traj, tmp / "bench.mp4")
    wall = time.perf_counter() - t0
    sim = traj.n * traj.dt
    row = Row(
        "video render + H.264 encode (640x480, 30 fps)",
        wall,
        sim,
        f"{info.frames} frames of the rig in its scene, {info.workers} render process(es)",
    )
    row.ratio, row.target = wall / sim, ("<=", 0.30)
    return row


def main_job(duration: float, tmp: Path) -> Row:
    """``heli-mj run --no-video`` as a user runs it (a new process), against its simulation;
    the note says how much of it the plots, overlay and MCAP take (the same command
    without them)."""

    def command(name: str, *extra: str) -> tuple[float, Any]:
        out = tmp / name
        t0 = time.perf_counter()
        proc = subprocess.run(
            [
                sys.executable,
                "-m",
                "heli_mj.cli",
                "run",
                "--no-video",
                "--duration",
                f"{duration:g}",
                *extra,
                "--out",
                str(out),
            ],
            capture_output=True,
            text=True,
            env={**os.environ},
            timeout=600,
        )
        return time.perf_counter() - t0, (
            proc if proc.returncode != 0 else json.loads((out / "metrics.json").read_text())
        )

    wall, metrics = command("job")
    if not isinstance(metrics, dict):
        return Row(
            "heli-mj run --no-video (whole command)",
            wall,
            duration,
            f"failed: {metrics.stderr.strip()[-200:]}",
        )
    bare, _ = command("job-bare", "--no-plots", "--no-overlay-run", "--no-mcap")
    sim_wall = metrics["wall_s"]
    row = Row(
        "heli-mj run --no-video (whole command)",
        wall,
        duration,
        f"simulation {sim_wall:.2f} s of it; without plots, overlay and MCAP the "
        f"command takes {bare:.2f} s (start-up, loading the compiled loop, outputs)",
    )
    row.ratio, row.target = wall / sim_wall, ("<=", 2.0)
    return row


def studies(n_analytic: int, n_mujoco: int, duration: float, tmp: Path) -> list[Row]:
    """Study throughput against the same runs one after another in this process: the
    serial rate is measured on the first runs of the same study (its Monte Carlo draws
    make the MuJoCo runs dearer than the main job's), through the same store."""
    from heli_mj.jobs.study import bench_study
    from heli_mj.jobs.study.executors import default_jobs

    jobs = default_jobs()
    rows = []
    for plant, n in (("analytic", n_analytic), ("mujoco", n_mujoco)):
        k = max(4, n // 10)
        serial = bench_study(plant, k, duration, tmp / f"serial-{plant}", jobs=1)
        single = serial["wall_s"] / serial["runs"]
        res = bench_study(plant, n, duration, tmp / f"study-{plant}", jobs=jobs)
        rate = res["runs"] / res["wall_s"]
        row = Row(
            f"{plant} study, {n} runs of {duration:g} s, {jobs} workers",
            res["wall_s"],
            n * duration,
            f"{rate:.1f} runs/s; its first {k} runs one by one here: {1e3 * single:.0f} ms each",
        )
        row.ratio = rate / (jobs / single)
        if plant == "mujoco":
            row.target = (">=", 0.80)
        rows.append(row)
    return rows


def identification(duration: float, repeat: int) -> list[Row]:
    """``heli-mj identify``'s unit of work, a rollout (recorded voltages replayed open loop
    through the plant, :func:`heli_mj.identify.rollout.simulate`), against a study's, one
    run of the same length in this process; ratio = run wall / rollout wall (the rollouts
    per second of a fit against the study's runs per second, one worker each)."""
    from heli_mj.identify.data import ExperimentData
    from heli_mj.identify.rollout import ModelSpec, simulate
    from heli_mj.jobs.experiment import RunConfig, run_experiment

    n = int(round(duration / 1e-3)) + 1
    t = np.arange(n) * 1e-3
    v = np.zeros((n, 2))
    v[(t % 4.0) >= 2.0] = 1.0  # collective steps
    exp = ExperimentData("bench", t, v, np.zeros((n, 3)))
    rows = []
    for plant in ("analytic", "mujoco"):
        spec = ModelSpec(plant, "paper")
        simulate(spec, {}, exp)  # build and load once
        t_roll = best(functools.partial(simulate, spec, {}, exp), repeat)
        cfg = RunConfig(plant=plant, duration=duration)
        run_experiment(cfg)
        t_run = best(functools.partial(run_experiment, cfg), repeat)
        row = Row(
            f"identify rollout, {plant}, {duration:g} s",
            t_roll,
            duration,
            f"{1 / t_roll:.1f} rollouts/s; one study run of the same length here: "
            f"{1e3 * t_run:.0f} ms ({1 / t_run:.1f} runs/s)",
        )
        row.ratio = t_run / t_roll
        rows.append(row)
    return rows


def run_bench(
    quick: bool = False,
    progress: Callable[[str], None] | None = None,
    stop_requested: Callable[[], bool] | None = None,
) -> str:
    """Measure every row and return the table (``quick``: shorter runs, a smoke test)."""
    say = progress or (lambda text: None)
    stop = stop_requested or (lambda: False)
    duration = 2.0 if quick else 20.0
    repeat = 1 if quick else 3
    rows: list[Row] = []
    with tempfile.TemporaryDirectory(prefix="heli-mj-bench-") as tmpdir:
        tmp = Path(tmpdir)
        say("bench: bare mj_step")
        bare, bare_c = bare_mj_step(duration, repeat)
        rows += [bare, bare_c]
        say("bench: closed loops")
        loops, traj = closed_loops(duration, repeat, tmp, bare)
        rows += loops
        if not stop():
            say("bench: environments")
            rows += environments(duration, bare)
        if not stop():
            say("bench: controllers from other toolchains")
            rows += toolchains(duration, bare, tmp)
        if not stop():
            say("bench: video")
            try:
                rows.append(video(traj, tmp))
            except Exception as exc:  # noqa: BLE001 - a machine without EGL still gets the rest
                rows.append(Row("video render + H.264 encode", 0.0, note=f"skipped: {exc}"))
        if not stop():
            say("bench: the main job as a command")
            rows.append(main_job(duration, tmp))
        if not stop():
            say("bench: studies")
            rows += studies(100 if quick else 1000, 20 if quick else 200, duration, tmp)
        if not stop():
            say("bench: identification rollouts")
            rows += identification(duration, repeat)
    return render(rows, quick) + (
        "\nidentify rollouts: ratio = one study run's wall / one "
        "rollout's wall (rollouts/s against the study's runs/s)"
    )


def render(rows: list[Row], quick: bool) -> str:
    lines = [
        f"heli-mj bench ({'quick, ' if quick else ''}{os.cpu_count()} cores, MuJoCo "
        f"{mujoco.__version__}); best of several where repeated; ratios are measured "
        "in this run"
    ]
    lines.append(
        f"{'what':<60} {'wall s':>8} {'x real time':>11} {'ratio':>7} {'target':>8}  {'':>7}  note"
    )
    for r in rows:
        ratio = f"{r.ratio:.2f}" if r.ratio is not None else "-"
        target = f"{r.target[0]} {r.target[1]:g}" if r.target else ""
        met = {True: "met", False: "NOT met", None: ""}[r.met]
        rtf = f"{r.rtf:.1f}" if r.rtf == r.rtf else "-"
        lines.append(
            f"{r.name:<60} {r.wall_s:>8.3f} {rtf:>11} {ratio:>7} {target:>8}  {met:>7}  {r.note}"
        )
    lines.append(
        "ratios: loops and environments = bare mj_step (Python loop) wall / row wall "
        "(1 = as fast as the bare physics); video = wall / simulated time; the command = "
        "its wall / its simulation wall; studies = runs/s / (workers x one-run rate); "
        "the analytic loop has no bare counterpart: its row gives its time only"
    )
    if quick:
        lines.append("(quick mode: 2 s runs, one repeat; use 'heli-mj bench' for the real numbers)")
    return "\n".join(lines)
