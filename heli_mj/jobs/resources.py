"""What a job will need (memory, disk), estimated up front and refused if the machine lacks it.

A run keeps its whole trajectory in memory (one row per control period) and streams
it to the MCAP log; a study keeps the plan of all its runs and one run per worker.
Nothing here bounds a job by a fixed number: the estimate is compared with what this
machine has now (``MemAvailable`` of ``/proc/meminfo``, the free space of the output's
file system), so a long run on a large machine goes ahead and the same run on a small
one is refused with its size instead of being killed half-way.

The per-sample figures are measured, not derived (``docs/robustness.md`` has the
commands): ``heli-mj run --duration 20`` and ``--duration 200`` on both plants differ
by 0.74 kB of peak memory and 480 B of MCAP per control period; the constants below
carry a margin over those. A run's disk counts its MCAP (with the controller's signals
and the camera topic), plots and video; ``tests/test_files.py`` measures the folders of
several run shapes (a 2000-wide controller signal among them) against the estimate.

``HELI_MJ_NO_RESOURCE_CHECK=1`` skips the check (the error says so).
"""

from __future__ import annotations

import math
import os
import shutil
from dataclasses import dataclass
from pathlib import Path

from heli_mj.settings import ConfigError

#: Environment variable that turns the check off.
OVERRIDE = "HELI_MJ_NO_RESOURCE_CHECK"

BASE_MEMORY_B = 500e6  # B, the process with MuJoCo, numba and matplotlib loaded
MEMORY_PER_PERIOD_B = 1200.0  # B per control period (trajectory, noise, plots); measured 740
MCAP_PER_PERIOD_B = 700.0  # B per control period of MCAP; measured 520 (analytic, 20 s)
# and 530 (MuJoCo, 6 s, camera topic aside)
SIGNAL_VALUE_MCAP_B = 12.0  # B of MCAP per controller signal value per period; measured
# 9.8 (a 2000-wide signal of random doubles: nothing to compress)
SIGNAL_VALUE_MEMORY_B = 8.0  # B of trajectory per controller signal value per period
VIDEO_PER_SECOND_B = 200e3  # B per simulated second of video: the mp4 and the MCAP's
# camera topic hold the same H.264 stream; measured 68 kB/s each (MuJoCo, 6 s)
RUN_FILES_B = 100e3  # B of config.json, gains, scenario, layout, MCAP attachments
PLOT_B = 150e3  # B per plot (angles, efforts, fault estimates, overlay);
# measured 52-113 kB
PLAN_PER_RUN_B = 4e3  # B of parent memory per planned study run (spec, config, row)
STORE_PER_RUN_B = 2e3  # B of study.sqlite and results.parquet per run; measured ~1 kB


class ResourceError(ConfigError):
    """A job larger than this machine can take (one line, with the size and the override)."""


@dataclass(frozen=True)
class Needs:
    """What a job needs: a description for the message, memory and disk in bytes."""

    what: str
    memory_b: float
    disk_b: float
    shorten: str  # how to make the job smaller


def run_needs(
    duration_s: float,
    dt_control_s: float,
    *,
    mcap: bool = True,
    video: bool = False,
    runs_in_memory: int = 1,
    plots: int = 0,
    signal_values: int = 0,
) -> Needs:
    """The needs of one run of ``duration_s`` at ``dt_control_s`` (``runs_in_memory``
    runs of it side by side, as the overlay run or a pool of study workers holds), with
    ``plots`` pictures and a controller that logs ``signal_values`` numbers per period
    (the sum of the sizes of its ``signal_shapes``)."""
    periods = math.ceil(duration_s / dt_control_s)
    memory = BASE_MEMORY_B + runs_in_memory * periods * (
        MEMORY_PER_PERIOD_B + signal_values * SIGNAL_VALUE_MEMORY_B
    )
    disk = (
        (
            periods * (MCAP_PER_PERIOD_B + signal_values * SIGNAL_VALUE_MCAP_B) + RUN_FILES_B
            if mcap
            else 0.0
        )
        + (duration_s * VIDEO_PER_SECOND_B if video else 0.0)
        + plots * PLOT_B
    )
    return Needs(
        f"a run of {duration_s:g} s at a {dt_control_s * 1e3:g} ms control period "
        f"({periods:,} periods)",
        memory,
        disk,
        "shorten --duration",
    )


def study_needs(
    runs: int, duration_s: float, dt_control_s: float, workers: int, log_runs: bool
) -> Needs:
    """The needs of a study of ``runs`` runs on ``workers`` worker processes."""
    one = run_needs(duration_s, dt_control_s, mcap=log_runs)
    memory = BASE_MEMORY_B + runs * PLAN_PER_RUN_B + workers * one.memory_b
    disk = runs * (STORE_PER_RUN_B + (one.disk_b if log_runs else 0.0))
    return Needs(
        f"a study of {runs:,} runs of {duration_s:g} s on {workers} worker(s)"
        + (" with every run logged" if log_runs else ""),
        memory,
        disk,
        "split the study, shorten its runs"
        + (", drop --log-runs" if log_runs else "")
        + " or use fewer --jobs",
    )


def available_memory_b() -> float | None:
    """``MemAvailable`` in bytes, or None where ``/proc/meminfo`` does not say."""
    try:
        with open("/proc/meminfo", encoding="ascii") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return float(line.split()[1]) * 1024.0
    except OSError:
        pass
    return None


def free_disk_b(path: Path) -> float | None:
    """Free bytes on the file system that ``path`` (or its nearest existing parent) is on."""
    p = Path(path).absolute()
    try:
        while not p.exists() and p != p.parent:
            p = p.parent
        usage = shutil.disk_usage(p)
    except OSError:  # a name too long: the folder's own check says so
        return None
    # /proc, /sys and the like report no size at all: not a place to judge by its space
    return float(usage.free) if usage.total > 0 else None


def _size(b: float) -> str:
    for unit, scale in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6)):
        if b >= scale:
            return f"{b / scale:.3g} {unit}"
    return f"{b / 1e3:.3g} kB"


def check(
    needs: Needs, out: Path, *, memory_b: float | None = None, disk_b: float | None = None
) -> None:
    """Refuse ``needs`` if it exceeds this machine's available memory or ``out``'s free disk.

    Args:
        needs: From :func:`run_needs` or :func:`study_needs`.
        out: Where the job writes.
        memory_b, disk_b: What is available (default: measured now).

    Raises:
        ResourceError: One line with the size, what is available and how to go ahead.
    """
    if os.environ.get(OVERRIDE, "") not in ("", "0"):
        return
    memory_b = available_memory_b() if memory_b is None else memory_b
    disk_b = free_disk_b(out) if disk_b is None else disk_b
    tail = f"; {needs.shorten}, or set {OVERRIDE}=1 to try anyway"
    if memory_b is not None and needs.memory_b > memory_b:
        raise ResourceError(
            f"{needs.what} needs about {_size(needs.memory_b)} of memory and "
            f"{_size(memory_b)} is available{tail}"
        )
    if disk_b is not None and needs.disk_b > disk_b:
        raise ResourceError(
            f"{needs.what} writes about {_size(needs.disk_b)} and {out} has "
            f"{_size(disk_b)} free{tail}"
        )


__all__ = [
    "OVERRIDE",
    "Needs",
    "ResourceError",
    "available_memory_b",
    "check",
    "free_disk_b",
    "run_needs",
    "study_needs",
]
