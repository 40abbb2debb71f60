"""The seeds behind the paper's claims, and the per-seed sample the claims read.

Seeds (:func:`seed_settings`): the first seed is the paper's setting (the run the
report's figures show); every other seed also draws, from its own stream, a fault onset
delay (:data:`ONSET_SHIFT_S`), an initial pose around the paper's 30/18 deg
(:data:`POSE_SPREAD_DEG`) and plant parameters within the precision Table 2 prints
(:data:`TABLE2_TOLERANCE`), besides its own sensor noise: the claims are statements
about designs, and a design's advantage that a 0.001 noise seed alone can show is not
one a rig would see.

Per-seed sample (:func:`sample`, units in the key): the metrics of
:mod:`heli_mj.records.metrics` that the claims read, and four computed from the
trajectory because the claims need them and the metrics file has none:

- ``settling_censored_s``: ``settling_time_s``, a run that never settles counting
  as the run's duration;
- ``overshoot_deg``: the largest excursion of either angle past zero, against the
  sign of its initial value (both start positive: 30 and 18 deg);
- ``iae5_deg_s``: integral of ``|elevation| + |pitch|`` over the first 5 s;
- ``effort_rms_V``: RMS of the applied input of both motors over the whole run.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from heli_mj.records.trajectory import Trajectory

ONSET_SHIFT_S = (0.0, 1.0)  #: fault onset delay of a seed other than the first, s (uniform)
POSE_SPREAD_DEG = 1.5  #: initial elevation and pitch: the paper's 30 / 18 deg +- this (uniform)
#: Half a unit of the last digit Table 2 prints, per parameter (the plant's values are
#: uniform within +- this; the controller keeps the nominal design).
TABLE2_TOLERANCE = {
    "J_eps": 0.005,
    "J_p": 0.00005,
    "K_f": 0.05,
    "m_h": 0.005,
    "L_a": 0.005,
    "L_h": 0.0005,
}
SEED_STREAM = 0x5EED  #: first word of each seed's SeedSequence for the varied settings
SEED_VARIATION = (
    "the first seed is the paper's setting; every other seed draws its own sensor noise, a "
    f"fault onset delay uniform in [{ONSET_SHIFT_S[0]:g}, {ONSET_SHIFT_S[1]:g}] s, an initial "
    f"pose of 30 and 18 deg +- {POSE_SPREAD_DEG:g} deg (uniform), and plant parameters uniform "
    "within half a unit of the last digit Table 2 prints ("
    + ", ".join(f"{k} +- {v:g}" for k, v in TABLE2_TOLERANCE.items())
    + "; the controllers keep the "
    "nominal design)"
)

IAE_WINDOW_S = 5.0  #: window of the transient integral, s
SAMPLE_KEYS = (
    "seed",
    "varied",
    "rms_elev_last10_deg",
    "rms_pitch_last10_deg",
    "settling_time_s",
    "settling_censored_s",
    "overshoot_deg",
    "iae5_deg_s",
    "effort_rms_V",
    "sat_fraction",
    "stop_hit",
    "stop_time_s",
    "fe_rms_V",
    "diverged",
)

#: ``(source, case, design) -> [per-seed sample, ...]`` (:func:`sample`)
Samples = Mapping[tuple[str, str, str], Sequence[Mapping[str, Any]]]


def transient_metrics(traj: Trajectory) -> dict[str, float]:
    """``overshoot_deg``, ``iae5_deg_s`` and ``effort_rms_V`` of one run (module docstring).

    An angle that starts at exactly zero has no "past zero"; its largest excursion counts.
    """
    angles = np.degrees(traj.x[:, :2])
    sign = np.sign(angles[0]) if traj.n else np.zeros(2)
    past = np.where(sign != 0.0, -sign * angles, np.abs(angles)) if traj.n else angles
    overshoot = float(max(0.0, np.max(past))) if traj.n else math.nan
    dt = float(traj.meta.get("dt_control", traj.dt))
    early = traj.t < IAE_WINDOW_S - 1e-9
    iae = float(np.sum(np.abs(angles[early])) * dt)
    effort = float(np.sqrt(np.mean(traj.u * traj.u))) if traj.n else math.nan
    return {"overshoot_deg": overshoot, "iae5_deg_s": iae, "effort_rms_V": effort}


def seed_settings(seed: int, first_seed: int) -> dict[str, Any]:
    """The RunConfig settings that seed ``seed`` varies besides its noise (module docstring):
    none for ``first_seed`` (the paper's setting), else ``fault_shift_s``, ``x0_deg`` and
    ``plant_params``, drawn from ``SeedSequence([SEED_STREAM, seed])``."""
    if seed == first_seed:
        return {}
    from heli_mj_controllers.params import NOMINAL, initial_state

    rng = np.random.default_rng(np.random.SeedSequence([SEED_STREAM, int(seed)]))
    shift = float(rng.uniform(*ONSET_SHIFT_S))
    pose = np.degrees(np.asarray(initial_state(), dtype=float)[:2])
    pose = pose + rng.uniform(-POSE_SPREAD_DEG, POSE_SPREAD_DEG, 2)
    params = {
        k: float(getattr(NOMINAL, k) + rng.uniform(-tol, tol))
        for k, tol in TABLE2_TOLERANCE.items()
    }
    return {
        "fault_shift_s": shift,
        "x0_deg": [float(pose[0]), float(pose[1]), 0.0, 0.0],
        "plant_params": params,
    }


def sample(
    metrics: Mapping[str, Any],
    traj: Trajectory,
    duration: float,
    seed: int,
    varied: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """The per-seed record the claims read (:data:`SAMPLE_KEYS`); ``varied``: the settings
    the seed varied (:func:`seed_settings`), kept with it."""
    settle = metrics.get("settling_time_s")
    out = {k: metrics.get(k) for k in SAMPLE_KEYS if k in metrics}
    out.update(transient_metrics(traj))
    out["seed"] = int(seed)
    out["varied"] = dict(varied or {})
    out["settling_censored_s"] = float(duration) if settle is None else float(settle)
    return {k: out.get(k) for k in SAMPLE_KEYS}
