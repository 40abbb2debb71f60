"""A study's expansion into runs, and the ids and seeds that make each run reproducible.

Samples are the Cartesian product of the grid variables times ``samples`` draws of
the random ones (:func:`sample_values`); each sample runs on every case with every
arm (design x gain source, then each user controller) as a :class:`RunSpec`
(:func:`expand`). A run's id is a hash of its resolved inputs (:func:`run_id`), its
noise seed a hash of the study seed and its draw (:func:`noise_seed`): neither
depends on a worker, the clock or the order runs finish in.
"""

from __future__ import annotations

import hashlib
import itertools
import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

from heli_mj.jobs.study.errors import StudyError
from heli_mj.jobs.study.variables import Variable, applied, base_value
from heli_mj.settings import RunConfig, label

SCHEMA = 3  # bumps when stored rows or run ids change meaning (2: 6-state runs, controllers;
#            3: a robustness column per requirement)

#: What runs at a sample and case: ``(label, design, gains)``, design and gains None
#: for a user controller (see :attr:`heli_mj.jobs.study.study.Study.arms`).
Arm = tuple[str, str | None, str | None]


class Expandable(Protocol):
    """What the expansion reads of a study (:class:`heli_mj.jobs.study.study.Study`)."""

    @property
    def seed(self) -> int: ...

    @property
    def samples(self) -> int: ...

    @property
    def variables(self) -> tuple[Variable, ...]: ...

    @property
    def cases(self) -> tuple[str, ...]: ...

    @property
    def fingerprints(self) -> dict[str, str]: ...

    @property
    def source(self) -> str: ...

    @property
    def grid_variables(self) -> tuple[Variable, ...]: ...

    @property
    def random_variables(self) -> tuple[Variable, ...]: ...

    @property
    def arms(self) -> Sequence[Arm]: ...

    def base_config(self) -> RunConfig: ...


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


def controller_label(spec: str) -> str:
    """A user controller as reports name it: ``file.py:factory`` or ``module:factory``."""
    target, _, factory = spec.rpartition(":")
    return f"{Path(target).name if target.endswith('.py') else target}:{factory}"


def noise_seed(study_seed: int, draw: int) -> int:
    """The sensor-noise seed of draw ``draw``: a hash of the study seed and the draw index."""
    h = hashlib.sha256(f"heli-mj/study/noise/{study_seed}/{draw}".encode()).digest()
    return int.from_bytes(h[:4], "little") & 0x7FFFFFFF


def canonical_json(obj: Any) -> str:
    """``obj`` as the JSON text its hashes are taken of: sorted keys, no spaces, no NaN."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False)


def jsonable(obj: Any) -> Any:
    """``obj`` with every mapping a dict and every tuple a list (as JSON reads it back)."""
    if isinstance(obj, Mapping):
        return {k: jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [jsonable(v) for v in obj]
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
    payload = canonical_json({"schema": SCHEMA, "config": d})
    return hashlib.sha256(payload.encode()).hexdigest()[:16]


def sample_values(study: Expandable) -> list[tuple[int, dict[str, float]]]:
    """Every sample of ``study`` as ``(draw, {variable: value})``, in sample order.

    Samples are the Cartesian product of the grid variables (in file order,
    the last varying fastest) times ``samples`` draws of the random
    variables; each grid point sees the same draws and noise seeds (common
    random numbers, so a map compares like with like).
    """
    grids = study.grid_variables
    draws = {v.name: v.draw(study.samples, study.seed).tolist() for v in study.random_variables}
    out = []
    for point in itertools.product(*(v.values for v in grids)):
        for r in range(study.samples):
            values = {v.name: float(x) for v, x in zip(grids, point, strict=True)}
            values.update({name: float(x[r]) for name, x in draws.items()})
            out.append((r, {v.name: values[v.name] for v in study.variables}))
    return out


def _arm_config(d: dict[str, Any], case: str, arm: Arm) -> dict[str, Any]:
    """The configuration of one arm on ``case`` from the sample's settings ``d``."""
    name, design, gains = arm
    if design is not None:
        return dict(d, case=case, gains=gains, design=design, controller=None)
    return dict(d, case=case, controller=name)


def _arm_name(arm: Arm) -> str:
    name, design, _ = arm
    return design if design is not None else controller_label(name)


def expand(study: Expandable) -> tuple[RunSpec, ...]:
    """Every run of ``study`` in a fixed order (sample, case, gains, design).

    Raises:
        StudyError: Two samples have the same inputs (duplicate values).
    """
    base = study.base_config()
    base_d = base.to_dict()
    specs: list[RunSpec] = []
    seen: dict[str, int] = {}
    for sample, (draw, values) in enumerate(sample_values(study)):
        d = applied(base_d, values, study.variables, base)
        d["seed"] = noise_seed(study.seed, draw)
        for case in study.cases:
            for arm in study.arms:
                cfg = _arm_config(d, case, arm)
                rid = run_id(cfg, study.fingerprints)
                if rid in seen:
                    raise StudyError(
                        f"{study.source}: samples {seen[rid]} and {sample} "
                        "have the same inputs; remove the duplicate values"
                    )
                seen[rid] = sample
                gains = arm[2]
                specs.append(
                    RunSpec(
                        len(specs),
                        rid,
                        sample,
                        draw,
                        label(case),
                        label(gains) if gains else "-",
                        _arm_name(arm),
                        d["seed"],
                        values,
                        cfg,
                    )
                )
    return tuple(specs)


def spec_for(
    study: Expandable,
    values: Mapping[str, float],
    case: str,
    arm: Arm,
    *,
    ordinal: int,
    sample: int,
    draw: int = 0,
) -> RunSpec:
    """A run of ``study`` at any ``values`` (see :meth:`~heli_mj.jobs.study.study.Study.spec_for`)."""
    full = {
        v.name: float(values[v.name])
        if v.name in values
        else (1.0 if v.relative else base_value(v.name, study.base_config()))
        for v in study.variables
    }
    base = study.base_config()
    d = applied(base.to_dict(), full, study.variables, base)
    d["seed"] = noise_seed(study.seed, draw)
    cfg = _arm_config(d, case, arm)
    gains = arm[2]
    return RunSpec(
        ordinal,
        run_id(cfg, study.fingerprints),
        sample,
        draw,
        label(case),
        label(gains) if gains else "-",
        _arm_name(arm),
        d["seed"],
        full,
        cfg,
    )
