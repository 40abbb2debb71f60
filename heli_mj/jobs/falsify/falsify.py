"""``heli-mj falsify``: search the study's box for inputs that violate a requirement.

For each design (each case x design or controller of the study file), a CMA-ES search
(:mod:`heli_mj.jobs.falsify.optimise`) minimises the robustness of one requirement over
the box of the study's varied quantities (:mod:`heli_mj.jobs.falsify.space`). A run
whose robustness is below 0 is a *counterexample*: a concrete plant, fault and pose
under which the design violates the requirement, with the command that replays it. A
search that finds none says "none found in N runs": a search is not a proof, and the
report never calls a design safe.

Every run goes to the search store (:mod:`heli_mj.jobs.falsify.engine`), so a killed
search resumes where it stopped and two searches of one folder share their runs.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from heli_mj.jobs.falsify.engine import Evaluator, Interrupted, ask_tell, rho_of
from heli_mj.jobs.falsify.optimise import CMASearch
from heli_mj.jobs.falsify.report import (
    BoxAxis,
    box_axes,
    box_text,
    fmt,
    panels,
    save,
    write_files,
)
from heli_mj.jobs.falsify.result import SearchResult
from heli_mj.jobs.falsify.space import Arm, SearchSpace
from heli_mj.jobs.study.errors import StudyError
from heli_mj.jobs.study.study import Study
from heli_mj.records.files import atomic_write

MAX_BUDGET = 100_000
REPLAYS_PER_ARM = 5  # counterexamples per design written to replay/ with their command


@dataclass
class Point:
    """One evaluated candidate: where, what it gave, how to replay it."""

    step: int
    generation: int
    values: dict[str, float]  # as written in the study file
    rho: float  # NaN: no value (error, or a signal the run lacks)
    run_id: str
    status: str
    config: str  # the stored RunConfig JSON


@dataclass
class ArmResult:
    arm: Arm
    points: list[Point]
    stopped_by: str  # budget | counterexample | "" (interrupted)

    @property
    def spent(self) -> int:
        return len(self.points)

    @property
    def counterexamples(self) -> list[Point]:
        return sorted((p for p in self.points if p.rho < 0), key=lambda p: (p.rho, p.step))

    @property
    def least(self) -> Point | None:
        ok = [p for p in self.points if not math.isnan(p.rho)]
        return min(ok, key=lambda p: (p.rho, p.step)) if ok else None

    @property
    def first_counterexample(self) -> int | None:
        """The 1-based run of the search that first violated the requirement."""
        return next((p.step + 1 for p in self.points if p.rho < 0), None)

    @property
    def applicable(self) -> bool:
        return self.least is not None

    def verdict(self) -> str:
        if not self.applicable:
            return "n/a (no run gave a robustness: the design lacks a signal it reads)"
        n = len(self.counterexamples)
        if n:
            return f"FALSIFIED: {n} counterexample{'s' if n != 1 else ''} in {self.spent} runs"
        return f"none found in {self.spent} runs"


@dataclass(frozen=True, kw_only=True)
class FalsifyResult(SearchResult[ArmResult]):
    """What :func:`falsify` did (the CLI prints it; ``report`` is the Markdown file,
    ``data`` its JSON, ``replays`` the configuration of each replayed run by run id)."""

    requirement: dict[str, Any]
    budget: int
    seed: int
    popsize: int | None
    stop_at_first: bool
    data: Path | None = None
    replays: dict[str, Path] = field(default_factory=dict)

    @property
    def falsified(self) -> bool:
        return any(a.counterexamples for a in self.arms)


def falsify(
    study: Study,
    out: str | Path,
    requirement: str,
    *,
    budget: int = 100,
    seed: int | None = None,
    popsize: int | None = None,
    stop_at_first: bool = True,
    designs: Sequence[str] | None = None,
    jobs: int | None = None,
    scheduler: str | None = None,
    progress: Callable[[int, int], None] | None = None,
    stop_requested: Callable[[], bool] | None = None,
    worker_init: Callable[[], None] | None = None,
) -> FalsifyResult:
    """Search for counterexamples of ``requirement`` in every design of ``study``.

    Args:
        study: A study with ``[vary]`` (the box) and ``[requirements]``.
        out: The search folder (created; rerun to resume).
        requirement: The name of the requirement to falsify.
        budget: Runs per design (distinct candidates; a hard limit).
        seed: Seeds the searches (default: the study seed).
        popsize: CMA-ES population (default 4 + 3 ln d).
        stop_at_first: End a design's search after the generation that found its first
            counterexample (False: spend the whole budget minimising).
        designs: Only these designs (default: every design of the study).
        jobs, scheduler, progress, stop_requested, worker_init: as :func:`run_study`.

    Raises:
        StudyError: no such requirement, no varied quantity, a bad budget, a folder of
            another study, a failed executor.
    """
    if not 1 <= budget <= MAX_BUDGET:
        raise StudyError(f"--budget must be in [1, {MAX_BUDGET}] runs, got {budget}")
    if popsize is not None and popsize < 2:
        raise StudyError(f"--popsize must be >= 2, got {popsize}")
    req = study.requirement(requirement)
    space = SearchSpace.from_study(study, what="falsify")
    arms = space.arms(designs)
    seed = study.seed if seed is None else int(seed)
    nominal = space.nominal_unit()
    inside = bool(np.all((nominal >= 0.0) & (nominal <= 1.0)))
    searches = [
        CMASearch(
            space.dim,
            budget,
            seed=seed,
            stream=a.index,
            popsize=popsize,
            stop_at_first=stop_at_first,
            nominal=nominal if inside else None,
        )
        for a in arms
    ]
    found: list[dict[tuple[float, ...], dict[str, Any]]] = [{} for _ in arms]
    interrupted = False
    out = Path(out)
    with Evaluator(
        study,
        out,
        jobs=jobs,
        scheduler=scheduler,
        progress=progress,
        stop_requested=stop_requested,
        worker_init=worker_init,
        planned=budget * len(arms),
    ) as ev:

        def score(k: int, batch: Any, rows: list[dict[str, Any]]) -> list[float]:
            for u, row in zip(batch, rows, strict=True):
                found[k][tuple(u.tolist())] = row
            return [rho_of(r, req.name) for r in rows]

        try:
            ask_tell(
                ev, searches, arms, space, lambda arm: f"falsify {req.name}: {arm.label}", score
            )
        except Interrupted:
            interrupted = True
        results = []
        for arm, s, rows_at in zip(arms, searches, found, strict=True):
            points = []
            for e in s.evaluations:
                row = rows_at[tuple(e.u.tolist())]
                points.append(
                    Point(
                        e.step,
                        e.generation,
                        space.values(e.u),
                        e.value,
                        row["run_id"],
                        row["status"],
                        row["config"],
                    )
                )
            results.append(ArmResult(arm, points, s.stopped_by))
        result = FalsifyResult(
            out=out,
            study=study.name,
            space=space.describe(),
            arms=results,
            **ev.tally(),
            interrupted=interrupted,
            requirement=req.to_dict(),
            budget=budget,
            seed=seed,
            popsize=popsize,
            stop_at_first=stop_at_first,
        )
    if not interrupted:
        result = write_report(result, space)
    return result


# -- report ----------------------------------------------------------------------------


def _values_text(values: dict[str, float]) -> str:
    return ", ".join(f"{k} = {fmt(v, 5)}" for k, v in values.items())


def write_report(result: FalsifyResult, space: SearchSpace | None = None) -> FalsifyResult:
    """``falsify-<requirement>.md``, ``.json`` and ``.png``, and the replay configurations;
    returns ``result`` with ``report``, ``data`` and ``replays`` set to the files written."""
    from heli_mj.jobs.study.summary import replay_command

    out = result.out
    name = result.requirement["name"]
    replay_dir = out / "replay"
    replays: dict[str, Path] = {}

    def replay(p: Point) -> str:
        if p.run_id not in replays:
            replay_dir.mkdir(exist_ok=True)
            path = replay_dir / f"{p.run_id}.json"
            atomic_write(path, json.dumps(json.loads(p.config), indent=2) + "\n")
            replays[p.run_id] = path
        return replay_command(p.run_id, replays[p.run_id])

    mode = (
        "stops at the end of the generation that finds the first counterexample"
        if result.stop_at_first
        else "spends the whole budget minimising"
    )
    L = [
        f"# Falsification of `{name}` ({result.study})",
        "",
        f"- requirement `{name}`: `{result.requirement['text']}`; a run violates it when "
        "its robustness rho < 0 (rho is the signed margin, in the units of the compared "
        "signals)",
        f"- search: CMA-ES (pycma), at most {result.budget} runs per design, seed "
        f"{result.seed}, population {result.popsize or 'default (4 + 3 ln d)'}; it {mode}",
        f"- box: {box_text(result.space, log_scale=True)}",
        f"- runs: {result.runs} ({result.runs_text()}) in "
        f"{result.wall_s:.1f} s; every run is stored in `study.sqlite` with its "
        "configuration",
        "",
        "## Verdicts",
        "",
        "| design | verdict | runs | first counterexample at run | least robust rho | "
        "least robust input |",
        "|---|---|---:|---:|---:|---|",
    ]
    for a in result.arms:
        least = a.least
        L.append(
            f"| {a.arm.label} | {a.verdict()} | {a.spent} | "
            f"{a.first_counterexample or '-'} | "
            f"{fmt(least.rho) if least else 'n/a'} | "
            f"{_values_text(least.values) if least else '-'} |"
        )
    L += [
        "",
        '"None found in N runs" means what it says: the search spent N runs without '
        "a violation. It is not a proof that none exists (a smaller or narrower failure "
        "region can hide between the candidates); a grid, a boundary trace "
        "(`heli-mj boundary`) or a larger budget look further.",
        "",
    ]
    for a in result.arms:
        ces = a.counterexamples
        least = a.least
        L += [f"## {a.arm.label}", ""]
        if ces:
            L += [
                f"{len(ces)} counterexample(s); the {min(len(ces), REPLAYS_PER_ARM)} least "
                "robust with the command that replays them (full record: MCAP, plots):",
                "",
                "| rank | rho | input | run |",
                "|---:|---:|---|---|",
            ]
            for i, p in enumerate(ces[:REPLAYS_PER_ARM]):
                L.append(f"| {i + 1} | {fmt(p.rho)} | {_values_text(p.values)} | `{p.run_id}` |")
            L += ["", "```sh"] + [replay(p) for p in ces[:REPLAYS_PER_ARM]] + ["```", ""]
        elif least is not None:
            L += [
                f"None found in {a.spent} runs. Least robust input (rho = "
                f"{fmt(least.rho)}): {_values_text(least.values)}",
                "",
                "```sh",
                replay(least),
                "```",
                "",
            ]
        else:
            L += [a.verdict(), ""]
    figure = _figure(result, out / f"falsify-{name}.png")
    if figure is not None:
        L += ["## Search", "", f"![search]({figure.name})", ""]
    data = {
        "study": result.study,
        "requirement": result.requirement,
        "budget": result.budget,
        "seed": result.seed,
        "box": result.space,
        "runs": result.runs,
        "ran": result.ran,
        "reused": result.reused,
        "designs": [
            {
                "design": a.arm.label,
                "verdict": a.verdict(),
                "runs": a.spent,
                "stopped_by": a.stopped_by,
                "first_counterexample_at": a.first_counterexample,
                "counterexamples": [_point(p) for p in a.counterexamples],
                "least_robust": _point(a.least) if a.least else None,
                "evaluations": [_point(p) for p in a.points],
            }
            for a in result.arms
        ],
    }
    path, data_path = write_files(out, f"falsify-{name}", L, data)
    return replace(result, report=path, data=data_path, replays=replays)


def _point(p: Point) -> dict[str, Any]:
    return {
        "step": p.step + 1,
        "generation": p.generation,
        "rho": _json_float(p.rho),
        "values": p.values,
        "run_id": p.run_id,
        "status": p.status,
    }


def _json_float(v: float) -> float | str | None:
    if math.isnan(v):
        return None
    if math.isinf(v):
        return "+inf" if v > 0 else "-inf"
    return v


def _figure(result: FalsifyResult, path: Path) -> Path | None:
    """Running minimum of rho per design, and the candidates in the first two variables."""
    arms = [a for a in result.arms if a.applicable]
    if not arms:
        return None
    box = result.space
    two = len(box) >= 2
    fig, axes = panels(1 + len(arms), (4.2 * (1 + len(arms)), 3.8))
    ax = axes[0, 0]
    for a in arms:
        rho = np.array([p.rho for p in a.points])
        finite = np.where(np.isnan(rho), np.inf, rho)
        ax.step(
            np.arange(1, rho.size + 1),
            np.minimum.accumulate(finite),
            where="post",
            label=a.arm.label,
        )
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xlabel("run of the search")
    ax.set_ylabel(f"least robustness so far ({result.requirement['name']})")
    ax.set_yscale("symlog", linthresh=0.1)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    for ax, a in zip(axes[0, 1:], arms, strict=True):
        xs = np.array([p.values[box[0]["name"]] for p in a.points])
        ys = (
            np.array([p.values[box[1]["name"]] for p in a.points])
            if two
            else np.array([p.rho for p in a.points])
        )
        rho = np.array([p.rho for p in a.points])
        bad = rho < 0
        ax.scatter(xs[~bad], ys[~bad], s=14, c="tab:green", label="rho >= 0")
        ax.scatter(xs[bad], ys[bad], s=22, c="tab:red", marker="x", label="rho < 0")
        box_axes(
            ax,
            BoxAxis.of(box[0], " (x base)"),
            BoxAxis.of(box[1], " (x base)") if two else None,
        )
        if not two:
            ax.set_ylabel("rho")
        ax.set_title(a.arm.label, fontsize=10)
        ax.legend(fontsize=7)
    return save(fig, path, f"falsify {result.requirement['name']}: {result.study}")
