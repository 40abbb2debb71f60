"""Per-run metrics, written as ``metrics.json`` beside every run.

Keys (angles in degrees, inputs in volts, times in seconds):

- ``plant``, ``case``, ``design``, ``gains``: what ran.
- ``max_abs_elev_after5_deg``, ``max_abs_pitch_after5_deg``: max |angle| for t >= 5 s.
- ``rms_elev_last10_deg``, ``rms_pitch_last10_deg``: RMS over the last 10 s of the
  requested duration (of a 20 s run: t in [10, 20) s).
- ``settling_time_s``: the time after which both |angles| stay below 1 deg; null
  if never (or if the run ended early).
- ``sat_fraction``: fraction of control periods with either applied input at its limit
  (the actuator saturation, after the fault).
- ``cmd_limit_fraction`` (only with a command limit): fraction of control periods with
  either command ``u0`` at the DAC/amplifier limit (before the fault).
- ``stop_hit``: any contact with a mechanical stop; ``stop_time_s``: total time
  with either axis at a stop; ``stop_time_elev_s``, ``stop_time_pitch_s`` per axis;
  ``first_stop_s``: time of the first contact (null if none).
- ``fe_rms_V``: RMS over t in [2, 20] s of ||f0 - f_hat||_2 (composite fault error).
- ``final_eta_hat`` (V): the SMC's adaptive switching gain at the end (eq. (17)).
- ``diverged`` (+ ``diverged_reason``), ``interrupted``, ``wall_s``.

Every key with its unit and meaning: ``docs/metrics.md``.

MuJoCo runs add (from the rig's own signals): ``travel_final_deg``,
``travel_max_abs_deg`` (the travel axis the analytic model lacks),
``max_actuator_force_N`` and ``rms_actuator_force_N`` (per motor, [front, back]: the
thrust MuJoCo applied, after ``ctrlrange`` and any motor lag) and
``max_limit_torque_Nm`` (per axis, [elevation, pitch], from the stop sensors).

A metric whose window holds no samples (a run that ended early) is null.
"""

from __future__ import annotations

import math
from typing import Any, SupportsFloat

import numpy as np

from heli_mj.records.trajectory import Trajectory

SETTLE_DEG = 1.0
METRIC_KEYS = (
    "plant",
    "case",
    "design",
    "gains",
    "max_abs_elev_after5_deg",
    "max_abs_pitch_after5_deg",
    "rms_elev_last10_deg",
    "rms_pitch_last10_deg",
    "settling_time_s",
    "sat_fraction",
    "stop_hit",
    "stop_time_s",
    "stop_time_elev_s",
    "stop_time_pitch_s",
    "first_stop_s",
    "fe_rms_V",
    "final_eta_hat",
    "diverged",
    "diverged_reason",
    "interrupted",
    "wall_s",
)
MUJOCO_KEYS = (
    "travel_final_deg",
    "travel_max_abs_deg",
    "max_actuator_force_N",
    "rms_actuator_force_N",
    "max_limit_torque_Nm",
)


def _num(value: SupportsFloat) -> float | None:
    value = float(value)
    return value if math.isfinite(value) else None


def _max_abs(a: np.ndarray) -> float | None:
    return _num(np.max(np.abs(a))) if a.size else None


def _rms(a: np.ndarray) -> float | None:
    return _num(np.sqrt(np.mean(a * a))) if a.size else None


def compute_metrics(
    traj: Trajectory,
    *,
    u_max: float,
    plant: str,
    case: str,
    design: str,
    gains: str,
    duration: float | None = None,
    command_limit: float | None = None,
) -> dict[str, Any]:
    """The metrics of one run (see the module docstring)."""
    t = traj.t
    duration = float(duration if duration is not None else traj.meta.get("duration_requested", 0.0))
    dt = float(traj.meta.get("dt_control", traj.dt))
    complete = traj.n > 0 and not traj.diverged and not traj.interrupted
    elev = np.degrees(traj.x[:, 0])
    pitch = np.degrees(traj.x[:, 1])
    after5 = t >= 5.0
    last10 = t >= duration - 10.0 - 1e-9
    settle = None
    if complete:
        outside = np.flatnonzero((np.abs(elev) >= SETTLE_DEG) | (np.abs(pitch) >= SETTLE_DEG))
        if outside.size == 0:
            settle = 0.0
        elif outside[-1] + 1 < traj.n:
            settle = float(t[outside[-1] + 1])
    at_limit = np.any(np.abs(traj.u) >= u_max - 1e-9, axis=1)
    contact = traj.contact
    any_contact = np.any(contact, axis=1)
    window = (t >= 2.0) & (t <= 20.0)
    fe = np.linalg.norm(traj.f0[window] - traj.fhat[window], axis=1)
    out = {
        "plant": plant,
        "case": case,
        "design": design,
        "gains": gains,
        "max_abs_elev_after5_deg": _max_abs(elev[after5]),
        "max_abs_pitch_after5_deg": _max_abs(pitch[after5]),
        "rms_elev_last10_deg": _rms(elev[last10]) if complete else None,
        "rms_pitch_last10_deg": _rms(pitch[last10]) if complete else None,
        "settling_time_s": settle,
        "sat_fraction": _num(np.mean(at_limit)) if traj.n else None,
        "stop_hit": bool(np.any(any_contact)),
        "stop_time_s": float(np.count_nonzero(any_contact) * dt),
        "stop_time_elev_s": float(np.count_nonzero(contact[:, 0]) * dt),
        "stop_time_pitch_s": float(np.count_nonzero(contact[:, 1]) * dt),
        "first_stop_s": float(t[np.argmax(any_contact)]) if np.any(any_contact) else None,
        "fe_rms_V": _rms(fe),
        "final_eta_hat": _num(traj.eta_hat[-1]) if traj.n else None,
        "diverged": bool(traj.diverged),
        "diverged_reason": traj.meta.get("diverged_reason"),
        "interrupted": bool(traj.interrupted),
        "wall_s": float(traj.meta.get("wall_s", float("nan"))),
    }
    if command_limit is not None and traj.n:
        at_cmd = np.any(np.abs(traj.u0) >= command_limit - 1e-9, axis=1)
        out["cmd_limit_fraction"] = _num(np.mean(at_cmd))
    if "actuator_force" in traj.extra and traj.n:
        # travel over the run's states t_1 .. t_n (the state after each period), as the
        # MuJoCo rig's own read-out after mj_step
        travel = np.degrees(np.append(traj.x[1:, 4], traj.x_final[4]))
        force = traj.extra["actuator_force"]
        limit = traj.extra["limit_force"]
        out.update(
            {
                "travel_final_deg": _num(travel[-1]),
                "travel_max_abs_deg": _max_abs(travel),
                "max_actuator_force_N": [_max_abs(force[:, i]) for i in range(2)],
                "rms_actuator_force_N": [_rms(force[:, i]) for i in range(2)],
                "max_limit_torque_Nm": [_max_abs(limit[:, i]) for i in range(2)],
            }
        )
    return out


def success(metrics: dict[str, Any], threshold_deg: float = 1.0) -> bool:
    """Both RMS over the last 10 s below ``threshold_deg`` and no divergence."""
    re, rp = metrics.get("rms_elev_last10_deg"), metrics.get("rms_pitch_last10_deg")
    return (
        not metrics.get("diverged")
        and re is not None
        and rp is not None
        and re < threshold_deg
        and rp < threshold_deg
    )
