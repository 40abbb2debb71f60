"""The speed of a Python controller in the plain loop (the bench's LQR example row) and
its profile on the example's own trajectory: the loop replaying the example's commands
(the loop's own cost), then with the example's signals (their copy), then the example
itself (``docs/controllers.md``, "A fast Python controller")."""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Any

import numpy as np

from heli_mj.bench.rows import Row, best


def python_controller_rows(
    plant: Any,
    user: Any,
    faults: Any,
    x0: np.ndarray,
    duration: float,
    kw: dict[str, Any],
    bare: Row,
    repeat: int,
) -> list[Row]:
    """The LQR example in the plain loop, and its profile on the very same trajectory:
    the loop replaying the example's own commands (one list lookup a period: the loop's
    own cost), then with the example's last signals as well (their copy). Each
    controller's first whole run warms it and is checked to be the example's whole
    trajectory: a run that ended early, or another run, would read as fast."""
    from heli_mj.loop.simulate import simulate

    simulate(plant, user, faults, x0, 0.1, **kw)  # warm: first calls, caches
    reference = simulate(plant, user, faults, x0, duration, **kw)
    commands = reference.u_ctrl.tolist()
    last_signals = {key: list(value) for key, value in user.signals().items()}

    class Replay:
        """The example's commands, replayed: the same trajectory at no cost of its own."""

        name = "replay"
        Ts = user.Ts

        def reset(self) -> None:
            self.k = 0

        def step(self, t: float, y: np.ndarray, r: np.ndarray) -> list[float]:
            u = commands[self.k]
            self.k += 1
            return u

    class ReplayWithSignals(Replay):
        signal_shapes = user.signal_shapes

        def signals(self) -> dict[str, list[float]]:
            return last_signals

    whole = reference.n == int(round(duration / user.Ts))
    rows = []
    for name, controller, note in (
        (
            "MuJoCo plain loop, the LQR example's commands replayed",
            Replay(),
            "the plain loop's own cost: the same trajectory, a list lookup a period",
        ),
        (
            "MuJoCo plain loop, replayed with the LQR example's signals",
            ReplayWithSignals(),
            "the same, plus the copy of its 6 signals a period",
        ),
        (
            "Python controller (LQR example) in the plain loop / bare mj_step",
            user,
            "examples/controllers/lqr.py: its own code plus the loop (the two rows above)",
        ),
    ):
        traj = simulate(plant, controller, faults, x0, duration, **kw)  # warms, is checked
        same = traj.n == reference.n and np.array_equal(traj.x, reference.x)
        run = functools.partial(simulate, plant, controller, faults, x0, duration, **kw)
        wall = best(run, max(repeat, 2))
        row = Row(name, wall, duration, note)
        if whole and same:
            row.ratio = bare.wall_s / row.wall_s
        else:  # a shorter or another run is no measure of the loop
            row.note = "not comparable: the run " + (
                "ended early" if not whole else "left the example's trajectory"
            )
        rows.append(row)
    rows[-1].target = (">=", 0.6)
    return rows


def lqr_example(cfg: Any) -> Any:
    path = Path(__file__).resolve().parents[2] / "examples" / "controllers" / "lqr.py"
    if not path.is_file():
        return None
    from heli_mj.loop.factory import load_controller
    from heli_mj_controllers.params import NOMINAL

    return load_controller(f"{path}:make", NOMINAL, cfg.dt_control)
