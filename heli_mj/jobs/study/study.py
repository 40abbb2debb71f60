"""A validated study: the :class:`Study`, the options of its report, and the reading of a
study file into one.

A :class:`Study` names the plant, the designs, gain sources and fault cases to
compare, and the varied quantities (:mod:`heli_mj.jobs.study.variables`), and expands
into its runs (:mod:`heli_mj.jobs.study.expansion`); its :meth:`Study.semantic`
content, hashed, is what a stored study is resumed against. :func:`load_study` reads
a file: its tables validated by :mod:`heli_mj.jobs.study.schema`, its gain, scenario,
rig, controller and requirements files found relative to it and fingerprinted (they
enter the run ids by their content hash, ``Study.fingerprints``), its variables and
requirements checked; every mistake is one line naming the file and the field
(:class:`StudyError`).
"""

from __future__ import annotations

import hashlib
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from heli_mj.jobs.study.columns import NUMERIC_METRICS
from heli_mj.jobs.study.errors import BadField, StudyError
from heli_mj.jobs.study.expansion import (
    SCHEMA,
    Arm,
    RunSpec,
    canonical_json,
    controller_label,
    expand,
    jsonable,
    sample_values,
    spec_for,
)
from heli_mj.jobs.study.schema import BaseSpec, ReportSpec, RequirementsFile, StudyFile
from heli_mj.jobs.study.variables import Variable, heli_param_names, mismatch_names, parse_vary
from heli_mj.plants.presets import RIGS
from heli_mj.settings import GAIN_SOURCES, ConfigError, RunConfig, label
from heli_mj_controllers.tomlfile import read_toml
from heli_mj_controllers.validation import one_line

# Bounds on a study's size (refused up front: a study of a billion runs never starts).
MAX_RUNS = int(os.environ.get("HELI_MJ_MAX_STUDY_RUNS", 1_000_000))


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
    def arms(self) -> tuple[Arm, ...]:
        """What runs at each sample and case: ``(label, design, gains)`` of every built-in
        design with every gain source, then ``(spec, None, None)`` of every controller."""
        built_in = tuple((d, d, g) for g in self.gains for d in self.designs)
        return built_in + tuple((c, None, None) for c in self.controllers)

    @property
    def n_runs(self) -> int:
        return self.n_samples * len(self.cases) * len(self.arms)

    def sample_values(self) -> list[tuple[int, dict[str, float]]]:
        """Every sample as ``(draw, {variable: value})``, in sample order
        (:func:`heli_mj.jobs.study.expansion.sample_values`)."""
        return sample_values(self)

    @cached_property
    def _runs(self) -> tuple[RunSpec, ...]:
        return expand(self)

    def runs(self) -> tuple[RunSpec, ...]:
        """Every run of the study, in a fixed order (sample, case, gains, design)."""
        return self._runs

    def spec_for(
        self,
        values: Mapping[str, float],
        case: str,
        arm: Arm,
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
        return spec_for(self, values, case, arm, ordinal=ordinal, sample=sample, draw=draw)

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
            "base": jsonable(self.base),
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
        return hashlib.sha256(canonical_json(self.semantic()).encode()).hexdigest()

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
            "gains": [label(g) for g in self.gains] + (["-"] if self.controllers else []),
            "cases": [label(c) for c in self.cases],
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


def _base_kwargs(base: Mapping[str, Any]) -> dict[str, Any]:
    """The ``[base]`` settings as RunConfig keywords (``params`` is ``plant_params``)."""
    kw = {k: v for k, v in base.items() if k not in ("params", "mismatch")}
    kw["plant_params"] = dict(base.get("params", {}))
    kw["mismatch"] = dict(base.get("mismatch", {}))
    return kw


# ---------------------------------------------------------------------------
# Reading a study file
# ---------------------------------------------------------------------------


def load_study(path: str | Path) -> Study:
    """Read and validate a study file.

    Raises:
        StudyError: One line naming the file and the bad field.
    """
    path = Path(path)
    data, text = read_toml(path, "study", StudyError)
    data.setdefault("name", path.stem)
    return Study.from_dict(data, source=str(path), base_dir=path.parent, text=text)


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
    except BadField as exc:
        raise StudyError(f"{source}: {exc}") from None


def _fingerprint(path: Path) -> str:
    """sha256 of a text file (its content, not where it lies)."""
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
            raise BadField(
                "gains",
                f"unknown gain source {g!r}; expected paper, corrected, "
                "corrected-quanser, corrected-trento or a gains .json file",
            )
        path = (base_dir / g).resolve()
        if not path.is_file():
            raise BadField("gains", f"gains file {g!r} not found (relative to the study file)")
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
            raise BadField(
                "cases",
                f"unknown case {c!r}; expected {', '.join(BUILTIN)} or a scenario .toml file",
            )
        path = (base_dir / c).resolve()
        try:  # the one parser of scenarios (heli_mj.resolved), as each run will parse it
            resolve_case(str(path))
        except ConfigError as exc:
            raise BadField("cases", str(exc).replace(str(path), c)) from None
        fingerprints[str(path)] = _fingerprint(path)
        cases.append(str(path))
    controllers = []
    for spec in f.controllers:
        from heli_mj.loop.controller import ControllerError
        from heli_mj.loop.factory import check_spec, external_kind, source_info, split_spec

        try:
            check_spec(spec)
        except ControllerError as exc:
            raise BadField("controllers", str(exc)) from None
        kind = external_kind(spec)
        if kind == "lockstep":  # another process: nothing to fingerprint but the address
            fingerprints[spec] = spec
            controllers.append(spec)
            continue
        if kind == "fmu":
            path = (base_dir / spec).resolve()
            if not path.is_file():
                raise BadField("controllers", f"{spec}: no such file (relative to the study file)")
            fingerprints[str(path)] = hashlib.sha256(path.read_bytes()).hexdigest()
            controllers.append(str(path))
            continue
        target, factory = split_spec(spec)
        resolved = spec
        if target.endswith(".py") or "/" in target:
            path = (base_dir / target).resolve()
            if not path.is_file():
                raise BadField("controllers", f"{spec}: no such file (relative to the study file)")
            resolved = f"{path}:{factory}"
            fingerprints[resolved] = _fingerprint(path)
        else:
            try:
                fingerprints[resolved] = source_info(spec).get("sha256", "")
            except ControllerError as exc:
                raise BadField("controllers", str(exc)) from None
        controllers.append(resolved)
    base = _parse_base(f.base, f.plant)
    rig = f.rig
    if rig.endswith(".toml"):
        path = (base_dir / rig).resolve()
        if not path.is_file():
            raise BadField("rig", f"{rig}: no such rig file (relative to the study file)")
        rig = str(path)
        from heli_mj.plants.rigfile import RigFileError, flattened_text

        try:  # the rig the runs see, its chain of bases included
            fingerprints[rig] = hashlib.sha256(flattened_text(path).encode()).hexdigest()
        except RigFileError as exc:
            raise BadField("rig", str(exc)) from None
    elif rig not in RIGS:
        from heli_mj.plants.presets import PresetError, get_preset

        try:  # the one look-up of rigs: its line names the presets
            get_preset(rig)
        except PresetError as exc:
            raise BadField("rig", str(exc)) from None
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
        raise BadField("base", str(exc).removeprefix("base: ")) from None
    variables = parse_vary(f.vary, f.plant, base_cfg, cases)
    has_random = any(v.dist is not None for v in variables)
    if f.samples is None and has_random:
        raise BadField(
            "samples", "missing: random variables need samples = N (draws per grid point)"
        )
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
        raise BadField(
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
            raise BadField(
                where,
                f'expected a table of name = "formula" or a requirements .toml file, got {r!r}',
            )
        if not path.is_file():
            raise BadField(where, f"requirements file {r!r} not found (relative to the study file)")
        data, _ = read_toml(path, "requirements", StudyError)
        try:
            r = RequirementsFile.model_validate(data).requirements
        except ValidationError as exc:
            raise BadField(where, one_line(exc, Path(r).name, RequirementsFile)) from None
        where = f"requirements ({Path(path).name})"
        if not r:
            raise BadField(where, "the file names no requirement")
    else:
        try:
            r = RequirementsFile.model_validate({"requirements": r}).requirements
        except ValidationError as exc:
            text = one_line(exc, "", RequirementsFile)
            raise BadField(text.split(": ", 1)[0], text.split(": ", 1)[1]) from None
    from heli_mj.records.requirements import STLError, compile_requirement

    out = []
    for name, text in r.items():
        try:
            out.append(compile_requirement(name, text, dt=base.dt_control, duration=base.duration))
        except STLError as exc:
            raise BadField(
                f"{where}.{name}" if where == "requirements" else f"{where}: {name}", str(exc)
            ) from None
    return tuple(out)


def _check_gains(source: str, design: str) -> None:
    if source == "paper" and design == "separated":
        raise BadField(
            "gains",
            "the paper prints no gains for the separated design; use "
            'gains = ["corrected"] or a gains file',
        )
    if source not in GAIN_SOURCES:
        from heli_mj_controllers.gains import Gains, GainsError

        try:
            Gains.load(Path(source))
        except GainsError as exc:
            raise BadField("gains", f"{Path(source).name}: {exc}") from None


def _parse_base(b: BaseSpec, plant: str) -> dict[str, Any]:
    out: dict[str, Any] = {
        k: v
        for k, v in b.model_dump().items()
        if v is not None and v != {} and k not in ("params", "mismatch")
    }
    if b.params:
        bad = [k for k in b.params if k not in heli_param_names()]
        if bad:
            raise BadField(
                f"base.params.{bad[0]}",
                f"unknown parameter; valid: {', '.join(heli_param_names())}",
            )
        out["params"] = dict(b.params)
    if b.mismatch:
        if plant != "mujoco":
            raise BadField(
                "base.mismatch",
                'mismatch options need plant = "mujoco" (the analytic model has none)',
            )
        bad = [k for k in b.mismatch if k not in mismatch_names()]
        if bad:
            raise BadField(
                f"base.mismatch.{bad[0]}", f"unknown option; valid: {', '.join(mismatch_names())}"
            )
        out["mismatch"] = dict(b.mismatch)
        _check_mismatch("base.mismatch", out["mismatch"])
    return out


def _check_mismatch(where: str, values: Mapping[str, float]) -> None:
    from heli_mj.plants.rig import Mismatch

    try:
        Mismatch.from_dict(values)
    except ValueError as exc:
        raise BadField(where, str(exc)) from None


def _parse_report(
    r: ReportSpec, variables: Sequence[Variable], requirements: Sequence[Any] = ()
) -> ReportOptions:
    names = [v.name for v in variables]
    rho = [f"rho.{q.name}" for q in requirements]
    if r.metric != "success" and r.metric not in NUMERIC_METRICS and r.metric not in rho:
        raise BadField(
            "report.metric",
            f"unknown metric {r.metric!r}; expected success or one of "
            f"{', '.join([*NUMERIC_METRICS, *rho])}",
        )
    if r.map is not None and "maps" in r.model_fields_set:  # maps = [] too: both were given
        raise BadField("report", "give map = [x, y] or maps = [[x, y], ...], not both")
    pairs = [r.map] if r.map is not None else r.maps
    where = "report.map" if r.map is not None else "report.maps"
    maps = []
    for pair in pairs:
        if pair[0] == pair[1]:
            raise BadField(where, f"expected two different variable names [x, y], got {pair!r}")
        for p in pair:
            if p not in names:
                raise BadField(
                    where,
                    f"{p!r} is not a varied quantity of this study; varied: "
                    f"{', '.join(names) or 'none'}",
                )
        maps.append((pair[0], pair[1]))
    return ReportOptions(r.success_deg, tuple(maps), r.metric, r.worst, r.interval)
