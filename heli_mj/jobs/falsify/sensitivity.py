"""``heli-mj sensitivity``: which varied quantities drive a requirement's robustness.

A global sensitivity analysis (SALib) of the robustness of one requirement over the box
of the study's varied quantities (:mod:`heli_mj.jobs.falsify.space`), per design:

- Sobol (default): Saltelli's scheme on a scrambled Sobol sequence, ``N (d + 2)`` runs
  for ``N`` base samples (a power of 2) and ``d`` variables. ``S1`` is the share of the
  robustness's variance that a variable explains alone, ``ST`` its share with all its
  interactions (``ST - S1``: what it does only together with others); both with a
  bootstrap 95 % interval. Variables are ranked by ``ST``.
- Morris: ``N (d + 1)`` runs on ``N`` one-at-a-time trajectories over a 4-level grid;
  ``mu*`` (the mean absolute elementary effect, robustness units per 2/3 of the range)
  ranks, ``sigma`` flags nonlinearity or interaction. Cheaper, a screening.

The inputs are uniform over the box (log-uniform on a log axis), not the study's own
distributions: the question is which variable matters over the range the study file
names. A run without a robustness (an error, a signal the design lacks) leaves its
design unanalysed; an infinite robustness (vacuously true) is clipped to the finite
range and counted in the report.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from heli_mj.jobs.falsify.engine import Evaluator, Interrupted, rho_of
from heli_mj.jobs.falsify.report import box_text, fixed, panels, save, write_files
from heli_mj.jobs.falsify.result import SearchResult
from heli_mj.jobs.falsify.space import Arm, SearchSpace
from heli_mj.jobs.study.errors import StudyError
from heli_mj.jobs.study.study import Study

METHODS = ("sobol", "morris")
RESAMPLES = 1000  # bootstrap resamples of the intervals


def _salib() -> Any:
    try:
        import SALib  # noqa: F401
    except ImportError:
        raise StudyError("sensitivity needs SALib: pip install 'heli-mj[falsify]'") from None


def design_matrix(d: int, samples: int, method: str, seed: int) -> np.ndarray:
    """The unit-box points SALib asks for (rows)."""
    _salib()
    problem = {"num_vars": d, "names": [f"x{i}" for i in range(d)], "bounds": [[0.0, 1.0]] * d}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        if method == "sobol":
            from SALib.sample import sobol

            return sobol.sample(problem, samples, calc_second_order=False, seed=seed)
        from SALib.sample import morris

        return morris.sample(problem, samples, num_levels=4, seed=seed)


def analyse(x: np.ndarray, y: np.ndarray, method: str, seed: int) -> dict[str, np.ndarray]:
    """SALib's indices of ``y`` (one value per row of ``x``)."""
    d = x.shape[1]
    problem = {"num_vars": d, "names": [f"x{i}" for i in range(d)], "bounds": [[0.0, 1.0]] * d}
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")
        if method == "sobol":
            from SALib.analyze import sobol

            si = sobol.analyze(
                problem,
                y,
                calc_second_order=False,
                num_resamples=RESAMPLES,
                conf_level=0.95,
                seed=seed,
            )
            return {k: np.asarray(si[k], dtype=float) for k in ("S1", "S1_conf", "ST", "ST_conf")}
        from SALib.analyze import morris

        mi = morris.analyze(
            problem, x, y, num_resamples=RESAMPLES, conf_level=0.95, num_levels=4, seed=seed
        )
        return {
            k: np.asarray(mi[k], dtype=float) for k in ("mu_star", "mu_star_conf", "sigma", "mu")
        }


@dataclass(frozen=True)
class ArmSensitivity:
    """One design's indices (or why it has none)."""

    arm: Arm
    runs: int
    indices: dict[str, list[float]] | None  # None: not analysed
    ranking: list[str]  # variable names, most influential first
    note: str  # why not analysed, or what was clipped
    spread: tuple[float, float]  # min and max robustness

    @property
    def spent(self) -> int:
        return self.runs


@dataclass(frozen=True, kw_only=True)
class SensitivityResult(SearchResult[ArmSensitivity]):
    """What :func:`sensitivity` did (the CLI prints it; ``report`` is the Markdown file)."""

    requirement: dict[str, Any]
    method: str
    samples: int
    seed: int
    variables: list[str]


#: Fewest samples whose indices the report calls reliable. Saltelli's estimators of S1
#: and ST have a standard error of order 1/sqrt(N) (index units, the indices lie in
#: [0, 1]): N = 64 keeps it near 0.1; below, an index can leave [0, 1] (N = 4 gave
#: ST = 2.077 +- 1.645). Morris: Campolongo et al. (2007) use 10 trajectories or more.
RELIABLE_SAMPLES = {"sobol": 64, "morris": 10}


def check_samples(method: str, samples: int) -> None:
    """Refuse a method or sample count that cannot run (before anything is loaded).

    Raises:
        StudyError: an unknown method, a Sobol N that is not a power of 2, N outside [2, 4096].
    """
    if method not in METHODS:
        raise StudyError(f"--method must be sobol or morris, got {method!r}")
    if method == "sobol" and (samples < 2 or samples & (samples - 1)):
        raise StudyError(
            f"--samples must be a power of 2 for Sobol (2, 4, 8, ... 1024), got {samples}"
        )
    if not 2 <= samples <= 4096:
        raise StudyError(f"--samples must be in [2, 4096], got {samples}")


def samples_warning(method: str, samples: int) -> str | None:
    """One line when ``samples`` is below :data:`RELIABLE_SAMPLES` (the run still goes on)."""
    least = RELIABLE_SAMPLES[method]
    if samples >= least:
        return None
    what = "base samples" if method == "sobol" else "trajectories"
    return (
        f"{samples} {what} is too few for reliable {method} indices (their error is of "
        f"order 1/sqrt(N) and an index may leave [0, 1]): use --samples {least} or more"
    )


def runs_needed(d: int, samples: int, method: str) -> int:
    """Runs per design: N (d + 2) for Sobol (first and total order), N (d + 1) for Morris."""
    return samples * (d + 2) if method == "sobol" else samples * (d + 1)


def sensitivity(
    study: Study,
    out: str | Path,
    requirement: str,
    *,
    samples: int = 32,
    method: str = "sobol",
    seed: int | None = None,
    designs: Sequence[str] | None = None,
    jobs: int | None = None,
    scheduler: str | None = None,
    progress: Callable[[int, int], None] | None = None,
    stop_requested: Callable[[], bool] | None = None,
    worker_init: Callable[[], None] | None = None,
) -> SensitivityResult:
    """Rank the varied quantities of ``study`` by their effect on ``requirement``.

    Args:
        samples: Sobol base samples N (a power of 2) or Morris trajectories.
        method: ``sobol`` or ``morris``.
        seed: Seeds the sample and the bootstrap (default: the study seed).
        designs: Only these designs (default: every design of the study).

    Raises:
        StudyError: a bad method or sample count, fewer than two varied quantities, no
            such requirement, SALib missing, a failed executor.
    """
    check_samples(method, samples)
    req = study.requirement(requirement)
    space = SearchSpace.from_study(study, what="a sensitivity analysis")
    if space.dim < 2:
        raise StudyError(
            f"{study.source}: a ranking needs two varied quantities or more; the "
            f"study varies only {space.names[0]}"
        )
    seed = study.seed if seed is None else int(seed)
    x = design_matrix(space.dim, samples, method, seed)
    arms = space.arms(designs)
    specs, origins = [], []
    for a in arms:
        for i, u in enumerate(x):
            specs.append(space.spec(a, u, i))
            origins.append(f"sensitivity {req.name} ({method}): {a.label}")
    interrupted = False
    out = Path(out)
    rows: list[dict[str, Any]] = []
    with Evaluator(
        study,
        out,
        jobs=jobs,
        scheduler=scheduler,
        progress=progress,
        stop_requested=stop_requested,
        worker_init=worker_init,
        planned=len(specs),
    ) as ev:
        try:
            rows = ev.evaluate(specs, origins)
        except Interrupted:
            interrupted = True
        tally = ev.tally()
    results = []
    for k, a in enumerate(arms):
        mine = rows[k * len(x) : (k + 1) * len(x)] if rows else []
        results.append(_analyse_arm(a, x, mine, req.name, method, seed, space.names))
    result = SensitivityResult(
        out=out,
        study=study.name,
        space=space.describe(),
        arms=results,
        **tally,
        interrupted=interrupted,
        requirement=req.to_dict(),
        method=method,
        samples=samples,
        seed=seed,
        variables=space.names,
    )
    if not interrupted:
        result = write_report(result)
    return result


def _analyse_arm(
    arm: Arm,
    x: np.ndarray,
    rows: list[dict[str, Any]],
    req: str,
    method: str,
    seed: int,
    names: list[str],
) -> ArmSensitivity:
    if not rows:
        return ArmSensitivity(arm, 0, None, [], "interrupted", (math.nan, math.nan))
    y = np.array([rho_of(r, req) for r in rows])
    missing = int(np.count_nonzero(np.isnan(y)))
    if missing:
        return ArmSensitivity(
            arm,
            len(rows),
            None,
            [],
            f"not analysed: {missing} of "
            f"{len(rows)} runs gave no robustness (an error, or a signal "
            "the design lacks)",
            (math.nan, math.nan),
        )
    finite = y[np.isfinite(y)]
    note = ""
    if finite.size < y.size:
        lo, hi = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 0.0)
        note = (
            f"{y.size - finite.size} infinite robustness value(s) clipped to [{lo:.3g}, {hi:.3g}]"
        )
        y = np.clip(y, lo, hi)
    spread = (float(y.min()), float(y.max()))
    if not np.ptp(y) > 0:
        return ArmSensitivity(
            arm,
            len(rows),
            None,
            [],
            "not analysed: the robustness is the "
            f"same ({spread[0]:.4g}) on every run: no variable moves it",
            spread,
        )
    idx = analyse(x, y, method, seed)
    key = "ST" if method == "sobol" else "mu_star"
    order = sorted(range(len(names)), key=lambda i: (-np.nan_to_num(idx[key][i], nan=-1.0), i))
    return ArmSensitivity(
        arm,
        len(rows),
        {k: [float(v) for v in vals] for k, vals in idx.items()},
        [names[i] for i in order],
        note,
        spread,
    )


# -- report ------------------------------------------------------------------------------


def ranking_rows(result: SensitivityResult) -> list[list[str]]:
    """The ranking table: design | rank | variable | the method's indices."""
    out = []
    for a in result.arms:
        if a.indices is None:
            out.append([a.arm.label, "-", "-", a.note])
            continue
        i_of = {n: i for i, n in enumerate(result.variables)}
        for rank, name in enumerate(a.ranking, 1):
            i = i_of[name]
            ix = a.indices
            if result.method == "sobol":
                cells = [
                    f"{fixed(ix['ST'][i])} ± {fixed(ix['ST_conf'][i])}",
                    f"{fixed(ix['S1'][i])} ± {fixed(ix['S1_conf'][i])}",
                ]
            else:
                cells = [
                    f"{fixed(ix['mu_star'][i])} ± {fixed(ix['mu_star_conf'][i])}",
                    fixed(ix["sigma"][i]),
                ]
            out.append([a.arm.label, str(rank), f"`{name}`", *cells])
    return out


def write_report(result: SensitivityResult) -> SensitivityResult:
    """``sensitivity-<requirement>.md``, ``.json`` and ``.png`` in the search folder;
    returns ``result`` with ``report`` set to the Markdown file."""
    out = result.out
    name = result.requirement["name"]
    d = len(result.variables)
    per = runs_needed(d, result.samples, result.method)
    head = (
        ["ST (total) ± 95 %", "S1 (first order) ± 95 %"]
        if result.method == "sobol"
        else ["mu* ± 95 %", "sigma"]
    )
    L = [
        f"# Sensitivity of `{name}` ({result.study})",
        "",
        f"- requirement `{name}`: `{result.requirement['text']}`",
        f"- method: {'Sobol (Saltelli, SALib)' if result.method == 'sobol' else 'Morris (SALib)'}"
        f", {result.samples} {'base samples' if result.method == 'sobol' else 'trajectories'}"
        f", {per} runs per design, seed {result.seed}; inputs uniform over the box "
        "(log-uniform on a log axis)",
        f"- box: {box_text(result.space)}",
        f"- runs: {result.runs} ({result.runs_text()}) in {result.wall_s:.1f} s",
        *([f"- **warning**: {w}"] if (w := samples_warning(result.method, result.samples)) else []),
        "",
        "## Ranking",
        "",
        (
            "Variables by their total-order index ST: the share of the robustness's variance "
            "they explain, interactions included (S1: alone)."
            if result.method == "sobol"
            else "Variables by mu*, the mean absolute elementary effect on the robustness (sigma: "
            "how much that effect varies: nonlinearity or interaction)."
        ),
        "",
        f"| design | rank | variable | {head[0]} | {head[1]} |",
        "|---|---:|---|---:|---:|",
    ]
    for row in ranking_rows(result):
        if len(row) == 4:
            L.append(f"| {row[0]} | - | - | {row[3]} | |")
        else:
            L.append("| " + " | ".join(row) + " |")
    notes = [f"- {a.arm.label}: {a.note}" for a in result.arms if a.note and a.indices]
    if notes:
        L += ["", *notes]
    figure = _figure(result, out / f"sensitivity-{name}.png")
    if figure is not None:
        L += ["", f"![sensitivity]({figure.name})"]
    data = {
        "study": result.study,
        "requirement": result.requirement,
        "method": result.method,
        "samples": result.samples,
        "samples_warning": samples_warning(result.method, result.samples),
        "seed": result.seed,
        "box": result.space,
        "runs": result.runs,
        "designs": [
            {
                "design": a.arm.label,
                "runs": a.runs,
                "ranking": a.ranking,
                "indices": a.indices,
                "note": a.note,
                "robustness_range": [_jf(a.spread[0]), _jf(a.spread[1])],
            }
            for a in result.arms
        ],
    }
    path, _ = write_files(out, f"sensitivity-{name}", L, data)
    return replace(result, report=path)


def _jf(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def _figure(result: SensitivityResult, path: Path) -> Path | None:
    arms = [(a, a.indices) for a in result.arms if a.indices is not None]
    if not arms:
        return None
    names = result.variables
    fig, axes = panels(1, (min(11.0, max(5.0, 0.8 * len(names) * len(arms) + 2)), 3.8))
    ax = axes[0, 0]
    width = 0.8 / len(arms)
    key, conf = ("ST", "ST_conf") if result.method == "sobol" else ("mu_star", "mu_star_conf")
    for j, (a, ix) in enumerate(arms):
        xs = np.arange(len(names)) + (j - (len(arms) - 1) / 2) * width
        ax.bar(
            xs,
            ix[key],
            width,
            yerr=np.nan_to_num(ix[conf]),
            capsize=3,
            label=a.arm.label,
        )
        if result.method == "sobol":
            ax.scatter(
                xs,
                ix["S1"],
                color="k",
                marker="_",
                s=120,
                zorder=5,
                label="S1 (first order)" if j == 0 else None,
            )
    ax.set_xticks(np.arange(len(names)), names, rotation=20, fontsize=8)
    ax.set_ylabel("ST (total order)" if result.method == "sobol" else "mu*")
    ax.grid(True, axis="y", alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(f"sensitivity of {result.requirement['name']}: {result.study}", fontsize=10)
    return save(fig, path)
