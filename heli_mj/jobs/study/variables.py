"""The quantities a study varies: their catalogue, one registry of their kinds, and their values.

A varied quantity is a :class:`Variable`: a grid (``values`` or ``start/stop/num``) or
a random distribution (uniform, normal, log-uniform), named as in the study file
(``params.K_f``, ``mismatch.motor_lag_s``, ``fault.scale``, ``sensor.delay_periods``,
``realism.encoders``, ...). Each name belongs to one :class:`VariableKind` of
:data:`KINDS`, which says in one place how its value is read from a run
configuration (the base value a relative variable multiplies), how it is written
into one, and why a value cannot run. :func:`parse_vary` reads the ``[vary]`` table;
:func:`apply_values` gives a configuration with the values set.
"""

from __future__ import annotations

import abc
import dataclasses
import hashlib
import math
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from pydantic import ValidationError

from heli_mj.jobs.study.errors import BadField, StudyError
from heli_mj.jobs.study.schema import SPEC_KEYS, DistSpec, GridSpec
from heli_mj.settings import ConfigError, RunConfig, label
from heli_mj_controllers.params import HeliParams
from heli_mj_controllers.validation import one_line

DISTRIBUTIONS: dict[str, tuple[str, str]] = {
    "uniform": ("low", "high"),
    "normal": ("mean", "std"),
    "loguniform": ("low", "high"),
}

# Varied quantities that are not params.* or mismatch.*: name -> (RunConfig field, x0 index).
SCALAR_VARIABLES: dict[str, tuple[str, int | None]] = {
    "noise_std": ("noise_std", None),
    "filter_hz": ("filter_hz", None),
    "disturbance_scale": ("disturbance_scale", None),
    "fault.scale": ("fault_scale", None),
    "fault.onset_shift": ("fault_shift_s", None),
    "x0.elevation_deg": ("x0_deg", 0),
    "x0.pitch_deg": ("x0_deg", 1),
    "x0.elevation_rate_deg_s": ("x0_deg", 2),
    "x0.pitch_rate_deg_s": ("x0_deg", 3),
}
_NONNEGATIVE = frozenset({"noise_std", "filter_hz", "disturbance_scale", "fault.scale"})

# The realism options a study may vary: the sensor chain and the command path
# (RunConfig.sensor, RunConfig.command); the *_periods ones take whole numbers.
CHAIN_VARIABLES = (
    "sensor.rate_filter_hz",
    "sensor.delay_periods",
    "command.limit_V",
    "command.slew_V_per_s",
    "command.delay_periods",
)
# Switches (0 off, 1 on) that turn one realism option of the lab rig on (docs/realism.md):
# name -> (RunConfig group, settings when on).
REALISM_SWITCHES: dict[str, tuple[str, dict[str, Any]]] = {
    "realism.encoders": ("sensor", {"encoder_counts": [4096, 4096, 8192]}),
    "realism.rate_estimation": ("sensor", {"rate_source": "estimated"}),
    "realism.sensor_delay": ("sensor", {"delay_periods": 1}),
    "realism.command_limit": ("command", {"limit_V": "u_max"}),
    "realism.command_delay": ("command", {"delay_periods": 1}),
}


def heli_param_names() -> tuple[str, ...]:
    """The Table 2 fields a study may vary as ``params.<name>``."""
    return tuple(f.name for f in dataclasses.fields(HeliParams))


def mismatch_names() -> tuple[str, ...]:
    """The MuJoCo rig options a study may vary as ``mismatch.<name>``."""
    from heli_mj.plants.rig import Mismatch

    return Mismatch.fields()


# ---------------------------------------------------------------------------
# The kinds of varied quantity: one registry
# ---------------------------------------------------------------------------


class VariableKind(abc.ABC):
    """One kind of varied quantity: its names, and how a value of one of them is read
    from a :class:`~heli_mj.settings.RunConfig`, written into one and checked."""

    @abc.abstractmethod
    def names(self, plant: str) -> tuple[str, ...]:
        """The names of this kind that a study on ``plant`` may vary."""

    @abc.abstractmethod
    def has(self, name: str) -> bool:
        """Whether ``name`` is of this kind."""

    @abc.abstractmethod
    def get(self, name: str, base: RunConfig) -> float:
        """The value of ``name`` in ``base``: what a relative value multiplies."""

    @abc.abstractmethod
    def set(self, d: dict[str, Any], name: str, value: float, base: RunConfig) -> None:
        """Write ``value`` (absolute) into ``d``, a ``RunConfig.to_dict()`` whose
        ``plant_params``, ``mismatch`` and ``x0_deg`` are copies already."""

    @abc.abstractmethod
    def check(self, name: str, value: float, base: RunConfig, cases: Sequence[str]) -> str | None:
        """Why ``name = value`` (absolute) cannot run from ``base`` on ``cases``; None if it can."""


class _Params(VariableKind):
    """``params.<field>``: a Table 2 parameter of the plant (the controller keeps its own)."""

    def names(self, plant: str) -> tuple[str, ...]:
        return tuple(f"params.{n}" for n in heli_param_names())

    def has(self, name: str) -> bool:
        return name.startswith("params.")

    def get(self, name: str, base: RunConfig) -> float:
        return float(getattr(base.plant_heli_params(), name.split(".", 1)[1]))

    def set(self, d: dict[str, Any], name: str, value: float, base: RunConfig) -> None:
        d["plant_params"][name.split(".", 1)[1]] = value

    def check(self, name: str, value: float, base: RunConfig, cases: Sequence[str]) -> str | None:
        from heli_mj.plants.presets import get_preset

        try:
            get_preset(base.rig).plant_params({**base.plant_params, name.split(".", 1)[1]: value})
        except ValueError as exc:
            return str(exc)
        return None


class _Mismatch(VariableKind):
    """``mismatch.<option>``: what the MuJoCo rig has and the analytic model leaves out."""

    def names(self, plant: str) -> tuple[str, ...]:
        return tuple(f"mismatch.{n}" for n in mismatch_names()) if plant == "mujoco" else ()

    def has(self, name: str) -> bool:
        return name.startswith("mismatch.")

    def get(self, name: str, base: RunConfig) -> float:
        from heli_mj.plants.rig import effective_mismatch

        return float(getattr(effective_mismatch(base.rig, base.mismatch), name.split(".", 1)[1]))

    def set(self, d: dict[str, Any], name: str, value: float, base: RunConfig) -> None:
        d["mismatch"][name.split(".", 1)[1]] = value

    def check(self, name: str, value: float, base: RunConfig, cases: Sequence[str]) -> str | None:
        from heli_mj.plants.rig import Mismatch

        try:
            Mismatch.from_dict({**base.mismatch, name.split(".", 1)[1]: value})
        except ValueError as exc:
            return str(exc)
        return None


class _Scalar(VariableKind):
    """A number of the run configuration (:data:`SCALAR_VARIABLES`): noise, filter,
    disturbance, fault scale and onset shift, an initial state component."""

    def names(self, plant: str) -> tuple[str, ...]:
        return tuple(SCALAR_VARIABLES)

    def has(self, name: str) -> bool:
        return name in SCALAR_VARIABLES

    def get(self, name: str, base: RunConfig) -> float:
        attr, index = SCALAR_VARIABLES[name]
        value = getattr(base, attr)
        return float(value[index] if index is not None else value)

    def set(self, d: dict[str, Any], name: str, value: float, base: RunConfig) -> None:
        attr, index = SCALAR_VARIABLES[name]
        if index is None:
            d[attr] = value
        else:
            d[attr][index] = value

    def check(self, name: str, value: float, base: RunConfig, cases: Sequence[str]) -> str | None:
        if name in _NONNEGATIVE and value < 0:
            return f"{name} must be >= 0, got {value!r}"
        if name == "fault.onset_shift":
            from heli_mj.scenario import resolve_scenario

            for case in cases:
                try:
                    resolve_scenario(case).shifted(value + base.fault_shift_s)
                except ValueError as exc:
                    return f"{label(case)}: {exc}"
        _, index = SCALAR_VARIABLES[name]
        if name.startswith("x0.") and index is not None:
            x0 = list(base.x0_deg)
            x0[index] = value
            try:
                base.replace(x0_deg=x0)
            except ConfigError as exc:
                return str(exc).removeprefix("config: ")
        return None


class _Chain(VariableKind):
    """``sensor.<field>`` and ``command.<field>`` (:data:`CHAIN_VARIABLES`): a setting of
    the sensor chain or the command path; the ``*_periods`` ones take whole numbers."""

    def names(self, plant: str) -> tuple[str, ...]:
        return CHAIN_VARIABLES

    def has(self, name: str) -> bool:
        return name in CHAIN_VARIABLES

    def get(self, name: str, base: RunConfig) -> float:
        group, field_name = name.split(".", 1)
        value = getattr(getattr(base, group), field_name)
        return math.inf if value is None else float(value)

    def set(self, d: dict[str, Any], name: str, value: float, base: RunConfig) -> None:
        group, field_name = name.split(".", 1)
        d[group] = dict(d[group])
        d[group][field_name] = int(round(value)) if field_name.endswith("_periods") else value

    def check(self, name: str, value: float, base: RunConfig, cases: Sequence[str]) -> str | None:
        group, field_name = name.split(".", 1)
        if field_name.endswith("_periods") and value != round(value):
            return f"{name} takes whole numbers of periods, got {value!r}"
        try:
            base.replace(
                **{
                    group: {
                        **getattr(base, group).model_dump(),
                        field_name: int(round(value)) if field_name.endswith("_periods") else value,
                    }
                }
            )
        except ConfigError as exc:
            return str(exc).removeprefix("config: ")
        return None


class _Realism(VariableKind):
    """``realism.<option>`` (:data:`REALISM_SWITCHES`): 0 leaves the base as it is, 1 turns
    one realism option of the lab rig on; the base value is 0."""

    def names(self, plant: str) -> tuple[str, ...]:
        return tuple(REALISM_SWITCHES)

    def has(self, name: str) -> bool:
        return name in REALISM_SWITCHES

    def get(self, name: str, base: RunConfig) -> float:
        return 0.0

    def set(self, d: dict[str, Any], name: str, value: float, base: RunConfig) -> None:
        if value:
            group, settings = REALISM_SWITCHES[name]
            d[group] = dict(d[group])
            for key, v in settings.items():
                d[group][key] = base.plant_heli_params().u_max if v == "u_max" else v

    def check(self, name: str, value: float, base: RunConfig, cases: Sequence[str]) -> str | None:
        if value not in (0.0, 1.0):
            return f"{name} is a switch: 0 (off) or 1 (on), got {value!r}"
        return None


#: Every kind of varied quantity, in the order their names are listed.
KINDS: tuple[VariableKind, ...] = (_Params(), _Mismatch(), _Scalar(), _Chain(), _Realism())


def kind_of(name: str) -> VariableKind:
    """The kind of the variable ``name``; KeyError if it is none."""
    for kind in KINDS:
        if kind.has(name):
            return kind
    raise KeyError(name)


def variable_names(plant: str = "mujoco") -> tuple[str, ...]:
    """Every valid variable name for ``plant``."""
    return tuple(name for kind in KINDS for name in kind.names(plant))


def base_value(name: str, base: RunConfig) -> float:
    """The value of the variable ``name`` in ``base`` (what a relative value multiplies)."""
    return kind_of(name).get(name, base)


def value_problem(name: str, value: float, base: RunConfig, cases: Sequence[str]) -> str | None:
    """Why ``name = value`` cannot run (None if it can)."""
    return kind_of(name).check(name, value, base, cases)


# ---------------------------------------------------------------------------
# Variables
# ---------------------------------------------------------------------------


def _name_key(name: str) -> int:
    return int.from_bytes(hashlib.sha256(name.encode()).digest()[:8], "little")


@dataclass(frozen=True)
class Variable:
    """One varied quantity: a grid (``values``) or a random distribution (``dist``)."""

    name: str  # e.g. "params.K_f", "mismatch.motor_lag_s", "fault.scale"
    values: tuple[float, ...] = ()  # grid values (as written: multipliers if relative)
    dist: str | None = None  # "uniform" | "normal" | "loguniform"; None for a grid
    a: float = math.nan  # low (uniform, loguniform) or mean (normal)
    b: float = math.nan  # high (uniform, loguniform) or std (normal)
    seed: int | None = None  # random only; None: the study seed
    relative: bool = False  # value multiplies the base (nominal) value
    log: bool = False  # log-spaced grid or log-uniform: plots use a log axis

    @property
    def kind(self) -> str:
        """``grid`` or ``random``."""
        return "grid" if self.dist is None else "random"

    def draw(self, n: int, study_seed: int) -> np.ndarray:
        """``n`` draws in a fixed order from this variable's own stream."""
        seed = self.seed if self.seed is not None else study_seed
        rng = np.random.default_rng(np.random.SeedSequence([seed, _name_key(self.name)]))
        if self.dist == "uniform":
            return rng.uniform(self.a, self.b, n)
        if self.dist == "normal":
            return rng.normal(self.a, self.b, n)
        if self.dist == "loguniform":
            return np.exp(rng.uniform(math.log(self.a), math.log(self.b), n))
        raise ValueError(f"{self.name} is a grid, not a distribution")

    def sample(self, rng: np.random.Generator) -> float:
        """One value drawn with ``rng``: a grid value picked uniformly, or a draw of the
        distribution (domain randomisation in the environments)."""
        if self.dist is None:
            return float(self.values[int(rng.integers(len(self.values)))])
        if self.dist == "uniform":
            return float(rng.uniform(self.a, self.b))
        if self.dist == "normal":
            return float(rng.normal(self.a, self.b))
        return float(np.exp(rng.uniform(math.log(self.a), math.log(self.b))))

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {
            "name": self.name,
            "kind": self.kind,
            "relative": self.relative,
            "log": self.log,
        }
        if self.dist is None:
            d["values"] = list(self.values)
        else:
            lo, hi = DISTRIBUTIONS[self.dist]
            d.update({"dist": self.dist, lo: self.a, hi: self.b, "seed": self.seed})
        return d


# ---------------------------------------------------------------------------
# The [vary] table
# ---------------------------------------------------------------------------


def _flatten_vary(v: Any, prefix: str = "") -> Iterator[tuple[str, Any]]:
    if not isinstance(v, Mapping):
        raise BadField(
            f"vary{'.' + prefix.rstrip('.') if prefix else ''}",
            f"expected a table of variables, got {v!r}",
        )
    for key, spec in v.items():
        if "." in key:
            nested = "][".join(key.split("."))
            raise BadField(
                f"vary.{prefix}{key}",
                f"a quoted dotted key; write the variable as "
                f"[vary.{prefix}{key}] without quotes (one "
                f"canonical name per variable: [{nested}])",
            )
        name = f"{prefix}{key}"
        if isinstance(spec, Mapping) and not spec:
            raise BadField(
                f"vary.{name}", "empty table: give values = [...], start/stop/num or dist = ..."
            )
        if isinstance(spec, Mapping) and not any(k in SPEC_KEYS for k in spec):
            yield from _flatten_vary(spec, f"{name}.")
        else:
            yield name, spec


def parse_vary(v: Any, plant: str, base: RunConfig, cases: Sequence[str]) -> list[Variable]:
    """The variables of a ``[vary]`` table, each checked against ``base`` and ``cases``.

    Raises:
        BadField: The first variable at fault.
    """
    out = []
    valid = variable_names(plant)
    for name, spec in _flatten_vary(v):
        where = f"vary.{name}"
        if name.startswith("mismatch.") and plant != "mujoco":
            raise BadField(
                where, 'mismatch options need plant = "mujoco" (the analytic model has none)'
            )
        if name not in valid:
            raise BadField(where, f"unknown variable; valid: {', '.join(valid)}")
        var = _parse_variable(where, name, spec)
        _check_variable(where, var, base, cases)
        out.append(var)
    return out


def _parse_variable(where: str, name: str, spec: Any) -> Variable:
    if isinstance(spec, list):
        spec = {"values": spec}
    if not isinstance(spec, Mapping):
        raise BadField(
            where,
            f"expected a table with values = [...], start/stop/num, or dist = ...; got {spec!r}",
        )
    forms = [
        f
        for f, keys in (
            ("values", ("values",)),
            ("start/stop/num", ("start", "stop", "num")),
            ("dist", ("dist",)),
        )
        if any(k in spec for k in keys)
    ]
    if len(forms) != 1:
        which = "none given" if not forms else f"got {' and '.join(forms)}"
        raise BadField(
            where, f"give exactly one of values = [...], start/stop/num or dist ({which})"
        )
    is_dist = "dist" in spec
    model: type[DistSpec] | type[GridSpec] = DistSpec if is_dist else GridSpec
    try:
        s = model.model_validate(dict(spec))
    except ValidationError as exc:
        text = one_line(exc, "", model)
        if not is_dist and text.startswith(("low:", "high:", "mean:", "std:", "seed:")):
            key = text.split(":")[0]
            raise BadField(
                f"{where}.{key}", "only a random variable (dist = ...) takes it"
            ) from None
        if is_dist and text.startswith("log:"):
            raise BadField(
                f"{where}.log", 'only a grid takes it (use dist = "loguniform")'
            ) from None
        raise BadField(f"{where}.{text.split(':')[0]}", text.split(": ", 1)[1]) from None
    if isinstance(s, DistSpec):
        return _dist_variable(where, name, s)
    return _grid_variable(where, name, s)


def _grid_variable(where: str, name: str, s: GridSpec) -> Variable:
    if s.values is not None:
        vals = tuple(float(x) for x in s.values)
        if len(set(vals)) != len(vals):
            raise BadField(f"{where}.values", f"duplicate values in {list(vals)}")
        if s.log and min(vals) <= 0:
            raise BadField(f"{where}.log", "a log axis needs values > 0")
        return Variable(name, vals, relative=s.relative, log=s.log)
    start, stop, num = s.start, s.stop, s.num
    if start is None or stop is None or num is None:
        missing = [k for k in ("start", "stop", "num") if getattr(s, k) is None]
        raise BadField(where, f"start/stop/num: missing {', '.join(missing)}")
    if s.log:
        if start <= 0 or stop <= 0:
            raise BadField(where, "log = true needs start > 0 and stop > 0")
        vals = tuple(float(x) for x in np.geomspace(start, stop, num))
    else:
        vals = tuple(float(x) for x in np.linspace(start, stop, num))
    if num > 1 and start == stop:
        raise BadField(where, "start == stop with num > 1 gives duplicate values")
    return Variable(name, vals, relative=s.relative, log=s.log)


def _dist_variable(where: str, name: str, s: DistSpec) -> Variable:
    dist = s.dist
    lo, hi = DISTRIBUTIONS[dist]
    for key in ("low", "high", "mean", "std"):
        if getattr(s, key) is not None and key not in (lo, hi):
            raise BadField(f"{where}.{key}", f"{dist} takes {lo} and {hi}, not {key}")
    missing = [k for k in (lo, hi) if getattr(s, k) is None]
    if missing:
        raise BadField(where, f"{dist} needs {lo} and {hi} (missing: {', '.join(missing)})")
    a, b = float(getattr(s, lo)), float(getattr(s, hi))
    if dist == "normal" and not b > 0:
        raise BadField(f"{where}.std", f"expected a positive number, got {b!r}")
    if dist != "normal" and not a < b:
        raise BadField(where, f"{dist} needs low < high, got low = {a!r}, high = {b!r}")
    if dist == "loguniform" and not a > 0:
        raise BadField(where, f"loguniform needs 0 < low < high, got low = {a!r}")
    return Variable(
        name, dist=dist, a=a, b=b, seed=s.seed, relative=s.relative, log=dist == "loguniform"
    )


def _check_variable(where: str, var: Variable, base: RunConfig, cases: Sequence[str]) -> None:
    if var.relative and base_value(var.name, base) == 0.0:
        raise BadField(
            f"{where}.relative",
            f"relative = true needs a nonzero base value (the base value of {var.name} is 0)",
        )
    probes: tuple[float, ...]
    if var.dist is None:
        probes = var.values
    elif var.dist == "normal":
        probes = (var.a,)  # a draw far in the tail may still fail: it is a row, not a crash
        for tail in (var.a - 8.0 * var.b, var.a + 8.0 * var.b):
            actual = tail * base_value(var.name, base) if var.relative else tail
            if not math.isfinite(actual) or abs(actual) > 1e12:
                raise BadField(where, f"draws reach {actual!r}, not a finite number of sane size")
    else:
        probes = (var.a, var.b)
    for value in probes:
        actual = value * base_value(var.name, base) if var.relative else value
        if not math.isfinite(actual) or abs(actual) > 1e12:
            raise BadField(where, f"a value of {actual!r} is not a finite number of sane size")
        problem = value_problem(var.name, actual, base, cases)
        if problem:
            raise BadField(where, problem)


def parse_variables(
    vary: Mapping[str, Any], base: RunConfig, source: str = "vary"
) -> list[Variable]:
    """Variables in the study-file form (``{"params": {"K_f": {...}}}``), checked against
    ``base``; :class:`StudyError` (one line naming ``source``) if bad."""
    try:
        return parse_vary(vary, base.plant, base, [base.case])
    except BadField as exc:
        raise StudyError(f"{source}: {exc}") from None


# ---------------------------------------------------------------------------
# Values into a configuration
# ---------------------------------------------------------------------------


def applied(
    base_d: dict[str, Any],
    values: Mapping[str, float],
    variables: Sequence[Variable],
    base: RunConfig,
) -> dict[str, Any]:
    """``base_d`` (``base.to_dict()``) with each variable set to its value (relative ones
    times the base value), as a new dict; ``base_d`` is left as it is."""
    d = dict(base_d)
    d["plant_params"] = dict(base_d["plant_params"])
    d["mismatch"] = dict(base_d["mismatch"])
    d["x0_deg"] = list(base_d["x0_deg"])
    for var in variables:
        value = values[var.name]
        if var.relative:
            value = value * base_value(var.name, base)
        kind_of(var.name).set(d, var.name, value, base)
    return d


def apply_values(
    base: RunConfig, values: Mapping[str, float], variables: Sequence[Variable]
) -> RunConfig:
    """``base`` with each variable set to its value (relative ones times the base value)."""
    return RunConfig.from_dict(
        applied(base.to_dict(), values, variables, base), "randomised settings"
    )
