"""Requirements on a run: STL formulas over the named signals of its trajectory.

A study file names its requirements (``[requirements]``, ``docs/falsify.md``), e.g.::

    [requirements]
    settle = "always[10:20](abs(elev_err_deg) <= 1 and abs(pitch_err_deg) <= 1)"
    off_stops = "always(elev_stop_margin_deg > 0 and pitch_stop_margin_deg > 0)"
    fault_tracked = "always((since_fault_s >= 3) -> (abs(fe_front) <= 0.5 and abs(fe_back) <= 0.5))"

and every run of the study stores the robustness of each (:func:`evaluate`): the signed
margin by which the run satisfies (> 0) or violates (< 0) it, in the units of the
compared signals. The formulas are parsed and checked once (:func:`compile_requirements`);
the runs evaluate them with :mod:`heli_mj.records.stl`.

Signals (:data:`SIGNALS`) are sampled once per control period, row ``k`` at
``t = k * dt_control``, as the trajectory records them (``heli_mj.records.trajectory``).
A run that diverged ends early; its signals are held at their last recorded sample to
the requested duration, so a requirement on a later window sees the state where the run
ran away (and a diverged run is never vacuously good). A signal the run does not have
(``fhat_*`` of a controller without a fault estimate) is NaN, and so is the robustness
of every requirement that reads it (stored as null, shown as ``n/a``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from heli_mj.records import stl
from heli_mj.records.stl import STLError

_DEG = 180.0 / math.pi


@dataclass(frozen=True)
class _Ctx:
    traj: Any  # Trajectory
    n: int  # samples to the requested duration
    dt: float
    u_max: float  # V, the plant's input limit
    elev_limit_deg: float
    pitch_limit_deg: float
    fault_onset_s: float  # first actuator-fault onset (inf: none)


def _held(a: np.ndarray, n: int) -> np.ndarray:
    """``a`` (rows per period) to ``n`` rows: a short record holds its last row."""
    m = a.shape[0]
    if m == n:
        return a
    if m == 0:
        return np.full((n, *a.shape[1:]), np.nan)
    if m > n:
        return a[:n]
    return np.concatenate([a, np.repeat(a[-1:], n - m, axis=0)])


def _col(attr: str, i: int, scale: float = 1.0) -> Callable[[_Ctx], np.ndarray]:
    def get(c: _Ctx) -> np.ndarray:
        value = getattr(c.traj, attr)[:, i]
        return _held(value * scale if scale != 1.0 else value, c.n).astype(np.float64)

    return get


def _err(i: int) -> Callable[[_Ctx], np.ndarray]:
    return lambda c: _held((c.traj.x[:, i] - c.traj.r[:, i]) * _DEG, c.n)


def _fe(i: int) -> Callable[[_Ctx], np.ndarray]:
    return lambda c: _held(c.traj.f0[:, i] - c.traj.fhat[:, i], c.n)


def _contact(i: int | None) -> Callable[[_Ctx], np.ndarray]:
    def get(c: _Ctx) -> np.ndarray:
        k = c.traj.contact
        hit = np.any(k, axis=1) if i is None else k[:, i]
        return _held(hit.astype(np.float64), c.n)

    return get


def _stop_margin(i: int) -> Callable[[_Ctx], np.ndarray]:
    def get(c: _Ctx) -> np.ndarray:
        limit = c.elev_limit_deg if i == 0 else c.pitch_limit_deg
        return _held(limit - np.abs(c.traj.x[:, i]) * _DEG, c.n)

    return get


#: name -> (unit, meaning, how to read it from a run)
SIGNALS: dict[str, tuple[str, str, Callable[[_Ctx], np.ndarray]]] = {
    "t": ("s", "time", lambda c: np.arange(c.n) * c.dt),
    "elev_deg": ("deg", "elevation (true state)", _col("x", 0, _DEG)),
    "pitch_deg": ("deg", "pitch (true state)", _col("x", 1, _DEG)),
    "travel_deg": ("deg", "travel (true state; 0 on the analytic model)", _col("x", 4, _DEG)),
    "elev_rate_deg_s": ("deg/s", "elevation rate", _col("x", 2, _DEG)),
    "pitch_rate_deg_s": ("deg/s", "pitch rate", _col("x", 3, _DEG)),
    "travel_rate_deg_s": ("deg/s", "travel rate", _col("x", 5, _DEG)),
    "elev_ref_deg": ("deg", "elevation reference", _col("r", 0, _DEG)),
    "pitch_ref_deg": ("deg", "pitch reference", _col("r", 1, _DEG)),
    "elev_err_deg": ("deg", "elevation minus its reference", _err(0)),
    "pitch_err_deg": ("deg", "pitch minus its reference", _err(1)),
    "elev_meas_deg": ("deg", "elevation as measured (what the controller saw)", _col("y", 0, _DEG)),
    "pitch_meas_deg": ("deg", "pitch as measured", _col("y", 1, _DEG)),
    "u_cmd_front": ("V", "controller output, front motor (u_ctrl)", _col("u_ctrl", 0)),
    "u_cmd_back": ("V", "controller output, back motor", _col("u_ctrl", 1)),
    "u0_front": ("V", "command after the command path (limit, slew, delay)", _col("u0", 0)),
    "u0_back": ("V", "command after the command path, back", _col("u0", 1)),
    "u_front": ("V", "applied input sat(u0 + fa), front", _col("u", 0)),
    "u_back": ("V", "applied input, back", _col("u", 1)),
    "u_max": ("V", "the plant's input limit (a constant)", lambda c: np.full(c.n, c.u_max)),
    "fa_front": ("V", "actuator fault v - u0, front", _col("fa", 0)),
    "fa_back": ("V", "actuator fault, back", _col("fa", 1)),
    "f0_front": ("V", "composite fault u - u0 of eqs. (2)/(4), front", _col("f0", 0)),
    "f0_back": ("V", "composite fault, back", _col("f0", 1)),
    "fhat_front": ("V", "fault estimate, front (NaN without an estimator)", _col("fhat", 0)),
    "fhat_back": ("V", "fault estimate, back", _col("fhat", 1)),
    "fe_front": ("V", "fault-estimate error f0 - fhat, front", _fe(0)),
    "fe_back": ("V", "fault-estimate error, back", _fe(1)),
    "at_stop": ("1", "1 while either axis is at a mechanical stop, else 0", _contact(None)),
    "at_stop_elev": ("1", "1 while the elevation axis is at a stop", _contact(0)),
    "at_stop_pitch": ("1", "1 while the pitch axis is at a stop", _contact(1)),
    "elev_stop_margin_deg": ("deg", "elevation stop limit minus abs(elevation)", _stop_margin(0)),
    "pitch_stop_margin_deg": ("deg", "pitch stop limit minus abs(pitch)", _stop_margin(1)),
    "since_fault_s": (
        "s",
        "time since the first actuator-fault onset (negative before "
        "it; -inf in a scenario without faults)",
        lambda c: np.arange(c.n) * c.dt - c.fault_onset_s,
    ),
}
SIGNAL_NAMES = frozenset(SIGNALS)


class RunSignals(Mapping[str, np.ndarray]):
    """The signals of one run, computed when first read."""

    def __init__(self, ctx: _Ctx) -> None:
        self._ctx = ctx
        self._cache: dict[str, np.ndarray] = {}

    @property
    def n(self) -> int:
        return self._ctx.n

    @property
    def dt(self) -> float:
        return self._ctx.dt

    def __getitem__(self, name: str) -> np.ndarray:
        if name not in self._cache:
            with np.errstate(invalid="ignore"):
                self._cache[name] = np.ascontiguousarray(
                    SIGNALS[name][2](self._ctx), dtype=np.float64
                )
        return self._cache[name]

    def __iter__(self) -> Iterator[str]:
        return iter(SIGNALS)

    def __len__(self) -> int:
        return len(SIGNALS)


def run_signals(
    traj: Any,
    *,
    dt: float,
    duration: float,
    u_max: float = 12.0,
    elev_limit_deg: float = 31.75,
    pitch_limit_deg: float = 32.0,
    fault_onset_s: float = math.inf,
) -> RunSignals:
    """The signals of the trajectory ``traj`` (:class:`~heli_mj.records.trajectory.Trajectory`),
    ``round(duration / dt)`` samples each (a short record held at its last row)."""
    n = max(int(round(duration / dt)), 1)
    return RunSignals(
        _Ctx(
            traj,
            n,
            float(dt),
            float(u_max),
            float(elev_limit_deg),
            float(pitch_limit_deg),
            float(fault_onset_s),
        )
    )


def experiment_signals(exp: Any) -> RunSignals:
    """The signals of an :class:`~heli_mj.jobs.experiment.Experiment`."""
    cfg = exp.config
    params = cfg.plant_heli_params()
    onsets = [c.onset for c in exp.scenario.faults.components]
    return run_signals(
        exp.trajectory,
        dt=cfg.dt_control,
        duration=cfg.duration,
        u_max=params.u_max,
        elev_limit_deg=params.elev_limit_deg,
        pitch_limit_deg=params.pitch_limit_deg,
        fault_onset_s=min(onsets) if onsets else math.inf,
    )


@dataclass(frozen=True)
class Requirement:
    """A named, parsed and checked formula."""

    name: str
    text: str
    node: stl.Node
    horizon_s: float  # how far ahead of t = 0 it looks (s)

    def robustness(self, signals: RunSignals) -> float:
        """The robustness of this requirement on one run (at t = 0)."""
        return stl.robustness(self.node, signals, signals.dt, signals.n)

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "text": self.text,
            "horizon_s": self.horizon_s,
            "signals": sorted(self.node.signals()),
        }


NAME_CHARS = frozenset("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_")


def compile_requirement(name: str, text: str, *, dt: float, duration: float) -> Requirement:
    """Parse and check one requirement for runs of ``duration`` s sampled every ``dt`` s.

    Raises:
        STLError: a bad name or formula, a bound that is not a whole number of control
            periods, or a formula that looks further ahead than a run lasts.
    """
    if not name or not set(name) <= NAME_CHARS or name[0].isdigit():
        raise STLError(f"the name {name!r} must be letters, digits and _ (not first a digit)")
    node = stl.parse(text, SIGNAL_NAMES)
    stl.check_sampling(node, dt)
    h = stl.horizon(node, dt)
    if h > duration + 1e-9:
        raise STLError(
            f"looks {h:g} s ahead but a run lasts {duration:g} s (duration); shorten its intervals"
        )
    return Requirement(name, text, node, h)


def compile_requirements(
    table: Mapping[str, str], *, dt: float, duration: float
) -> tuple[Requirement, ...]:
    """Every requirement of ``table`` (name -> formula), in order.

    Raises:
        STLError: ``<name>: <what>`` for the first bad one.
    """
    out = []
    for name, text in table.items():
        try:
            out.append(compile_requirement(name, text, dt=dt, duration=duration))
        except STLError as exc:
            raise STLError(f"{name}: {exc}") from None
    return tuple(out)


def evaluate(requirements: Sequence[Requirement], signals: RunSignals) -> dict[str, float]:
    """The robustness of each requirement on one run: name -> value (NaN: n/a)."""
    return {r.name: r.robustness(signals) for r in requirements}
