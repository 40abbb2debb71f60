"""Study files: the TOML schema validated into a :class:`Study`, and its expansion into runs.

A study names the plant, the designs, gain sources and fault cases to compare, and the
varied quantities, each a grid (``values`` or ``start/stop/num``) or a random
distribution (uniform, normal, log-uniform). :func:`load_study` validates the file
(one clear line per mistake, :class:`StudyError`); :meth:`Study.runs` expands it into
every (sample x case x gain source x design) as a :class:`RunSpec` with a resolved
:class:`~heli_mj.jobs.experiment.RunConfig` and a ``run_id`` hashed from it.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
import os
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import Field, ValidationError, field_validator, model_validator

from heli_mj.plants.presets import RIGS
from heli_mj.records.metrics import METRIC_KEYS
from heli_mj.settings import GAIN_SOURCES, MAX_DURATION_S, PLANTS, ConfigError, RunConfig
from heli_mj_controllers.designs import DESIGNS
from heli_mj_controllers.params import HeliParams
from heli_mj_controllers.tomlfile import read_toml
from heli_mj_controllers.validation import Finite, Model, Name, bounded, one_line

SCHEMA = 3  # bumps when stored rows or run ids change meaning (2: 6-state runs, controllers;
#            3: a robustness column per requirement)
# Bounds on a study's size (refused up front: a study of a billion runs never starts).
MAX_GRID = 100_000  # points of one grid variable
MAX_RUNS = int(os.environ.get("HELI_MJ_MAX_STUDY_RUNS", 1_000_000))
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

# Metrics stored per run (the labels plant/case/design/gains are row columns already).
STORED_METRICS = tuple(k for k in METRIC_KEYS if k not in ("plant", "case", "design", "gains"))
_TEXT_METRICS = frozenset({"diverged_reason"})
_BOOL_METRICS = frozenset({"stop_hit", "diverged", "interrupted"})
TIMING_FIELDS = ("wall_s", "finished_at")  # differ between reruns; everything else must not
STATUSES = ("ok", "diverged", "error")


class StudyError(ConfigError):
    """A study file, folder or option that cannot run (one-line message)."""


class StudyFailure(RuntimeError):
    """The work or the machine failed under a study (one line; the CLI's exit 1): a
    worker process died, the scheduler was lost, the store could not be written. What
    was stored is kept and a rerun resumes."""


def heli_param_names() -> tuple[str, ...]:
    """The Table 2 fields a study may vary as ``params.<name>``."""
    return tuple(f.name for f in dataclasses.fields(HeliParams))


def mismatch_names() -> tuple[str, ...]:
    """The MuJoCo rig options a study may vary as ``mismatch.<name>``."""
    from heli_mj.plants.rig import Mismatch

    return Mismatch.fields()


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


def variable_names(plant: str = "mujoco") -> tuple[str, ...]:
    """Every valid variable name for ``plant``."""
    names = [f"params.{n}" for n in heli_param_names()]
    if plant == "mujoco":
        names += [f"mismatch.{n}" for n in mismatch_names()]
    return (*names, *SCALAR_VARIABLES, *CHAIN_VARIABLES, *REALISM_SWITCHES)


# ---------------------------------------------------------------------------
# Study file
# ---------------------------------------------------------------------------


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

    def describe(self) -> str:
        """A short human description, e.g. ``grid of 7 in [0.4, 0.6]``."""
        rel = " (x nominal)" if self.relative else ""
        if self.dist is None:
            v = self.values
            return f"grid of {len(v)} in [{min(v):.4g}, {max(v):.4g}]{rel}"
        lo, hi = DISTRIBUTIONS[self.dist]
        return f"{self.dist}({lo}={self.a:.4g}, {hi}={self.b:.4g}){rel}"


@dataclass(frozen=True)
class ReportOptions:
    """The ``[report]`` table: how summary.md and the maps are built (not part of the hash)."""

    success_deg: float = 1.0  # deg, RMS threshold of a successful run
    maps: tuple[tuple[str, str], ...] = ()  # variable pairs; () = automatic
    metric: str = "success"  # map colour: "success" (rate), a numeric metric or rho.<req>
    worst: int = 10  # worst runs listed with their replay command
    interval: str = "wilson"  # confidence interval of rates: wilson | clopper-pearson

    def to_dict(self) -> dict[str, Any]:
        return {
            "success_deg": self.success_deg,
            "maps": [list(p) for p in self.maps],
            "metric": self.metric,
            "worst": self.worst,
            "interval": self.interval,
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> ReportOptions:
        return cls(
            float(d.get("success_deg", 1.0)),
            tuple(tuple(p) for p in d.get("maps", ())),
            str(d.get("metric", "success")),
            int(d.get("worst", 10)),
            str(d.get("interval", "wilson")),
        )


NUMERIC_METRICS = tuple(
    k for k in STORED_METRICS if k not in _TEXT_METRICS and k not in _BOOL_METRICS and k != "wall_s"
)


@dataclass(frozen=True)
class RunSpec:
    """One run of a study: where it sits in the study and its resolved configuration."""

    ordinal: int  # position in Study.runs(): the row order of every export
    run_id: str  # sha256[:16] of the canonical inputs (see run_id())
    sample: int  # sample index: grid point x draw
    draw: int  # random draw / replicate index within the grid point
    case: str  # case label (built-in name or scenario file stem)
    gains: str  # gain source label (paper, corrected or the file name)
    design: str
    seed: int  # noise seed
    values: dict[str, float]  # variable name -> sampled value (as written in the file)
    config: dict[str, Any]  # RunConfig.to_dict()


@dataclass(frozen=True)
class Study:
    """A validated study (see the module docstring and ``docs/studies.md``)."""

    name: str
    plant: str  # "analytic" | "mujoco"
    designs: tuple[str, ...]
    gains: tuple[str, ...]  # "paper", "corrected" or a resolved .json path
    cases: tuple[str, ...]  # built-in name or a resolved .toml path
    duration: float = 20.0  # s
    seed: int = 0  # study seed: noise seeds and random draws
    samples: int = 1  # random draws (or noise replicates) per grid point
    base: dict[str, Any] = field(default_factory=dict)  # fixed RunConfig settings
    variables: tuple[Variable, ...] = ()
    report: ReportOptions = field(default_factory=ReportOptions)
    description: str = ""
    text: str = ""  # the study file as written ("" when built from a dict)
    source: str = "<dict>"  # file name, for messages
    fingerprints: dict[str, str] = field(default_factory=dict)  # file path -> sha256
    controllers: tuple[str, ...] = ()  # user controllers MODULE:FACTORY, resolved
    rig: str = "paper"  # the rig preset every run is built as (heli_mj.plants.presets)
    requirements: tuple[Any, ...] = ()  # heli_mj.records.requirements.Requirement, parsed

    # -- construction -----------------------------------------------------

    @classmethod
    def from_dict(
        cls,
        d: Mapping[str, Any],
        *,
        source: str = "<dict>",
        base_dir: str | Path | None = None,
        text: str = "",
    ) -> Study:
        """Validate plain data (the TOML schema) into a study.

        Args:
            d: The parsed study file.
            source: Name used in error messages (the file name).
            base_dir: Folder that relative gain and scenario paths are read from.
            text: The file text, stored with the results.

        Raises:
            StudyError: One line naming the source and the bad field.
        """
        return _parse(d, source, Path(base_dir) if base_dir is not None else Path.cwd(), text)

    # -- expansion --------------------------------------------------------

    @property
    def grid_variables(self) -> tuple[Variable, ...]:
        return tuple(v for v in self.variables if v.dist is None)

    @property
    def random_variables(self) -> tuple[Variable, ...]:
        return tuple(v for v in self.variables if v.dist is not None)

    @property
    def n_samples(self) -> int:
        return math.prod(len(v.values) for v in self.grid_variables) * self.samples

    @property
    def arms(self) -> tuple[tuple[str, str | None, str | None], ...]:
        """What runs at each sample and case: ``(label, design, gains)`` of every built-in
        design with every gain source, then ``(spec, None, None)`` of every controller."""
        built_in = tuple((d, d, g) for g in self.gains for d in self.designs)
        return built_in + tuple((c, None, None) for c in self.controllers)

    @property
    def n_runs(self) -> int:
        return self.n_samples * len(self.cases) * len(self.arms)

    def sample_values(self) -> list[tuple[int, dict[str, float]]]:
        """Every sample as ``(draw, {variable: value})``, in sample order.

        Samples are the Cartesian product of the grid variables (in file order,
        the last varying fastest) times ``samples`` draws of the random
        variables; each grid point sees the same draws and noise seeds (common
        random numbers, so a map compares like with like).
        """
        grids = self.grid_variables
        draws = {v.name: v.draw(self.samples, self.seed).tolist() for v in self.random_variables}
        out = []
        for point in itertools.product(*(v.values for v in grids)):
            for r in range(self.samples):
                values = {v.name: float(x) for v, x in zip(grids, point, strict=True)}
                values.update({name: float(x[r]) for name, x in draws.items()})
                out.append((r, {v.name: values[v.name] for v in self.variables}))
        return out

    @cached_property
    def _runs(self) -> tuple[RunSpec, ...]:
        base = self.base_config()
        base_d = base.to_dict()
        specs: list[RunSpec] = []
        seen: dict[str, int] = {}
        for sample, (draw, values) in enumerate(self.sample_values()):
            d = _apply_values(base_d, values, self.variables, base)
            d["seed"] = noise_seed(self.seed, draw)
            for case in self.cases:
                for arm, design, gains in self.arms:
                    if design is not None:
                        cfg = dict(d, case=case, gains=gains, design=design, controller=None)
                    else:
                        cfg = dict(d, case=case, controller=arm)
                    rid = run_id(cfg, self.fingerprints)
                    if rid in seen:
                        raise StudyError(
                            f"{self.source}: samples {seen[rid]} and {sample} "
                            "have the same inputs; remove the duplicate values"
                        )
                    seen[rid] = sample
                    label = design if design is not None else controller_label(arm)
                    specs.append(
                        RunSpec(
                            len(specs),
                            rid,
                            sample,
                            draw,
                            _label(case),
                            _label(gains) if gains else "-",
                            label,
                            d["seed"],
                            values,
                            cfg,
                        )
                    )
        return tuple(specs)

    def runs(self) -> tuple[RunSpec, ...]:
        """Every run of the study, in a fixed order (sample, case, gains, design)."""
        return self._runs

    def spec_for(
        self,
        values: Mapping[str, float],
        case: str,
        arm: tuple[str, str | None, str | None],
        *,
        ordinal: int,
        sample: int,
        draw: int = 0,
    ) -> RunSpec:
        """A run at any ``values`` of the varied quantities (a search's candidate), on
        ``case`` with ``arm`` (an entry of :attr:`arms`); its noise seed is that of draw
        ``draw``, its run id hashed from its configuration as for the study's own runs.
        Values are as written in the file (multipliers where ``relative``); a variable
        missing from ``values`` is held at its base value (1 if relative)."""
        full = {
            v.name: float(values[v.name])
            if v.name in values
            else (1.0 if v.relative else _base_value(v.name, self.base_config()))
            for v in self.variables
        }
        base = self.base_config()
        d = _apply_values(base.to_dict(), full, self.variables, base)
        d["seed"] = noise_seed(self.seed, draw)
        label, design, gains = arm
        if design is not None:
            cfg = dict(d, case=case, gains=gains, design=design, controller=None)
        else:
            cfg = dict(d, case=case, controller=label)
        name = design if design is not None else controller_label(label)
        return RunSpec(
            ordinal,
            run_id(cfg, self.fingerprints),
            sample,
            draw,
            _label(case),
            _label(gains) if gains else "-",
            name,
            d["seed"],
            full,
            cfg,
        )

    def base_config(self) -> RunConfig:
        """The RunConfig every run starts from, before the varied values."""
        return RunConfig.from_dict(
            {
                "plant": self.plant,
                "rig": self.rig,
                "case": self.cases[0],
                "design": (self.designs or ("integrated",))[0],
                "gains": self.gains[0],
                "duration": self.duration,
                **_base_kwargs(self.base),
            },
            "base",
        )

    # -- identity ---------------------------------------------------------

    def semantic(self) -> dict[str, Any]:
        """Everything that changes results (not the name, description or report options)."""
        return {
            "schema": SCHEMA,
            "plant": self.plant,
            "designs": list(self.designs),
            "controllers": [self._source_id(c) for c in self.controllers],
            "gains": [self._source_id(g) for g in self.gains],
            "cases": [self._source_id(c) for c in self.cases],
            "duration": self.duration,
            "seed": self.seed,
            "samples": self.samples,
            "base": _jsonable(self.base),
            "vary": [v.to_dict() for v in self.variables],
            # the default rig and no requirements are left out, so that the studies stored
            # before rigs and requirements existed resume
            **({} if self.rig == "paper" else {"rig": self.rig}),
            **(
                {"requirements": {r.name: r.text for r in self.requirements}}
                if self.requirements
                else {}
            ),
        }

    def semantic_hash(self) -> str:
        return hashlib.sha256(_canonical(self.semantic()).encode()).hexdigest()

    def _source_id(self, s: str) -> str:
        return f"file:{Path(s).name}:{self.fingerprints[s][:16]}" if s in self.fingerprints else s

    def info(self) -> dict[str, Any]:
        """What the report needs to know about the study (stored with the results)."""
        return {
            "name": self.name,
            "description": self.description,
            "plant": self.plant,
            "rig": self.rig,
            # every arm's label: built-in designs, then user controllers (gains "-")
            "designs": [*self.designs, *(controller_label(c) for c in self.controllers)],
            "gains": [_label(g) for g in self.gains] + (["-"] if self.controllers else []),
            "cases": [_label(c) for c in self.cases],
            "duration": self.duration,
            "seed": self.seed,
            "samples": self.samples,
            "n_runs": self.n_runs,
            "variables": [v.to_dict() for v in self.variables],
            "report": self.report.to_dict(),
            "source": self.source,
            "requirements": [r.to_dict() for r in self.requirements],
        }

    def requirement(self, name: str) -> Any:
        """The requirement ``name``; StudyError naming the ones the study has if none."""
        for r in self.requirements:
            if r.name == name:
                return r
        have = ", ".join(r.name for r in self.requirements) or "none (add a [requirements] table)"
        raise StudyError(f"{self.source}: no requirement {name!r}; the study has: {have}")


def load_study(path: str | Path) -> Study:
    """Read and validate a study file.

    Raises:
        StudyError: One line naming the file and the bad field.
    """
    path = Path(path)
    data, text = read_toml(path, "study", StudyError)
    data.setdefault("name", path.stem)
    return Study.from_dict(data, source=str(path), base_dir=path.parent, text=text)


def controller_label(spec: str) -> str:
    """A user controller as reports name it: ``file.py:factory`` or ``module:factory``."""
    target, _, factory = spec.rpartition(":")
    return f"{Path(target).name if target.endswith('.py') else target}:{factory}"


def _label(source: str) -> str:
    p = Path(source)
    if source.endswith(".toml"):
        return p.stem
    if source.endswith(".json"):
        return p.name
    return source


def _name_key(name: str) -> int:
    return int.from_bytes(hashlib.sha256(name.encode()).digest()[:8], "little")


def noise_seed(study_seed: int, draw: int) -> int:
    """The sensor-noise seed of draw ``draw``: a hash of the study seed and the draw index."""
    h = hashlib.sha256(f"heli-mj/study/noise/{study_seed}/{draw}".encode()).digest()
    return int.from_bytes(h[:4], "little") & 0x7FFFFFFF


def _canonical(obj: Any) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False)


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, Mapping):
        return {k: _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    return obj


def run_id(config: Mapping[str, Any], fingerprints: Mapping[str, str] | None = None) -> str:
    """sha256[:16] of the canonical JSON of a run's resolved inputs.

    ``config`` is ``RunConfig.to_dict()``; a gain or scenario file enters by its
    content hash (``fingerprints``: path -> sha256), not by where it lies.
    """
    d = dict(config)
    if d.get("rig") == "paper":  # the default rig: the run ids from before rigs stay
        del d["rig"]
    for key in ("gains", "case", "rig"):
        if fingerprints and d.get(key) in fingerprints:
            d[key] = f"file:{Path(d[key]).name}:{fingerprints[d[key]][:16]}"
    d["x0_deg"] = [float(x) for x in d["x0_deg"]]
    payload = _canonical({"schema": SCHEMA, "config": d})
    return hashlib.sha256(payload.encode()).hexdigest()[:16]


# -- parsing ------------------------------------------------------------------


# -- parsing: the study file as pydantic models (heli_mj_controllers.validation) ----------------


class _Bad(Exception):
    def __init__(self, where: str, problem: str) -> None:
        super().__init__(f"{where}: {problem}")


Names = Annotated[list[Annotated[str, Field(min_length=1)]], Field(min_length=1)]


def _unique(items: list[str]) -> list[str]:
    if len(set(items)) != len(items):
        raise ValueError(f"duplicate entries in {items!r}")
    return items


class GridSpec(Model):
    """A grid: ``values = [...]`` or ``start``/``stop``/``num`` (``log`` spacing)."""

    values: Annotated[list[Finite], Field(min_length=1)] | None = None
    start: Finite | None = None
    stop: Finite | None = None
    num: Annotated[int, Field(ge=1, le=MAX_GRID)] | None = None
    log: bool = False
    relative: bool = False


class DistSpec(Model):
    """A random variable: ``dist`` with its two parameters and an optional ``seed``."""

    dist: Literal["uniform", "normal", "loguniform"]
    low: Finite | None = None
    high: Finite | None = None
    mean: Finite | None = None
    std: Finite | None = None
    seed: Annotated[int, Field(ge=0, le=2**63 - 1)] | None = None
    relative: bool = False


class BaseSpec(Model):
    """The ``[base]`` table: settings every run shares (RunConfig fields)."""

    dt_control: bounded(0.0, 1.0, lo_open=True, unit="s") | None = None
    dt_plant: bounded(0.0, 1.0, lo_open=True, unit="s") | None = None
    noise_std: bounded(0.0, 10.0) | None = None
    filter_hz: bounded(0.0, 1e5) | None = None
    disturbance_scale: bounded(0.0, 1e3) | None = None
    x0_deg: Annotated[list[Finite], Field(min_length=4, max_length=4)] | None = None
    params: dict[str, Finite] = {}
    mismatch: dict[str, Finite] = {}
    fault_scale: bounded(0.0, 1e3) | None = None
    fault_shift_s: bounded(-3600.0, 3600.0) | None = None
    sensor: dict[str, Any] = {}
    command: dict[str, Any] = {}


Pair = Annotated[list[str], Field(min_length=2, max_length=2)]


class ReportSpec(Model):
    """The ``[report]`` table."""

    success_deg: bounded(0.0, 90.0, lo_open=True, unit="deg") = 1.0
    map: Pair | None = None
    maps: list[Pair] = []
    metric: str = "success"
    worst: Annotated[int, Field(ge=0, le=1000)] = 10
    interval: Literal["wilson", "clopper-pearson"] = "wilson"


class RequirementsFile(Model):
    """The ``[requirements]`` table: name -> STL formula (``docs/falsify.md``); in the
    study file, or in a file it names (``requirements = "FILE.toml"``)."""

    requirements: dict[str, str]

    @field_validator("requirements")
    @classmethod
    def _formulas(cls, table: dict[str, str]) -> dict[str, str]:
        for name, text in table.items():
            if len(text) > 4000:
                raise ValueError(
                    f"{name}: a formula of {len(text)} characters is too long (limit 4000)"
                )
        return table


class StudyFile(Model):
    """A study file (``docs/studies.md``)."""

    name: Name = "study"
    description: str = ""
    plant: Literal[PLANTS]  # type: ignore[valid-type]
    rig: Annotated[str, Field(min_length=1)] = "paper"
    """A preset name or a rig file (.toml, relative to the study file)."""
    designs: list[Literal[DESIGNS]] = []  # type: ignore[valid-type]
    controllers: list[Annotated[str, Field(min_length=1)]] = []
    gains: Names = ["corrected"]
    cases: Names
    duration: bounded(0.0, MAX_DURATION_S, lo_open=True, unit="s") = 20.0
    seed: Annotated[int, Field(ge=0, le=2**63 - 1)] = 0
    samples: Annotated[int, Field(ge=1)] | None = None
    base: BaseSpec = BaseSpec()
    vary: dict[str, Any] = {}
    requirements: Any = {}  # a table, or a file name (validated by RequirementsFile)
    report: ReportSpec = ReportSpec()

    @field_validator("name")
    @classmethod
    def _file_safe(cls, name: str) -> str:
        if any(c in name for c in "/\\\0") or name.strip() in ("", ".", ".."):
            raise ValueError(f"expected a file-name-safe string, got {name!r}")
        return name

    @field_validator("designs", "controllers", "gains", "cases")
    @classmethod
    def _no_duplicates(cls, items: list[str]) -> list[str]:
        return _unique(list(items))

    @model_validator(mode="after")
    def _something_to_run(self) -> StudyFile:
        if not self.designs and not self.controllers:
            raise ValueError(
                "designs: give at least one design (nominal, separated, "
                'integrated) or controllers = ["MODULE:FACTORY", ...]'
            )
        return self


def _parse(d: Mapping[str, Any], source: str, base_dir: Path, text: str) -> Study:
    if not isinstance(d, Mapping):
        raise StudyError(f"{source}: expected a table")
    for key in ("plant", "cases"):
        if key not in d:
            raise StudyError(
                f"{source}: {key}: missing (required: plant, designs or controllers, cases)"
            )
    try:
        f = StudyFile.model_validate(dict(d))
    except ValidationError as exc:
        raise StudyError(one_line(exc, source, StudyFile)) from None
    try:
        return _build(f, source, base_dir, text)
    except _Bad as exc:
        raise StudyError(f"{source}: {exc}") from None


def _fingerprint(path: Path) -> str:
    from heli_mj_controllers.tomlfile import read_text

    return hashlib.sha256(read_text(path, "input", StudyError).encode()).hexdigest()


def _build(f: StudyFile, source: str, base_dir: Path, text: str) -> Study:
    fingerprints: dict[str, str] = {}
    gains = []
    for g in f.gains:
        if g in GAIN_SOURCES:
            gains.append(g)
            continue
        if not g.endswith(".json"):
            raise _Bad(
                "gains",
                f"unknown gain source {g!r}; expected paper, corrected, "
                "corrected-quanser, corrected-trento or a gains .json file",
            )
        path = (base_dir / g).resolve()
        if not path.is_file():
            raise _Bad("gains", f"gains file {g!r} not found (relative to the study file)")
        fingerprints[str(path)] = _fingerprint(path)
        gains.append(str(path))
    for g in gains:  # cheap checks only (no synthesis): paper x separated, file contents
        for design in f.designs:
            _check_gains(g, design)
    cases = []
    for c in f.cases:
        from heli_mj.resolved import resolve_case
        from heli_mj_controllers.faults import BUILTIN

        if c in BUILTIN:
            cases.append(c)
            continue
        if not c.endswith(".toml"):
            raise _Bad(
                "cases",
                f"unknown case {c!r}; expected {', '.join(BUILTIN)} or a scenario .toml file",
            )
        path = (base_dir / c).resolve()
        try:  # the one parser of scenarios (heli_mj.resolved), as each run will parse it
            resolve_case(str(path))
        except ConfigError as exc:
            raise _Bad("cases", str(exc).replace(str(path), c)) from None
        fingerprints[str(path)] = _fingerprint(path)
        cases.append(str(path))
    controllers = []
    for spec in f.controllers:
        from heli_mj.loop.controller import ControllerError
        from heli_mj.loop.factory import check_spec, external_kind, source_info, split_spec

        try:
            check_spec(spec)
        except ControllerError as exc:
            raise _Bad("controllers", str(exc)) from None
        kind = external_kind(spec)
        if kind == "lockstep":  # another process: nothing to fingerprint but the address
            fingerprints[spec] = spec
            controllers.append(spec)
            continue
        if kind == "fmu":
            path = (base_dir / spec).resolve()
            if not path.is_file():
                raise _Bad("controllers", f"{spec}: no such file (relative to the study file)")
            fingerprints[str(path)] = hashlib.sha256(path.read_bytes()).hexdigest()
            controllers.append(str(path))
            continue
        target, factory = split_spec(spec)
        resolved = spec
        if target.endswith(".py") or "/" in target:
            path = (base_dir / target).resolve()
            if not path.is_file():
                raise _Bad("controllers", f"{spec}: no such file (relative to the study file)")
            resolved = f"{path}:{factory}"
            fingerprints[resolved] = _fingerprint(path)
        else:
            try:
                fingerprints[resolved] = source_info(spec).get("sha256", "")
            except ControllerError as exc:
                raise _Bad("controllers", str(exc)) from None
        controllers.append(resolved)
    base = _parse_base(f.base, f.plant)
    rig = f.rig
    if rig.endswith(".toml"):
        path = (base_dir / rig).resolve()
        if not path.is_file():
            raise _Bad("rig", f"{rig}: no such rig file (relative to the study file)")
        rig = str(path)
        from heli_mj.plants.rigfile import RigFileError, flattened_text

        try:  # the rig the runs see, its chain of bases included
            fingerprints[rig] = hashlib.sha256(flattened_text(path).encode()).hexdigest()
        except RigFileError as exc:
            raise _Bad("rig", str(exc)) from None
    elif rig not in RIGS:
        from heli_mj.plants.presets import PresetError, get_preset

        try:  # the one look-up of rigs: its line names the presets
            get_preset(rig)
        except PresetError as exc:
            raise _Bad("rig", str(exc)) from None
    try:
        base_cfg = RunConfig.from_dict(
            {
                "plant": f.plant,
                "rig": rig,
                "case": cases[0],
                "design": (f.designs or ["integrated"])[0],
                "gains": gains[0],
                "duration": f.duration,
                **_base_kwargs(base),
            },
            "base",
        )
    except ConfigError as exc:
        raise _Bad("base", str(exc).removeprefix("base: ")) from None
    variables = _parse_vary(f.vary, f.plant, base_cfg, cases)
    has_random = any(v.dist is not None for v in variables)
    if f.samples is None and has_random:
        raise _Bad("samples", "missing: random variables need samples = N (draws per grid point)")
    samples = f.samples or 1
    requirements = _parse_requirements(f.requirements, base_dir, base_cfg)
    report = _parse_report(f.report, variables, requirements)
    study = Study(
        name=f.name,
        plant=f.plant,
        rig=rig,
        designs=tuple(f.designs),
        gains=tuple(gains),
        cases=tuple(cases),
        duration=f.duration,
        seed=f.seed,
        samples=samples,
        base=base,
        variables=tuple(variables),
        report=report,
        description=f.description,
        text=text,
        source=source,
        fingerprints=fingerprints,
        controllers=tuple(controllers),
        requirements=requirements,
    )
    if study.n_runs > MAX_RUNS:
        raise _Bad(
            "study",
            f"{study.n_runs} runs is more than the limit of {MAX_RUNS}; split "
            "the study, or raise the limit with HELI_MJ_MAX_STUDY_RUNS",
        )
    return study


def _parse_requirements(r: Any, base_dir: Path, base: RunConfig) -> tuple[Any, ...]:
    """The ``[requirements]`` table (or the file it names), parsed and checked."""
    where = "requirements"
    if isinstance(r, str):
        path = (base_dir / r).resolve()
        if not r.endswith(".toml"):
            raise _Bad(
                where,
                f'expected a table of name = "formula" or a requirements .toml file, got {r!r}',
            )
        if not path.is_file():
            raise _Bad(where, f"requirements file {r!r} not found (relative to the study file)")
        data, _ = read_toml(path, "requirements", StudyError)
        try:
            r = RequirementsFile.model_validate(data).requirements
        except ValidationError as exc:
            raise _Bad(where, one_line(exc, Path(r).name, RequirementsFile)) from None
        where = f"requirements ({Path(path).name})"
        if not r:
            raise _Bad(where, "the file names no requirement")
    else:
        try:
            r = RequirementsFile.model_validate({"requirements": r}).requirements
        except ValidationError as exc:
            text = one_line(exc, "", RequirementsFile)
            raise _Bad(text.split(": ", 1)[0], text.split(": ", 1)[1]) from None
    from heli_mj.records.requirements import STLError, compile_requirement

    out = []
    for name, text in r.items():
        try:
            out.append(compile_requirement(name, text, dt=base.dt_control, duration=base.duration))
        except STLError as exc:
            raise _Bad(
                f"{where}.{name}" if where == "requirements" else f"{where}: {name}", str(exc)
            ) from None
    return tuple(out)


def _check_gains(source: str, design: str) -> None:
    if source == "paper" and design == "separated":
        raise _Bad(
            "gains",
            "the paper prints no gains for the separated design; use "
            'gains = ["corrected"] or a gains file',
        )
    if source not in GAIN_SOURCES:
        from heli_mj_controllers.gains import Gains, GainsError

        try:
            Gains.load(Path(source))
        except GainsError as exc:
            raise _Bad("gains", f"{Path(source).name}: {exc}") from None


def _parse_base(b: BaseSpec, plant: str) -> dict[str, Any]:
    out: dict[str, Any] = {
        k: v
        for k, v in b.model_dump().items()
        if v is not None and v != {} and k not in ("params", "mismatch")
    }
    if b.params:
        bad = [k for k in b.params if k not in heli_param_names()]
        if bad:
            raise _Bad(
                f"base.params.{bad[0]}",
                f"unknown parameter; valid: {', '.join(heli_param_names())}",
            )
        out["params"] = dict(b.params)
    if b.mismatch:
        if plant != "mujoco":
            raise _Bad(
                "base.mismatch",
                'mismatch options need plant = "mujoco" (the analytic model has none)',
            )
        bad = [k for k in b.mismatch if k not in mismatch_names()]
        if bad:
            raise _Bad(
                f"base.mismatch.{bad[0]}", f"unknown option; valid: {', '.join(mismatch_names())}"
            )
        out["mismatch"] = dict(b.mismatch)
        _check_mismatch("base.mismatch", out["mismatch"])
    return out


def _base_kwargs(base: Mapping[str, Any]) -> dict[str, Any]:
    kw = {k: v for k, v in base.items() if k not in ("params", "mismatch")}
    kw["plant_params"] = dict(base.get("params", {}))
    kw["mismatch"] = dict(base.get("mismatch", {}))
    return kw


def _check_mismatch(where: str, values: Mapping[str, float]) -> None:
    from heli_mj.plants.rig import Mismatch

    try:
        Mismatch.from_dict(values)
    except ValueError as exc:
        raise _Bad(where, str(exc)) from None


_SPEC_KEYS = frozenset(GridSpec.model_fields) | frozenset(DistSpec.model_fields)


def _flatten_vary(v: Any, prefix: str = "") -> Iterator[tuple[str, Any]]:
    if not isinstance(v, Mapping):
        raise _Bad(
            f"vary{'.' + prefix.rstrip('.') if prefix else ''}",
            f"expected a table of variables, got {v!r}",
        )
    for key, spec in v.items():
        if "." in key:
            nested = "][".join(key.split("."))
            raise _Bad(
                f"vary.{prefix}{key}",
                f"a quoted dotted key; write the variable as "
                f"[vary.{prefix}{key}] without quotes (one "
                f"canonical name per variable: [{nested}])",
            )
        name = f"{prefix}{key}"
        if isinstance(spec, Mapping) and not spec:
            raise _Bad(
                f"vary.{name}", "empty table: give values = [...], start/stop/num or dist = ..."
            )
        if isinstance(spec, Mapping) and not any(k in _SPEC_KEYS for k in spec):
            yield from _flatten_vary(spec, f"{name}.")
        else:
            yield name, spec


def _parse_vary(v: Any, plant: str, base: RunConfig, cases: Sequence[str]) -> list[Variable]:
    out = []
    valid = variable_names(plant)
    for name, spec in _flatten_vary(v):
        where = f"vary.{name}"
        if name.startswith("mismatch.") and plant != "mujoco":
            raise _Bad(
                where, 'mismatch options need plant = "mujoco" (the analytic model has none)'
            )
        if name not in valid:
            raise _Bad(where, f"unknown variable; valid: {', '.join(valid)}")
        var = _parse_variable(where, name, spec)
        _check_variable(where, var, base, cases)
        out.append(var)
    return out


def _parse_variable(where: str, name: str, spec: Any) -> Variable:
    if isinstance(spec, list):
        spec = {"values": spec}
    if not isinstance(spec, Mapping):
        raise _Bad(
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
        raise _Bad(where, f"give exactly one of values = [...], start/stop/num or dist ({which})")
    is_dist = "dist" in spec
    model = DistSpec if is_dist else GridSpec
    try:
        s = model.model_validate(dict(spec))
    except ValidationError as exc:
        text = one_line(exc, "", model)
        if not is_dist and text.startswith(("low:", "high:", "mean:", "std:", "seed:")):
            key = text.split(":")[0]
            raise _Bad(f"{where}.{key}", "only a random variable (dist = ...) takes it") from None
        if is_dist and text.startswith("log:"):
            raise _Bad(f"{where}.log", 'only a grid takes it (use dist = "loguniform")') from None
        raise _Bad(f"{where}.{text.split(':')[0]}", text.split(": ", 1)[1]) from None
    if is_dist:
        return _dist_variable(where, name, s)
    if s.values is not None:
        vals = tuple(float(x) for x in s.values)
        if len(set(vals)) != len(vals):
            raise _Bad(f"{where}.values", f"duplicate values in {list(vals)}")
        if s.log and min(vals) <= 0:
            raise _Bad(f"{where}.log", "a log axis needs values > 0")
        return Variable(name, vals, relative=s.relative, log=s.log)
    missing = [k for k in ("start", "stop", "num") if getattr(s, k) is None]
    if missing:
        raise _Bad(where, f"start/stop/num: missing {', '.join(missing)}")
    if s.log:
        if s.start <= 0 or s.stop <= 0:
            raise _Bad(where, "log = true needs start > 0 and stop > 0")
        vals = tuple(float(x) for x in np.geomspace(s.start, s.stop, s.num))
    else:
        vals = tuple(float(x) for x in np.linspace(s.start, s.stop, s.num))
    if s.num > 1 and s.start == s.stop:
        raise _Bad(where, "start == stop with num > 1 gives duplicate values")
    return Variable(name, vals, relative=s.relative, log=s.log)


def _dist_variable(where: str, name: str, s: DistSpec) -> Variable:
    dist = s.dist
    lo, hi = DISTRIBUTIONS[dist]
    for key in ("low", "high", "mean", "std"):
        if getattr(s, key) is not None and key not in (lo, hi):
            raise _Bad(f"{where}.{key}", f"{dist} takes {lo} and {hi}, not {key}")
    missing = [k for k in (lo, hi) if getattr(s, k) is None]
    if missing:
        raise _Bad(where, f"{dist} needs {lo} and {hi} (missing: {', '.join(missing)})")
    a, b = float(getattr(s, lo)), float(getattr(s, hi))
    if dist == "normal" and not b > 0:
        raise _Bad(f"{where}.std", f"expected a positive number, got {b!r}")
    if dist != "normal" and not a < b:
        raise _Bad(where, f"{dist} needs low < high, got low = {a!r}, high = {b!r}")
    if dist == "loguniform" and not a > 0:
        raise _Bad(where, f"loguniform needs 0 < low < high, got low = {a!r}")
    return Variable(
        name, dist=dist, a=a, b=b, seed=s.seed, relative=s.relative, log=dist == "loguniform"
    )


def _base_value(name: str, base: RunConfig) -> float:
    if name.startswith("params."):
        return float(getattr(base.plant_heli_params(), name.split(".", 1)[1]))
    if name.startswith("mismatch."):
        from heli_mj.plants.rig import effective_mismatch

        return float(getattr(effective_mismatch(base.rig, base.mismatch), name.split(".", 1)[1]))
    if name in CHAIN_VARIABLES:
        group, field_name = name.split(".", 1)
        value = getattr(getattr(base, group), field_name)
        return math.inf if value is None else float(value)
    if name in REALISM_SWITCHES:
        return 0.0
    attr, index = SCALAR_VARIABLES[name]
    value = getattr(base, attr)
    return float(value[index] if index is not None else value)


def _check_variable(where: str, var: Variable, base: RunConfig, cases: Sequence[str]) -> None:
    if var.relative and _base_value(var.name, base) == 0.0:
        raise _Bad(
            f"{where}.relative",
            f"relative = true needs a nonzero base value (the base value of {var.name} is 0)",
        )
    if var.dist is None:
        probes = var.values
    elif var.dist == "normal":
        probes = (var.a,)  # a draw far in the tail may still fail: it is a row, not a crash
        for tail in (var.a - 8.0 * var.b, var.a + 8.0 * var.b):
            actual = tail * _base_value(var.name, base) if var.relative else tail
            if not math.isfinite(actual) or abs(actual) > 1e12:
                raise _Bad(where, f"draws reach {actual!r}, not a finite number of sane size")
    else:
        probes = (var.a, var.b)
    for value in probes:
        actual = value * _base_value(var.name, base) if var.relative else value
        if not math.isfinite(actual) or abs(actual) > 1e12:
            raise _Bad(where, f"a value of {actual!r} is not a finite number of sane size")
        problem = _value_problem(var.name, actual, base, cases)
        if problem:
            raise _Bad(where, problem)


def _value_problem(name: str, value: float, base: RunConfig, cases: Sequence[str]) -> str | None:
    """Why ``name = value`` cannot run (None if it can)."""
    if name.startswith("params."):
        from heli_mj.plants.presets import get_preset

        try:
            get_preset(base.rig).plant_params({**base.plant_params, name.split(".", 1)[1]: value})
        except ValueError as exc:
            return str(exc)
    elif name.startswith("mismatch."):
        from heli_mj.plants.rig import Mismatch

        try:
            Mismatch.from_dict({**base.mismatch, name.split(".", 1)[1]: value})
        except ValueError as exc:
            return str(exc)
    elif name in _NONNEGATIVE and value < 0:
        return f"{name} must be >= 0, got {value!r}"
    elif name == "fault.onset_shift":
        from heli_mj.scenario import resolve_scenario

        for case in cases:
            try:
                resolve_scenario(case).shifted(value + base.fault_shift_s)
            except ValueError as exc:
                return f"{_label(case)}: {exc}"
    elif name in REALISM_SWITCHES:
        if value not in (0.0, 1.0):
            return f"{name} is a switch: 0 (off) or 1 (on), got {value!r}"
    elif name in CHAIN_VARIABLES:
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
    elif name.startswith("x0."):
        attr, index = SCALAR_VARIABLES[name]
        x0 = list(base.x0_deg)
        x0[index] = value
        try:
            base.replace(x0_deg=x0)
        except ConfigError as exc:
            return str(exc).removeprefix("config: ")
    return None


def _parse_report(
    r: ReportSpec, variables: Sequence[Variable], requirements: Sequence[Any] = ()
) -> ReportOptions:
    names = [v.name for v in variables]
    rho = [f"rho.{q.name}" for q in requirements]
    if r.metric != "success" and r.metric not in NUMERIC_METRICS and r.metric not in rho:
        raise _Bad(
            "report.metric",
            f"unknown metric {r.metric!r}; expected success or one of "
            f"{', '.join([*NUMERIC_METRICS, *rho])}",
        )
    if r.map is not None and "maps" in r.model_fields_set:  # maps = [] too: both were given
        raise _Bad("report", "give map = [x, y] or maps = [[x, y], ...], not both")
    pairs = [r.map] if r.map is not None else r.maps
    where = "report.map" if r.map is not None else "report.maps"
    maps = []
    for pair in pairs:
        if pair[0] == pair[1]:
            raise _Bad(where, f"expected two different variable names [x, y], got {pair!r}")
        for p in pair:
            if p not in names:
                raise _Bad(
                    where,
                    f"{p!r} is not a varied quantity of this study; varied: "
                    f"{', '.join(names) or 'none'}",
                )
        maps.append((pair[0], pair[1]))
    return ReportOptions(r.success_deg, tuple(maps), r.metric, r.worst, r.interval)


def _apply_values(
    base_d: dict[str, Any],
    values: Mapping[str, float],
    variables: Sequence[Variable],
    base: RunConfig,
) -> dict[str, Any]:
    d = dict(base_d)
    d["plant_params"] = dict(base_d["plant_params"])
    d["mismatch"] = dict(base_d["mismatch"])
    d["x0_deg"] = list(base_d["x0_deg"])
    for var in variables:
        value = values[var.name]
        if var.relative:
            value = value * _base_value(var.name, base)
        if var.name.startswith("params."):
            d["plant_params"][var.name.split(".", 1)[1]] = value
        elif var.name.startswith("mismatch."):
            d["mismatch"][var.name.split(".", 1)[1]] = value
        elif var.name in CHAIN_VARIABLES:
            group, field_name = var.name.split(".", 1)
            d[group] = dict(d[group])
            d[group][field_name] = int(round(value)) if field_name.endswith("_periods") else value
        elif var.name in REALISM_SWITCHES:
            if value:
                group, settings = REALISM_SWITCHES[var.name]
                d[group] = dict(d[group])
                for key, v in settings.items():
                    d[group][key] = base.plant_heli_params().u_max if v == "u_max" else v
        else:
            attr, index = SCALAR_VARIABLES[var.name]
            if index is None:
                d[attr] = value
            else:
                d[attr][index] = value
    return d


def parse_variables(
    vary: Mapping[str, Any], base: RunConfig, source: str = "vary"
) -> list[Variable]:
    """Variables in the study-file form (``{"params": {"K_f": {...}}}``), checked against
    ``base``; :class:`StudyError` (one line naming ``source``) if bad."""
    try:
        return _parse_vary(vary, base.plant, base, [base.case])
    except _Bad as exc:
        raise StudyError(f"{source}: {exc}") from None


def apply_values(
    base: RunConfig, values: Mapping[str, float], variables: Sequence[Variable]
) -> RunConfig:
    """``base`` with each variable set to its value (relative ones times the base value)."""
    return RunConfig.from_dict(
        _apply_values(base.to_dict(), values, variables, base), "randomised settings"
    )
