"""The identification job: check every input, fit, and write the outputs atomically.

:func:`identify` takes an :class:`IdentifyRequest` (typed; the CLI builds it) and the
``stop_requested``/``progress`` callbacks. Order of work:

1. load and check every data file and parameter (bad input: one
   :class:`~heli_mj.identify.errors.IdentifyError` line naming the file, nothing written);
2. check that every fitted parameter is identifiable from the identification data, at
   the start point (the Jacobian, :mod:`heli_mj.identify.uncertainty`), before the search;
3. the fit (:mod:`heli_mj.identify.fit`), then the Jacobian at the optimum for the
   intervals;
4. rollouts of the fitted model on the identification and validation sets, the RMS per
   degree of freedom and the overlay;
5. the static thrust map, when steady-state points are given;
6. the files ``rig.toml``, ``report.md``, ``overlay.png`` and ``fit.json``, each through a
   temporary name (:mod:`heli_mj.records.files`): none exists under its final name before
   the fit is done. A stop during the fit ends it with the best point so far; the files
   are then written with that point and say ``interrupted`` (the intervals are left out:
   they would need more rollouts).
"""

from __future__ import annotations

import datetime as _dt
import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from heli_mj.identify import parameters as P
from heli_mj.identify.data import ExperimentData, load_experiment, load_steady
from heli_mj.identify.errors import IdentifyError
from heli_mj.identify.fit import DIFF_STEP, FitResult, FitStopped, Objective, fit
from heli_mj.identify.report import (
    DOF_NAMES,
    noise_floor_deg,
    overlay_figure,
    report_markdown,
    rig_file_text,
    rms_deg,
)
from heli_mj.identify.rollout import ModelSpec, check_buildable, simulate
from heli_mj.identify.uncertainty import jacobian, require_identifiable, uncertainty


@dataclass(frozen=True)
class IdentifyRequest:
    """Everything one identification needs (units: s, V, rad unless said)."""

    out: Path
    identification: tuple[Path, ...] = ()
    validation: tuple[Path, ...] = ()
    steady: Path | None = None
    fit: tuple[str, ...] = ()
    """``--set`` names to fit."""
    bounds: dict[str, tuple[float, float]] = field(default_factory=dict)
    fixed: dict[str, dict[str, float]] = field(default_factory=dict)
    """``plant_params``/``mismatch`` values held (``--set``)."""
    rig: str = "paper"
    plant: str = "analytic"
    dofs: tuple[str, ...] = DOF_NAMES
    """Degrees of freedom compared (those an experiment lacks are skipped)."""
    time_unit: str | None = None
    angle_unit: str | None = None
    encoder_counts: tuple[int, int, int] | None = None
    """Counts per revolution of the recording's encoders: readings move by half a count."""
    global_budget: int = 0
    """CMA-ES rollouts before the local fit (0: none)."""
    max_evaluations: int = 200
    seed: int = 0
    jobs: int = 1
    name: str = "my-lab-rig"


@dataclass
class IdentifyResult:
    files: dict[str, Path]
    interrupted: bool
    info: dict[str, Any]


def _load(req: IdentifyRequest, paths: Sequence[Path]) -> list[ExperimentData]:
    out = []
    for p in paths:
        exp = load_experiment(p, time_unit=req.time_unit, angle_unit=req.angle_unit)
        if req.encoder_counts is not None:
            exp = exp.debiased(req.encoder_counts)
        out.append(exp)
    return out


def _check_out(out: Path) -> None:
    if out.exists() and not out.is_dir():
        raise IdentifyError(f"{out}: exists and is not a folder")
    if out.is_dir() and any(out.iterdir()):
        raise IdentifyError(
            f"{out}: the output folder holds files already; give a new or empty one"
        )


def identify(
    req: IdentifyRequest,
    *,
    stop_requested: Callable[[], bool] | None = None,
    progress: Callable[[str, int, int], None] | None = None,
    worker_init: Callable[[], None] | None = None,
    prepare: Callable[[], None] | None = None,
) -> IdentifyResult:
    """The job of the module docstring; ``prepare`` (the CLI's announced compile or load of
    the compiled plant code) is called once the inputs are checked, before the first
    rollout."""
    stop = stop_requested or (lambda: False)
    if req.plant not in ("analytic", "mujoco"):
        raise IdentifyError(f"--plant {req.plant}: expected analytic or mujoco")
    unknown = [d for d in req.dofs if d not in DOF_NAMES]
    if unknown or not req.dofs:
        raise IdentifyError(
            f"--dofs {','.join(req.dofs)}: expected names of {', '.join(DOF_NAMES)}"
        )
    if not req.fit and req.steady is None:
        raise IdentifyError(
            "nothing to identify: give --fit NAMES with experiments, or --steady FILE"
        )
    if req.fit and not req.identification:
        raise IdentifyError("--fit needs at least one identification experiment")
    if req.identification and not req.fit:
        raise IdentifyError("experiments given but no parameter to fit (--fit NAMES)")
    _check_out(req.out)
    ident, valid = _load(req, req.identification), _load(req, req.validation)
    steady = load_steady(req.steady, angle_unit=req.angle_unit) if req.steady else None
    pset = (
        P.build(
            list(req.fit), dict(req.bounds), rig=req.rig, fixed=dict(req.fixed), plant=req.plant
        )
        if req.fit
        else None
    )
    dofs = tuple(DOF_NAMES.index(d) for d in req.dofs)
    sources = [e.source for e in ident]
    spec = ModelSpec(req.plant, req.rig)
    info: dict[str, Any] = {
        "name": req.name,
        "base": req.rig,
        "plant": req.plant,
        "identification": sources,
        "validation": [e.source for e in valid],
        "dofs": [DOF_NAMES[d] for d in dofs],
        "interrupted": False,
        "stage": "",
        "evaluations": 0,
        "wall_s": 0.0,
        "search": (
            f"CMA-ES ({req.global_budget} rollouts), then least squares (trf)"
            if req.global_budget
            else "least squares (trf) from the start values"
        ),
    }
    files: dict[str, Path] = {}
    result: FitResult | None = None
    executor = None
    try:
        if pset is not None:
            if prepare is not None:
                prepare()
            if req.jobs > 1:
                from heli_mj.jobs.study.executors import make_executor

                executor = make_executor(req.jobs, None, worker_init)
            obj = Objective(
                spec, pset, ident, dofs, executor=executor, stop_requested=stop, progress=progress
            )
            check_buildable(spec, pset.settings(pset.values(pset.start())), ident[0].dt)
            try:
                z0 = pset.start()
                r0 = obj(z0)
                require_identifiable(jacobian(obj, z0, r0, DIFF_STEP), pset.names, sources)
            except FitStopped:  # stopped before the fit began: nothing to keep
                info["interrupted"] = True
                return IdentifyResult({}, True, info)
            result = fit(
                spec,
                pset,
                ident,
                dofs,
                global_budget=req.global_budget,
                max_evaluations=req.max_evaluations,
                seed=req.seed,
                executor=executor,
                stop_requested=stop,
                progress=progress,
            )
            info["interrupted"] = result.interrupted
            info["stage"], info["evaluations"] = result.stage, result.evaluations + obj.evaluations
            info["wall_s"] = result.wall_s
            _fitted(info, spec, pset, ident, valid, dofs, result, sources)
    finally:
        if executor is not None:
            executor.close(abort=stop())
    if steady is not None:
        from heli_mj.identify.static_fit import fit_static

        info["static"] = fit_static(steady).to_dict()
    req.out.mkdir(parents=True, exist_ok=True)
    if result is not None:
        files["figure"] = overlay_figure(req.out / "overlay.png", info.pop("_overlay"))
        info["figure"] = files["figure"].name
    if result is not None or steady is not None:
        files["rig"] = _write(req.out / "rig.toml", _rig_text(req, info, pset, result))
    files["report"] = _write(req.out / "report.md", report_markdown(info))
    files["fit"] = _write(req.out / "fit.json", json.dumps(_jsonable(info), indent=2) + "\n")
    return IdentifyResult(files, bool(info["interrupted"]), info)


def _fitted(
    info: dict[str, Any],
    spec: ModelSpec,
    pset: P.ParameterSet,
    ident: list[ExperimentData],
    valid: list[ExperimentData],
    dofs: tuple[int, ...],
    result: FitResult,
    sources: list[str],
) -> None:
    """Intervals, RMS rows, overlay data and warnings of the fitted point into ``info``."""
    values = result.values
    names = pset.names
    warnings: list[str] = []
    if result.interrupted:
        intervals = {n: (math.nan, math.nan) for n in names}
        info.update(residual_std_deg=math.nan, condition=math.nan)
    else:
        obj = Objective(spec, pset, ident, dofs)
        r = obj(result.z)
        J = jacobian(obj, result.z, r, DIFF_STEP)
        unc = uncertainty(J, r, names, pset.widths())
        intervals = unc.interval(values)
        info.update(residual_std_deg=math.degrees(math.sqrt(unc.s2)), condition=unc.condition)
        info["evaluations"] += obj.evaluations
        if unc.problem:
            warnings.append(f"{', '.join(sources)}: {unc.problem}")
        for p in pset.parameters:
            lo, hi = intervals[p.name]
            if math.isfinite(lo) and (hi - lo) / 2 > 0.5 * abs(values[p.name]) > 0:
                warnings.append(
                    f"{p.name} is poorly determined by the data: its 95 % "
                    f"interval is +-{(hi - lo) / 2:.3g} {p.unit} about "
                    f"{values[p.name]:.4g}"
                )
            if (
                min(
                    abs(result.z[pset.names.index(p.name)]),
                    abs(1 - result.z[pset.names.index(p.name)]),
                )
                < 1e-6
            ):
                warnings.append(
                    f"{p.name} ended on a bound ({values[p.name]:.5g}); widen "
                    "--bounds if the rig may lie beyond it"
                )
    info["parameters"] = [
        {
            "name": p.name,
            "kind": p.kind,
            "start": p.start,
            "value": values[p.name],
            "interval": intervals[p.name],
            "unit": p.unit,
            "lo": p.lo,
            "hi": p.hi,
        }
        for p in pset.parameters
    ]
    info["warnings"] = warnings
    settings = pset.settings(values)
    rows, overlay, floors = [], [], []
    for set_name, exps in (("identification", ident), ("validation", valid)):
        for e in exps:
            sim = simulate(spec, settings, e)
            rows.append((set_name, Path(e.source).name, rms_deg(sim, e.angles)))
            overlay.append((set_name, e.source, e.t, e.angles, sim))
            floors.append((Path(e.source).name, noise_floor_deg(e.angles)))
    info["rms_rows"] = rows
    info["floors"] = floors
    info["_overlay"] = overlay
    info["settings"] = settings


def _rig_text(
    req: IdentifyRequest,
    info: dict[str, Any],
    pset: P.ParameterSet | None,
    result: FitResult | None,
) -> str:
    """The rig file: the base rig with the fitted values, and the static map's shape.

    The steady points give the thrust map's knees and reverse slope ratio in volts and as
    a ratio, which need no force scale: they go into ``[set]`` as the plant's per-motor
    ``thrust_knee_V``, ``thrust_knee_reverse_V`` and ``thrust_reverse_ratio``
    (:meth:`~heli_mj.identify.thrust_map.PiecewiseThrustMap.motor_settings`). Its slope is
    in the data's ``sin(eps)`` units, which only the base rig's statics would turn into
    ``K_f``: the rig keeps its ``K_f`` unless ``--fit K_f`` identifies it (a value fitted or
    fixed here wins over the static shape)."""
    today = _dt.date.today().isoformat()
    data = [Path(s).name for s in info["identification"]]
    static = info.get("static")
    if static:
        data.append(f"{Path(static['source']).name} (steady points)")
    interrupted = result is not None and result.interrupted
    desc = (
        f"identified by heli-mj identify from {', '.join(data)} on {today} ({req.plant} plant"
        + ("; INTERRUPTED: best fit so far" if interrupted else "")
        + ")"
    )
    fixed = {**req.fixed.get(P.PLANT, {}), **req.fixed.get(P.MISMATCH, {})}
    shape = dict(static["motor_settings"]) if static else {}
    values = {**shape, **fixed, **(result.values if result is not None else {})}
    intervals = {
        p["name"]: tuple(p["interval"])
        for p in info.get("parameters", [])
        if all(math.isfinite(x) for x in p["interval"])
    }
    units = {p.name: p.unit for p in pset.parameters} if pset is not None else {}
    notes = [
        f"validation RMS (deg, elevation/pitch/travel): {r[0]:.3f} / {r[1]:.3f} / "
        f"{r[2]:.3f} ({exp})"
        for s, exp, r in info.get("rms_rows", [])
        if s == "validation"
    ]
    if static:
        notes.append(
            f"thrust map shape (thrust_knee_V, thrust_knee_reverse_V, thrust_reverse_ratio) "
            f"from {static['points']} steady points: residual {static['rms_deg']:.3f} deg; "
            "K_f is the base rig's unless fitted"
        )
    return rig_file_text(
        req.name,
        desc,
        req.rig,
        values,
        intervals,
        units,
        interrupted=interrupted,
        notes=notes,
    )


def _write(path: Path, text: str) -> Path:
    from heli_mj.records.files import atomic_write

    return atomic_write(path, text)


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, float | np.floating):
        return float(obj) if math.isfinite(obj) else None
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    return obj
