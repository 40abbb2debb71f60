"""Measure what MCAP logging costs: ``python tools/mcap_speed.py [--quick]``.

It runs the main job's closed loop once (MuJoCo rig, case 3, 20 s, compiled), then writes
that trajectory with every :class:`~heli_mj.records.mcap.RunLogger` write path and
compression. Rows go in blocks of 1000, as the loop streams them, with the rig model's
``/tf`` and ``/scene`` and the controller's ``/controller``. For each it prints the time
per message (best of ``--repeat``). The closed loop's ratios to the bare ``mj_step`` loop
(without logging and with full-rate logging) are ``heli-mj bench``'s, which times that
loop itself. Times are process CPU time (``--wall`` for wall-clock time), which other
jobs on a shared machine disturb less; still, compare only numbers printed by one run.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from collections.abc import Callable
from pathlib import Path


def _best(fn: Callable[[], object], repeat: int) -> float:
    """Least time of ``repeat`` calls, s, on the clock chosen in :func:`main`."""
    times = []
    for _ in range(repeat):
        t0 = _clock()
        fn()
        times.append(_clock() - t0)
    return min(times)


_clock = time.process_time


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python tools/mcap_speed.py", description=__doc__.split("\n")[0]
    )
    parser.add_argument("--quick", action="store_true", help="2 s instead of 20 s")
    parser.add_argument("--repeat", type=int, default=5, help="best of this many (default 5)")
    parser.add_argument(
        "--wall",
        action="store_true",
        help="wall-clock time instead of process CPU time (the default, "
        "which other jobs on a shared machine disturb less)",
    )
    args = parser.parse_args(argv)
    global _clock
    _clock = time.perf_counter if args.wall else time.process_time

    from heli_mj.jobs.experiment import RunConfig, run_experiment
    from heli_mj.records.mcap import RunLogger, default_metadata, read_summary

    duration = 2.0 if args.quick else 20.0
    cfg = RunConfig(plant="mujoco", duration=duration)
    exp = run_experiment(cfg)  # compiles the loop, and is the trajectory to write
    traj, model = exp.trajectory, exp.plant.model
    shapes = {k: v.shape[1:] for k, v in traj.signals.items()}
    tmp = Path(tempfile.mkdtemp(prefix="heli-mj-mcap-speed-"))

    def write_all(path: Path, **kw: object) -> Callable[[], None]:
        def go() -> None:
            with RunLogger(
                path, metadata=default_metadata(), model=model, signal_shapes=shapes, **kw
            ) as log:
                for start in range(0, traj.n, 1000):
                    log.write(traj, start, min(traj.n, start + 1000))

        return go

    kind = "wall" if args.wall else "cpu"
    print(
        f"{traj.n} rows ({duration:g} s at {1 / traj.dt:g} Hz); best of {args.repeat}, {kind} time"
    )
    print(
        f"{'write path':<10} {'compression':<12} {'messages':>9} {kind + ' s':>8} "
        f"{'us/message':>11} {'MB':>6}"
    )
    for path, compression in (
        ("chunk", "zstd"),
        ("chunk", "lz4"),
        ("chunk", "none"),
        ("public", "zstd"),
        ("protobuf", "zstd"),
    ):
        out = tmp / f"{path}-{compression}.mcap"
        repeat = args.repeat if path == "chunk" else max(1, args.repeat // 3)
        wall = _best(write_all(out, write_path=path, compression=compression), repeat)
        count = read_summary(out)["message_count"]
        print(
            f"{path:<10} {compression:<12} {count:>9} {wall:>8.4f} "
            f"{1e6 * wall / count:>11.2f} {out.stat().st_size / 1e6:>6.1f}"
        )

    print("the closed loop's ratios to bare mj_step, with and without logging: heli-mj bench")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
