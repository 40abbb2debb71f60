"""``heli-mj lab``: the lab's tracking task with the paper's fault cases, for every design,
on both plants, in one command (``docs/tracking.md``).

Runs the ``lab`` reference profile (from rest, level) with the faults of case 1
(none), case 2 and case 3 in their first 20 s, for the nominal, separated and
integrated designs (corrected gains) on the analytic model and the MuJoCo rig, and
writes ``lab.md`` (the tracking metrics of every run and what the fault costs each
design), ``lab.png`` and ``results.json``.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

from heli_mj.jobs.experiment import RunConfig, run_experiment
from heli_mj.records.files import atomic_write
from heli_mj.settings import PLANTS, PlantName
from heli_mj_controllers.designs import DESIGNS, DesignName

CASES = {"case1": "lab", "case2": "lab-case2", "case3": "lab-case3"}


def _scenario(examples: Path, case: str) -> str:
    return str(examples / f"{CASES[case]}.toml")


#: Where ``heli-mj lab`` starts every run: at rest and level (deg, deg/s), not at the
#: paper's 30/18 deg (docs/tracking.md). A plain ``heli-mj run --case
#: examples/scenarios/lab.toml`` needs ``--x0-deg 0,0,0,0`` to be the same run.
LAB_X0_DEG = (0.0, 0.0, 0.0, 0.0)


def lab_config(
    plant: PlantName,
    case: str,
    design: DesignName,
    *,
    duration: float = 60.0,
    seed: int = 0,
    examples: Path | None = None,
) -> RunConfig:
    """The run of the grid for ``plant``, ``case`` (case1-3) and ``design``."""
    examples = examples or Path(__file__).resolve().parents[2] / "examples" / "scenarios"
    return RunConfig(
        plant=plant,
        case=_scenario(examples, case),
        design=design,
        duration=duration,
        seed=seed,
        x0_deg=list(LAB_X0_DEG),
    )


def lab_report(
    out: str | Path,
    *,
    duration: float = 60.0,
    seed: int = 0,
    examples: Path | None = None,
    progress: Callable[[int, int], None] | None = None,
    stop_requested: Callable[[], bool] | None = None,
) -> dict[str, Path]:
    """Run the lab task grid and write the report into ``out`` (see the module docstring).

    ``out`` must be new, empty or an earlier ``lab`` folder (``records/folders.py``), held
    for the call. The report needs every run: a stop request before the last writes
    nothing (an earlier complete report stays as it was) and returns ``{}``.
    """
    from heli_mj.records.folders import claim_folder

    out = Path(out)
    with claim_folder(out, "lab", resumable=True):
        return _lab_report(out, duration, seed, examples, progress, stop_requested)


def _lab_report(
    out: Path,
    duration: float,
    seed: int,
    examples: Path | None,
    progress: Callable[[int, int], None] | None,
    stop_requested: Callable[[], bool] | None,
) -> dict[str, Path]:
    from heli_mj.records.tracking_plots import lab_figure

    examples = examples or Path(__file__).resolve().parents[2] / "examples" / "scenarios"
    todo = [(p, c, d) for p in PLANTS for c in CASES for d in DESIGNS]
    costs: list[dict[str, Any]] = []
    shown: dict[str, Any] = {}
    for i, (plant, case, design) in enumerate(todo):
        if stop_requested is not None and stop_requested():
            break
        cfg = lab_config(plant, case, design, duration=duration, seed=seed, examples=examples)
        exp = run_experiment(cfg)
        tm = exp.metrics["tracking"]
        costs.append(
            {
                "plant": plant,
                "case": case,
                "design": design,
                **{k: v for k, v in tm.items() if k != "steps"},
                "steps": tm["steps"],
                "diverged": exp.metrics["diverged"],
            }
        )
        if plant == "mujoco" and case == "case3":
            shown[design] = exp.trajectory
        if progress is not None:
            progress(i + 1, len(todo))
    if len(costs) < len(todo) or (stop_requested is not None and stop_requested()):
        return {}
    paths = {"results": out / "results.json", "report": out / "lab.md"}
    atomic_write(paths["results"], json.dumps(costs, indent=2) + "\n")
    if shown:
        paths["figure"] = lab_figure(
            shown, costs, out / "lab.png", "lab profile with case 3 faults, MuJoCo rig"
        )
    atomic_write(paths["report"], _markdown(costs, duration))
    return paths


def fault_cost(
    costs: list[dict[str, Any]], metric: str = "rms_err_travel_deg"
) -> dict[tuple[str, str, str], float]:
    """``metric`` of each (plant, design, faulty case) over its fault-free value."""
    base = {(c["plant"], c["design"]): c[metric] for c in costs if c["case"] == "case1"}
    return {
        (c["plant"], c["design"], c["case"]): c[metric] / base[(c["plant"], c["design"])]
        for c in costs
        if c["case"] != "case1"
        and (c["plant"], c["design"]) in base
        and base[(c["plant"], c["design"])]
    }


def _markdown(costs: list[dict[str, Any]], duration: float) -> str:
    def f(v: Any) -> str:
        return "-" if v is None else f"{v:.3g}"

    lines = [
        "# The lab task with the paper's fault cases",
        "",
        f"The `lab` profile ({duration:g} s, from rest and level; docs/tracking.md) on "
        "both plants, for the three designs with the corrected gains, with the faults "
        "of case 1 (none), 2 and 3 in the first 20 s. Generated by `heli-mj lab`.",
        "",
        "| plant | case | design | RMS elev err (deg) | RMS travel err (deg) | max travel "
        "err (deg) | RMS pitch err (deg) | step up: settling (s) / overshoot (%) | "
        "effort RMS (V) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for c in costs:
        up = next((s for s in c["steps"] if s["axis"] == "elevation" and s["to_deg"] > 0), None)
        step = f"{f(up['settling_s'])} / {f(up['overshoot_pct'])}" if up else "-"
        lines.append(
            f"| {c['plant']} | {c['case']} | {c['design']} | "
            f"{f(c['rms_err_elevation_deg'])} | {f(c['rms_err_travel_deg'])} | "
            f"{f(c['max_abs_err_travel_deg'])} | {f(c['rms_err_pitch_deg'])} | {step} | "
            f"{f(c['effort_rms_V'])} |"
        )
    ratio = fault_cost(costs)
    if ratio:
        lines += ["", "What the fault costs (RMS travel error with the fault / without):", ""]
        for (plant, design, case), r in sorted(ratio.items()):
            lines.append(f"- {plant}, {design}, {case}: x{r:.3g}")
    return "\n".join(lines) + "\n"
