"""Compile (first use on a machine) or load (numba's cache) the closed loop, as one step.

The CLI calls :func:`prepare` once the inputs of a job are checked, so that a cold
compile is announced and shown with a progress bar instead of stalling the first
control period; a second process loads everything from the cache in about a second.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from heli_mj.loop import kernel


def prepare(progress: Callable[[str, int, int], None] | None = None) -> dict[str, float]:
    """Compile (first use) or load (numba's cache) the compiled loop and the built-in tick.

    Args:
        progress: called with ``(what, done, total)`` before and after each piece.

    Returns:
        Seconds per piece; a warm cache makes each a fraction of a second.
    """
    from heli_mj_controllers.designs import ftc_tick

    pieces: list[tuple[str, Callable[[], Any]]] = [
        ("built-in controller (NUIO + SMC)", lambda: kernel.compiled_tick(ftc_tick)),
        ("closed loop (sensor chain, command path, faults, plants)", kernel.compiled_run_block),
        ("stages of the plain loop (Python controllers)", _warm_plain_stages),
    ]
    seconds: dict[str, float] = {}
    for i, (what, build) in enumerate(pieces):
        if progress is not None:
            progress(what, i, len(pieces))
        t0 = time.perf_counter()
        build()
        seconds[what] = time.perf_counter() - t0
    if progress is not None:
        progress("", len(pieces), len(pieces))
    return seconds


def _warm_plain_stages() -> None:
    """Compile (or load) the stages the plain loop calls from Python, on both plants."""
    import numpy as np

    from heli_mj.loop.simulate import simulate
    from heli_mj.plants.analytic import AnalyticPlant
    from heli_mj.plants.mujoco_rig import MujocoPlant
    from heli_mj_controllers.faults import Scenario

    class Hold:
        Ts = 1e-3

        def reset(self) -> None:
            pass

        def step(self, t: float, y: Any, r: Any) -> Any:
            return np.zeros(2)

    for plant in (AnalyticPlant(), MujocoPlant()):
        simulate(plant, Hold(), Scenario("warm-up"), np.zeros(4), 2e-3)


def is_prepared() -> bool:
    """Whether this process has the compiled loop in memory already."""
    return "block" in kernel._COMPILED


def cache_is_warm() -> bool:
    """Whether numba's cache on disk holds the compiled loop of this source (quick prepare)."""
    from heli_mj_controllers._jit import cache_dir

    # numba keeps each source file's cache in a subfolder named after the file's path
    # (another checkout of the same source has its own): look in this one's
    try:
        from numba.core.caching import _CacheLocator

        where = cache_dir() / _CacheLocator.get_suitable_cache_subpath(kernel.__file__)
    except (ImportError, AttributeError):  # another numba: any entry will do
        where = cache_dir()
    return any(where.glob("**/kernel.run_block-*.nbc"))
