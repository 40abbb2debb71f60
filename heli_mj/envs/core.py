"""What the dm_control and Gymnasium environments share: options, observation, reward.

An environment step is ``action_period`` (one control period by default) of heli-mj's
own loop with the agent in the controller's place, the action held: the action is the
controller's output ``u_ctrl`` (2,) in volts (``action_space="volts"``, bounded by the
rig's motor limit) or as a fraction of that limit (``"normalized"``, float32); the
command path, the actuator faults of the scenario and the plant follow exactly as in
:func:`heli_mj.loop.simulate.simulate` (:mod:`heli_mj.envs.stepping`); the observation
is what a controller would see next, through the same sensor chain (with its noise and
sensor faults).

Observation: a dict, ``y`` (6,) the measurement ``[eps, p, eps', p', lambda, lambda']``
(rad, rad/s), ``r`` (6,) the reference in the same order, ``t`` (1,) the time (s); or
(``observation="flat"``) the same 13 values end to end, float32.

Reward per control period, summed over a step: ``-Ts (e_eps^2 + e_p^2 + w_travel
e_lambda^2 + w_effort (u1^2 + u2^2))`` with the tracking errors in degrees (true state
minus reference) and the applied inputs in volts; ``w_travel`` = 0.01 and ``w_effort``
= 0.001 by default; a period that diverges is worth ``-divergence_penalty`` (100). An
episode ends (terminated, discount 0) when the run diverges by heli-mj's rules
(``heli_mj.plants.base``) or the action is not finite, and is cut (truncated, discount
1) at ``duration``.

Options: :data:`RUN_OPTION_KEYS` (constructor keywords, and ``reset(options=...)`` for
Gymnasium, that episode only) and :data:`SPACE_OPTION_KEYS` (constructor only); every
one is documented in ``docs/envs.md``. ``randomize`` takes variables in a study file's
``[vary]`` form (``{"params": {"K_f": {"dist": "uniform", "low": 0.9, "high": 1.1,
"relative": true}}}``) drawn afresh at every reset from the environment's seeded
generator (domain randomisation).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from heli_mj.settings import RunConfig

if TYPE_CHECKING:
    from heli_mj.loop.simulate import Episode
    from heli_mj.resolved import ResolvedRun

#: Options of a run (constructor keywords and ``reset(options=...)``).
RUN_OPTION_KEYS = (
    "plant",
    "rig",
    "case",
    "x0_deg",
    "duration",
    "noise_std",
    "filter_hz",
    "params",
    "mismatch",
    "randomize",
    "sensor",
    "command",
    "reference",
    "disturbance_scale",
    "fault_scale",
    "fault_shift_s",
    "reward",
)
#: Options fixed for an environment's life (constructor keywords only): they shape its spaces.
SPACE_OPTION_KEYS = ("action_period", "action_space", "observation", "info", "seed")
OPTION_KEYS = RUN_OPTION_KEYS + SPACE_OPTION_KEYS
ACTION_SPACES = ("volts", "normalized")
OBSERVATIONS = ("dict", "flat")
INFOS = ("full", "basic")


@dataclass(frozen=True)
class Reward:
    """Weights of the quadratic step cost (see the module docstring).

    ``divergence_penalty``: the (finite) reward of a period that ends the episode by a
    divergence, a non-finite action included, in place of its cost.
    """

    w_travel: float = 0.01
    w_effort: float = 1e-3
    divergence_penalty: float = 100.0

    def __post_init__(self) -> None:
        from heli_mj.settings import ConfigError

        for name in ("w_travel", "w_effort", "divergence_penalty"):
            value = getattr(self, name)
            if (
                isinstance(value, bool)
                or not isinstance(value, int | float)
                or not (math.isfinite(value) and value >= 0)
            ):
                raise ConfigError(
                    f"environment options: reward: {name} must be a finite "
                    f"number >= 0, got {value!r}"
                )

    def __call__(self, x: np.ndarray, r: np.ndarray, u: np.ndarray, Ts: float) -> float:
        e = np.degrees(x - r)
        return float(
            -Ts
            * (
                e[0] ** 2
                + e[1] ** 2
                + self.w_travel * e[4] ** 2
                + self.w_effort * (u[0] ** 2 + u[1] ** 2)
            )
        )

    def weights(self) -> np.ndarray:
        """``[w_travel, w_effort, divergence_penalty]`` for the compiled step."""
        return np.array([self.w_travel, self.w_effort, self.divergence_penalty])

    @classmethod
    def of(cls, value: Any) -> Reward:
        """A :class:`Reward` from itself, ``None`` (the default) or a table of its weights."""
        from heli_mj.settings import ConfigError

        if value is None:
            return cls()
        if isinstance(value, cls):
            return value
        if isinstance(value, dict):
            unknown = sorted(set(value) - {"w_travel", "w_effort", "divergence_penalty"})
            if unknown:
                raise ConfigError(
                    f"environment options: reward: unknown {', '.join(unknown)}; "
                    "known: w_travel, w_effort, divergence_penalty"
                )
            return cls(**value)
        raise ConfigError(
            "environment options: reward: expected heli_mj.envs.core.Reward or a "
            "table of its weights (w_travel, w_effort, divergence_penalty), got "
            f"{type(value).__name__}"
        )


def _choice(options: dict[str, Any], key: str, known: tuple[str, ...]) -> str:
    from heli_mj.settings import ConfigError

    value = options.get(key, known[0])
    if value not in known:
        raise ConfigError(
            f"environment options: {key}: expected one of {', '.join(known)}, got {value!r}"
        )
    return value


@dataclass(frozen=True)
class Spaces:
    """The options an environment keeps for its life (they shape its spaces and timing)."""

    action_period: float | None  # s; None: one control period
    action_space: str  # volts | normalized
    observation: str  # dict | flat
    info: str  # full | basic
    seed: int | None

    @classmethod
    def of(cls, options: dict[str, Any]) -> Spaces:
        from heli_mj.settings import ConfigError

        period = options.get("action_period")
        if period is not None and (
            isinstance(period, bool)
            or not isinstance(period, int | float)
            or not (math.isfinite(period) and period > 0)
        ):
            raise ConfigError(
                "environment options: action_period: expected a positive number "
                f"of seconds, got {period!r}"
            )
        seed = options.get("seed")
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int) or seed < 0):
            raise ConfigError(f"environment options: seed: expected an integer >= 0, got {seed!r}")
        return cls(
            None if period is None else float(period),
            _choice(options, "action_space", ACTION_SPACES),
            _choice(options, "observation", OBSERVATIONS),
            _choice(options, "info", INFOS),
            seed,
        )

    def periods(self, Ts: float) -> int:
        """Control periods per environment step (the action is held over them)."""
        from heli_mj.plants.base import steps_per_period
        from heli_mj.settings import ConfigError

        if self.action_period is None:
            return 1
        try:
            return steps_per_period(self.action_period, Ts)
        except ValueError:
            raise ConfigError(
                f"environment options: action_period: {self.action_period:g} s is "
                f"not a whole number of control periods of {Ts:g} s"
            ) from None


def run_config(options: dict[str, Any], rng: np.random.Generator | None = None) -> RunConfig:
    """The run settings an environment episode uses (randomised with ``rng`` if asked)."""
    from heli_mj.settings import ConfigError

    unknown = sorted(set(options) - set(OPTION_KEYS))
    if unknown:
        raise ConfigError(
            f"environment options: unknown {', '.join(unknown)}; known: {', '.join(OPTION_KEYS)}"
        )
    d: dict[str, Any] = {
        "plant": options.get("plant", "mujoco"),
        "case": options.get("case", "case3"),
    }
    for key in (
        "rig",
        "x0_deg",
        "duration",
        "noise_std",
        "filter_hz",
        "sensor",
        "command",
        "disturbance_scale",
        "fault_scale",
        "fault_shift_s",
    ):
        if key in options:
            d[key] = list(options[key]) if key == "x0_deg" else options[key]
    if "params" in options:
        d["plant_params"] = dict(options["params"])
    if "mismatch" in options:
        d["mismatch"] = dict(options["mismatch"])
    cfg = RunConfig.from_dict(d, "environment options")
    vary = options.get("randomize")
    if vary:
        from heli_mj.jobs.study.variables import apply_values, parse_variables

        variables = parse_variables(vary, cfg, "environment options: randomize")
        rng = rng or np.random.default_rng()
        cfg = apply_values(cfg, {v.name: v.sample(rng) for v in variables}, variables)
    return cfg


def episode(run: ResolvedRun, plant: Any, reference: Any) -> tuple[Episode, int]:
    """One episode of the resolved ``run`` on ``plant`` and its number of control periods
    ``n``: its scenario's faults and sensor faults, its sensor chain, noise seed and
    command path, and the ``reference`` option (:func:`reference_table`) or else the
    scenario's. The episode has ``n + 1`` rows: the observation after the last period."""
    from heli_mj.loop.simulate import Episode, control_periods

    cfg, scenario = run.config, run.scenario
    n = control_periods(cfg.dt_control, plant.dt_control, cfg.duration)
    ref = reference_table(reference, scenario.reference_table(), cfg.dt_control, n + 1)
    ep = Episode(
        plant,
        scenario.faults,
        cfg.x0(),
        n + 1,
        Ts=cfg.dt_control,
        sensor=cfg.sensor_chain(),
        seed=cfg.seed,
        command_path=cfg.command_path(),
        sensor_fault_table=scenario.sensor_table(),
        reference_table=ref,
    )
    return ep, n


def reference_table(
    option: Any, scenario_table: np.ndarray | None, Ts: float = 0.0, n: int = 0
) -> np.ndarray | None:
    """The reference of an episode: the ``reference`` option or else the scenario's.

    The option is a built-in profile's name (``"lab"``), a scenario file's
    ``[reference]`` table (``{"elevation_deg": [[t, deg], ...], ...}``), or a Python
    callable ``f(t) -> (6,) or (15,)`` (docs/controllers.md, "The reference"), sampled at the
    episode's ``n`` periods of ``Ts`` (:func:`heli_mj.tasks.reference.sampled`); ``n = 0``
    checks the callable's value at ``t = 0`` only (the constructors' check).
    """
    from heli_mj.scenario import ReferenceEntry
    from heli_mj.settings import ConfigError

    if option is None:
        return scenario_table
    if callable(option):
        from heli_mj.tasks.derivatives import as_reference_function
        from heli_mj.tasks.reference import sampled

        try:
            fn = as_reference_function(option)
            return sampled(fn, Ts, n) if n else None
        except ValueError as exc:
            raise ConfigError(f"environment options: {exc}") from None
    entry = {"profile": option} if isinstance(option, str) else option
    if not isinstance(entry, dict):
        raise ConfigError(
            "environment options: reference: expected a profile name, a "
            f"[reference] table or a callable f(t), got {type(option).__name__}"
        )
    try:
        return ReferenceEntry.model_validate(entry).reference().table()
    except ValueError as exc:  # pydantic's ValidationError and ScenarioError
        first = str(exc).strip().splitlines()
        raise ConfigError(f"environment options: reference: {' '.join(first[:3])}") from None


def observation(y: np.ndarray, r: np.ndarray, t: float) -> dict[str, np.ndarray]:
    """A fresh observation dict (never views of the loop's buffers)."""
    return {
        "y": np.array(y, dtype=np.float64),
        "r": np.array(r, dtype=np.float64),
        "t": np.array([t], dtype=np.float64),
    }


def bounds() -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Observation bounds: angles within pi, rates within heli-mj's runaway limit."""
    from heli_mj.plants.base import RATE_LIMIT

    hi = np.array([math.pi, math.pi, RATE_LIMIT, RATE_LIMIT, 1e6, RATE_LIMIT])
    return {"y": (-2 * hi, 2 * hi), "r": (-hi, hi), "t": (np.zeros(1), np.full(1, 1e6))}


#: The flat observation: ``y`` (6), ``r`` (6), ``t`` (1), in this order.
FLAT_SIZE = 13


def flat_bounds() -> tuple[np.ndarray, np.ndarray]:
    """Bounds of the flat observation (float32): those of :func:`bounds` end to end."""
    b = bounds()
    lo = np.concatenate([b[k][0] for k in ("y", "r", "t")]).astype(np.float32)
    hi = np.concatenate([b[k][1] for k in ("y", "r", "t")]).astype(np.float32)
    return lo, hi
