"""What a person reads after a study: ``summary.md``, robustness maps and distribution plots.

Everything here is rebuilt from the stored rows (``DIR/study.sqlite``), never
from a rerun, so ``heli-mj study --report DIR`` can redraw a report at any time.

- Success of a run: both RMS over the last 10 s below ``success_deg`` (1 deg by
  default, ``[report] success_deg``) and no divergence
  (:func:`heli_mj.records.metrics.success`). Rates count runs that ran (ok or diverged);
  runs with status ``error`` are listed apart. Every rate comes with the number of runs
  behind it and its 95 % confidence interval (Wilson, or Clopper-Pearson with
  ``[report] interval``; :mod:`heli_mj.jobs.study.stats`).
- Requirements: the robustness of each requirement per run (``rho.<name>``), beside
  the success flags: how many runs satisfy it (rho >= 0), its quantiles, and how often
  it and the success flag disagree.
- Worst runs: diverged runs first, then by the larger of the two RMS values;
  ties by study order. Each comes with ``DIR/replay/<run_id>.json`` and the
  command that replays it with full logging (MCAP) and, on MuJoCo, video.
- Robustness maps (``map_<x>__<y>.png``): success rate (or the median of
  ``[report] metric``) over two varied quantities, one panel per design (and a
  row per gain source x case when there are several). A grid variable gets
  one cell per value; a random one 3-12 bins over its range (log bins for a
  log-uniform). One varied quantity gives a curve (``map_<x>.png``). Each cell says
  how many runs are behind it (in the panel title when every cell has the same number)
  and, where it fits, its interval; ``map_<x>__<y>.csv`` lists every cell with its
  runs, successes, rate and interval.
- ``distributions.png``: ECDFs of the two RMS metrics and the fault-estimate
  RMS per design.
"""

from __future__ import annotations

import itertools
import json
import math
import os
import re
import shlex
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from heli_mj.jobs.study.spec import NUMERIC_METRICS, ReportOptions, StudyError
from heli_mj.jobs.study.stats import ci_text, interval, percent
from heli_mj.jobs.study.store import PARQUET_NAME, Store, export_parquet, rho_column
from heli_mj.records.files import atomic_file, atomic_write
from heli_mj.records.metrics import success

UNITS = {
    "params.J_eps": "kg m^2",
    "params.J_p": "kg m^2",
    "params.K_f": "N/V",
    "params.m_h": "kg",
    "params.L_a": "m",
    "params.L_h": "m",
    "params.g": "m/s^2",
    "params.u_max": "V",
    "params.elev_limit_deg": "deg",
    "params.pitch_limit_deg": "deg",
    "mismatch.motor_lag_s": "s",
    "mismatch.elev_friction": "N m",
    "mismatch.pitch_friction": "N m",
    "mismatch.elev_damping": "N m s/rad",
    "mismatch.pitch_damping": "N m s/rad",
    "mismatch.rotor_torque_ratio": "N m/N",
    "mismatch.counterweight_offset": "m",
    "mismatch.travel_damping": "N m s/rad",
    "mismatch.stop_timeconst": "s",
    "mismatch.stop_dampratio": "1",
    "noise_std": "rad",
    "filter_hz": "Hz",
    "fault.onset_shift": "s",
    "x0.elevation_deg": "deg",
    "x0.pitch_deg": "deg",
    "x0.elevation_rate_deg_s": "deg/s",
    "x0.pitch_rate_deg_s": "deg/s",
}
MAX_AUTO_VARIABLES = 4  # automatic maps: every pair among the first four varied quantities
DIST_METRICS = (
    ("rms_elev_last10_deg", "RMS elevation, last 10 s (deg)"),
    ("rms_pitch_last10_deg", "RMS pitch, last 10 s (deg)"),
    ("fe_rms_V", "fault-estimate RMS (V)"),
)


def rebuild_report(out: str | Path) -> dict[str, Any]:
    """Rebuild summary.md, the maps, the plots and results.parquet of ``out`` (no runs)."""
    return write_report(out)


def write_report(out: str | Path) -> dict[str, Any]:
    """Write the report of the study stored in ``out``; returns the paths written.

    Raises:
        StudyError: ``out`` holds no study results.
    """
    out = Path(out)
    with Store.open_existing(out) as store:
        meta = store.meta()
        rows = store.rows()
        if meta.get("kind", "study") != "study":
            raise StudyError(
                f"{out}: holds the runs of a search (falsify, boundary or "
                "sensitivity), not a study; its report is the .md file beside "
                "them"
            )
        store.check_rows(rows, meta["info"])
    info = meta["info"]
    opts = ReportOptions.from_dict(info.get("report", {}))
    paths: dict[str, Any] = {"parquet": export_parquet(rows, out / PARQUET_NAME)}
    import matplotlib

    matplotlib.use("Agg")
    maps = []
    for x, y in _map_pairs(info, opts):
        maps.append(robustness_map(rows, info, x, y, opts, out))
    names = [v["name"] for v in info["variables"]]
    if len(names) == 1:
        maps.append(robustness_map(rows, info, names[0], None, opts, out))
    paths["maps"] = maps
    paths["distributions"] = distribution_plot(rows, info, opts, out / "distributions.png")
    text, rates = summary_markdown(rows, info, opts, out, maps, paths["distributions"])
    paths["summary"] = out / "summary.md"
    atomic_write(paths["summary"], text)
    paths["rates"] = rates
    return paths


def _map_pairs(info: Mapping[str, Any], opts: ReportOptions) -> list[tuple[str, str]]:
    if opts.maps:
        return list(opts.maps)
    names = [v["name"] for v in info["variables"]][:MAX_AUTO_VARIABLES]
    return list(itertools.combinations(names, 2))


def is_success(row: Mapping[str, Any], threshold_deg: float) -> bool:
    """A stored row is a success (see the module docstring)."""
    return row.get("status") != "error" and success(row, threshold_deg)


def _groups(rows: Sequence[Mapping[str, Any]], info: Mapping[str, Any]) -> list[tuple[str, ...]]:
    keys = [(d, g, c) for c in info["cases"] for g in info["gains"] for d in info["designs"]]
    present = {(r["design"], r["gains"], r["case"]) for r in rows}
    return [k for k in keys if k in present]


def _panel_keys(info: Mapping[str, Any]) -> tuple[list[tuple[str, str]], list[str]]:
    return [(g, c) for c in info["cases"] for g in info["gains"]], list(info["designs"])


def _fmt_rho(v: Any) -> str:
    """A robustness value: 3 significant digits, +-inf spelt out, n/a for none."""
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "n/a"
    if isinstance(v, float) and math.isinf(v):
        return "+inf" if v > 0 else "-inf"
    return _fmt(float(v))


def _fmt(v: Any, digits: int = 3) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    if isinstance(v, float):
        return f"{v:.{digits}g}"
    return str(v)


def _axis_label(var: Mapping[str, Any]) -> str:
    name = var["name"]
    if var.get("relative"):
        return f"{name} (x base value)"
    unit = UNITS.get(name)
    return f"{name} ({unit})" if unit else name


# -- summary.md ------------------------------------------------------------------


def summary_markdown(
    rows: Sequence[Mapping[str, Any]],
    info: Mapping[str, Any],
    opts: ReportOptions,
    out: Path,
    maps: Sequence[Path],
    distributions: Path | None,
) -> tuple[str, list[str]]:
    """The text of summary.md and one line per design for the console."""
    thr = opts.success_deg
    counts = {s: sum(1 for r in rows if r["status"] == s) for s in ("ok", "diverged", "error")}
    total = info.get("n_runs", len(rows))
    L = [f"# Study {info['name']}", ""]
    if info.get("description"):
        L += [info["description"], ""]
    L += [
        f"- plant: {info['plant']}; designs: {', '.join(info['designs'])}; gains: "
        f"{', '.join(info['gains'])}; cases: {', '.join(info['cases'])}; duration "
        f"{_fmt(info['duration'])} s; study seed {info['seed']} (each run's noise seed, the "
        "`seed` column, is derived from it and the run's draw: docs/studies.md)",
        f"- runs stored: {len(rows)} of {total} (ok {counts['ok']}, diverged "
        f"{counts['diverged']}, error {counts['error']})"
        + ("" if len(rows) >= total else " -- INCOMPLETE: rerun the study command to finish"),
        f"- samples: {info['samples']} draw(s) per grid point; study file: `study.toml`; "
        f"all rows: `{PARQUET_NAME}` and `study.sqlite`",
    ]
    if info["variables"]:
        L += ["- varied:"]
        for v in info["variables"]:
            L.append(f"  - `{v['name']}`: {_describe(v)}")
    method = opts.interval
    L += [
        "",
        "## Success rate",
        "",
        f"Success: both RMS over the last 10 s below {_fmt(thr)} deg and no divergence. "
        "Rates are over the runs that ran (ok or diverged); errors are listed below. "
        f"The interval is the two-sided 95 % {_METHOD_NAMES[method]} interval of the rate "
        "(the runs taken as independent trials).",
        "",
        "| design | gains | case | runs | successes | rate | 95 % CI |",
        "|---|---|---|---:|---:|---:|---:|",
    ]
    rates = []
    by_design: dict[str, list[bool]] = {}
    for d, g, c in _groups(rows, info):
        ran = [
            r
            for r in rows
            if (r["design"], r["gains"], r["case"]) == (d, g, c) and r["status"] != "error"
        ]
        ok = [is_success(r, thr) for r in ran]
        by_design.setdefault(d, []).extend(ok)
        rate = f"{percent(sum(ok) / len(ok))} %" if ok else "-"
        L.append(
            f"| {d} | {g} | {c} | {len(ran)} | {sum(ok)} | {rate} | "
            f"{ci_text(sum(ok), len(ok), method)} |"
        )
    for d, ok in by_design.items():
        rates.append(
            f"{d}: {percent(sum(ok) / len(ok))} % success ({sum(ok)}/{len(ok)}; "
            f"95 % CI {ci_text(sum(ok), len(ok), method)})"
            if ok
            else f"{d}: no completed runs"
        )
    L += _ranking(rows, info, thr, method)
    L += _requirements_section(rows, info, opts)
    L += [
        "",
        "## Metrics (5 / 50 / 95 % quantiles)",
        "",
        "Over the runs that ran; `n` counts the runs with a value (a diverged run has no RMS).",
        "",
    ]
    for d in info["designs"]:
        ran = [r for r in rows if r["design"] == d and r["status"] != "error"]
        if not ran:
            continue
        L += [
            f"**{d}** ({len(ran)} runs)",
            "",
            "| metric | n | 5 % | 50 % | 95 % |",
            "|---|---:|---:|---:|---:|",
        ]
        for k in NUMERIC_METRICS:
            vals = np.array([r[k] for r in ran if r.get(k) is not None], dtype=float)
            if vals.size:
                q = np.quantile(vals, [0.05, 0.5, 0.95])
                L.append(f"| {k} | {vals.size} | {_fmt(q[0])} | {_fmt(q[1])} | {_fmt(q[2])} |")
            else:
                L.append(f"| {k} | 0 | - | - | - |")
        L.append("")
    if maps:
        what = "success rate" if opts.metric == "success" else f"median {opts.metric}"
        L += ["## Robustness maps", "", f"Colour: {what}; one panel per design.", ""]
        for p in maps:
            L += [f"![{p.stem}]({p.name})", ""]
    if distributions is not None:
        L += ["## Distributions", "", f"![distributions]({distributions.name})", ""]
    L += _worst_section(rows, info, opts, out)
    errors = [r for r in rows if r["status"] == "error"]
    if errors:
        L += ["## Errors", "", f"{len(errors)} run(s) raised; by message:", ""]
        msgs: dict[str, list[str]] = {}
        for r in errors:
            msgs.setdefault(r["error"] or "?", []).append(r["run_id"])
        for msg, ids in sorted(msgs.items(), key=lambda kv: -len(kv[1])):
            L.append(f"- {len(ids)} x `{msg}` (e.g. `{ids[0]}`)")
        L.append("")
    return "\n".join(L) + "\n", rates


def _ranking(
    rows: Sequence[Mapping[str, Any]], info: Mapping[str, Any], thr: float, method: str
) -> list[str]:
    """The controllers ranked: success rate first, then the median worse-axis RMS."""
    entries = []
    for d in info["designs"]:
        ran = [r for r in rows if r["design"] == d and r["status"] != "error"]
        if not ran:
            continue
        ok = [is_success(r, thr) for r in ran]
        worst = [
            max(r["rms_elev_last10_deg"], r["rms_pitch_last10_deg"])
            for r in ran
            if r.get("rms_elev_last10_deg") is not None
            and r.get("rms_pitch_last10_deg") is not None
        ]
        med = float(np.median(worst)) if worst else math.inf
        entries.append((-sum(ok) / len(ok), med, d, sum(ok), len(ok)))
    if len(entries) < 2:
        return []
    out = [
        "",
        "## Ranking",
        "",
        "By success rate, then by the median of the larger of the two RMS angles over the "
        "last 10 s (lower is better).",
        "",
        "| rank | controller | success | 95 % CI | median worse-axis RMS (deg) |",
        "|---:|---|---:|---:|---:|",
    ]
    for i, (_neg, med, d, k, n) in enumerate(sorted(entries), start=1):
        out.append(
            f"| {i} | {d} | {100 * k / n:.1f} % ({k}/{n}) | {ci_text(k, n, method)} | {_fmt(med)} |"
        )
    return out


_METHOD_NAMES = {"wilson": "Wilson score", "clopper-pearson": "Clopper-Pearson (exact)"}


def satisfied(rho: Any) -> bool | None:
    """A robustness value as a verdict: True (>= 0), False (< 0), None (no value)."""
    if rho is None or (isinstance(rho, float) and math.isnan(rho)):
        return None
    return float(rho) >= 0.0


def _requirements_section(
    rows: Sequence[Mapping[str, Any]], info: Mapping[str, Any], opts: ReportOptions
) -> list[str]:
    reqs = info.get("requirements") or []
    if not reqs:
        return []
    thr = opts.success_deg
    L = [
        "",
        "## Requirements",
        "",
        "Robustness rho of each requirement on every run (column `rho.<name>`): the signed "
        "margin by which the run satisfies it (rho >= 0) or violates it (rho < 0), in the "
        "units of the compared signals; n/a where the run lacks a signal the formula reads "
        "(no fault estimate) or the run failed. `success, rho < 0` counts successful runs "
        "that violate the requirement, `failed, rho >= 0` failed runs that satisfy it.",
        "",
        "| requirement | formula |",
        "|---|---|",
    ]
    for q in reqs:
        L.append(f"| `{q['name']}` | `{q['text']}` |")
    L += [
        "",
        "| design | gains | case | requirement | runs | satisfied | rate | 95 % CI | "
        "min rho | median rho | success, rho < 0 | failed, rho >= 0 |",
        "|---|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for d, g, c in _groups(rows, info):
        ran = [
            r
            for r in rows
            if (r["design"], r["gains"], r["case"]) == (d, g, c) and r["status"] != "error"
        ]
        for q in reqs:
            col = rho_column(q["name"])
            have = [r for r in ran if satisfied(r.get(col)) is not None]
            if not have:
                L.append(f"| {d} | {g} | {c} | `{q['name']}` | 0 | - | n/a | - | - | - | - | - |")
                continue
            vals = np.array([float(r[col]) for r in have])
            k = int(np.count_nonzero(vals >= 0))
            succ = np.array([is_success(r, thr) for r in have])
            L.append(
                f"| {d} | {g} | {c} | `{q['name']}` | {len(have)} | {k} | "
                f"{percent(k / len(have))} % | {ci_text(k, len(have), opts.interval)} | "
                f"{_fmt_rho(float(vals.min()))} | {_fmt_rho(float(np.median(vals)))} | "
                f"{int(np.count_nonzero(succ & (vals < 0)))} | "
                f"{int(np.count_nonzero(~succ & (vals >= 0)))} |"
            )
    return L


def _describe(v: Mapping[str, Any]) -> str:
    rel = " (x base value)" if v.get("relative") else ""
    if v["kind"] == "grid":
        vals = v["values"]
        shown = (
            ", ".join(_fmt(x, 4) for x in vals)
            if len(vals) <= 8
            else (f"{len(vals)} values from {_fmt(min(vals), 4)} to {_fmt(max(vals), 4)}")
        )
        return f"grid [{shown}]{rel}"
    if v["dist"] == "normal":
        return f"normal(mean {_fmt(v['mean'], 4)}, std {_fmt(v['std'], 4)}){rel}"
    return f"{v['dist']}({_fmt(v['low'], 4)}, {_fmt(v['high'], 4)}){rel}"


def worst_score(row: Mapping[str, Any]) -> float:
    """inf for a diverged run, else the larger RMS over the last 10 s (None counts as inf)."""
    if row.get("diverged"):
        return math.inf
    vals = [row.get("rms_elev_last10_deg"), row.get("rms_pitch_last10_deg")]
    return max(math.inf if v is None else float(v) for v in vals)


def _worst_section(
    rows: Sequence[Mapping[str, Any]], info: Mapping[str, Any], opts: ReportOptions, out: Path
) -> list[str]:
    ran = [r for r in rows if r["status"] != "error"]
    worst = []
    for d in info["designs"]:
        mine = [r for r in ran if r["design"] == d]
        worst += sorted(mine, key=lambda r: (-worst_score(r), r["ordinal"]))[: opts.worst]
    if not worst:
        return []
    names = [v["name"] for v in info["variables"]]
    L = [
        "## Worst runs",
        "",
        f"The {opts.worst} worst runs of each design: diverged runs first, then by the larger "
        "of the two RMS values over the last 10 s. Each replays exactly with full logging "
        "(MCAP, plots and, on MuJoCo, video) from its stored configuration:",
        "",
    ]
    replay_dir = out / "replay"
    replay_dir.mkdir(exist_ok=True)
    for r in worst:
        cfg = json.loads(r["config"])
        cfg_path = replay_dir / f"{r['run_id']}.json"
        atomic_write(cfg_path, json.dumps(cfg, indent=2) + "\n")
        values = ", ".join(f"{n} = {_fmt(r.get(n), 5)}" for n in names)
        state = (
            "DIVERGED"
            if r["diverged"]
            else (
                f"RMS elev {_fmt(r['rms_elev_last10_deg'])} deg, pitch "
                f"{_fmt(r['rms_pitch_last10_deg'])} deg"
            )
        )
        rho = [
            f"rho {q['name']} {_fmt_rho(r.get(rho_column(q['name'])))}"
            for q in info.get("requirements") or []
        ]
        if rho:
            state += "; " + ", ".join(rho)
        L += [
            f"### `{r['run_id']}`: {r['design']}, {r['gains']} gains, {r['case']}",
            "",
            f"{state}; {values or 'no varied quantities'}; noise seed {r['seed']}",
            "",
        ]
        L += ["```sh", replay_command(r["run_id"], cfg_path), "```", ""]
    return L


def _display_path(p: Path) -> str:
    try:
        rel = os.path.relpath(p)
    except ValueError:  # pragma: no cover - another drive
        return str(p)
    return str(Path(p).resolve()) if rel.startswith("..") else rel


def replay_command(run_id: str, cfg_path: Path) -> str:
    """The ``heli-mj run`` command that replays one stored run with full logging and video."""
    return f"heli-mj run --config {shlex.quote(_display_path(cfg_path))} --out runs/replay-{run_id}"


# -- maps ----------------------------------------------------------------------------


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]", "_", name)


def _axis(
    var: Mapping[str, Any], rows: Sequence[Mapping[str, Any]], n_points: int
) -> tuple[np.ndarray, np.ndarray | None, bool]:
    """(edges, grid centres or None, log) of one map axis."""
    name, log = var["name"], bool(var.get("log"))
    if var["kind"] == "grid":
        c = np.array(sorted(var["values"]), dtype=float)
        if c.size == 1:
            edges = (
                np.array([c[0] * 0.9, c[0] * 1.1]) if log else np.array([c[0] - 0.5, c[0] + 0.5])
            )
            return edges, c, log
        t = np.log(c) if log else c
        mid = (t[1:] + t[:-1]) / 2
        e = np.concatenate([[t[0] - (mid[0] - t[0])], mid, [t[-1] + (t[-1] - mid[-1])]])
        return (np.exp(e) if log else e), c, log
    vals = np.array([r[name] for r in rows if r.get(name) is not None], dtype=float)
    lo, hi = (
        (var["low"], var["high"])
        if var["dist"] != "normal"
        else (float(vals.min()) if vals.size else 0.0, float(vals.max()) if vals.size else 1.0)
    )
    if hi <= lo:
        hi = lo + 1.0
    nb = int(np.clip(round(math.sqrt(max(n_points, 1) / 4.0)), 3, 12))
    edges = np.geomspace(lo, hi, nb + 1) if log else np.linspace(lo, hi, nb + 1)
    return edges, None, log


def _bin(values: np.ndarray, edges: np.ndarray, centres: np.ndarray | None) -> np.ndarray:
    if centres is not None:
        index = {float(c): i for i, c in enumerate(centres)}
        return np.array([index.get(float(v), -1) for v in values])
    i = np.searchsorted(edges, values, side="right") - 1
    i[values == edges[-1]] = edges.size - 2
    i[(i < 0) | (i >= edges.size - 1)] = -1
    return i


def _cell(
    rows: Sequence[Mapping[str, Any]], opts: ReportOptions
) -> tuple[float, int, int, float, float]:
    """``(value, runs, successes, ci_lo, ci_hi)`` of one map cell: the success rate and
    its interval, or the median of the metric (successes and interval then NaN/-1)."""
    ran = [r for r in rows if r["status"] != "error"]
    if not ran:
        return math.nan, 0, 0, math.nan, math.nan
    if opts.metric == "success":
        k = sum(is_success(r, opts.success_deg) for r in ran)
        lo, hi = interval(k, len(ran), opts.interval)
        return k / len(ran), len(ran), k, lo, hi
    vals = [float(r[opts.metric]) for r in ran if r.get(opts.metric) is not None]
    return (float(np.median(vals)) if vals else math.nan), len(vals), -1, math.nan, math.nan


def _map_label(opts: ReportOptions) -> str:
    if opts.metric == "success":
        return f"success rate (RMS < {_fmt(opts.success_deg)} deg)"
    if opts.metric.startswith("rho."):
        return f"median robustness of {opts.metric.removeprefix('rho.')}"
    return f"median {opts.metric}"


def _norm(opts: ReportOptions, finite: np.ndarray) -> tuple[Any, str]:
    from matplotlib.colors import LogNorm, Normalize, TwoSlopeNorm

    if opts.metric == "success":
        return Normalize(0.0, 1.0), "RdYlGn"
    if opts.metric.startswith("rho."):  # robustness: red below 0, green above
        finite = finite[np.isfinite(finite)]
        lo = min(float(finite.min()), -1e-9) if finite.size else -1.0
        hi = max(float(finite.max()), 1e-9) if finite.size else 1.0
        return TwoSlopeNorm(0.0, lo, hi), "RdYlGn"
    if finite.size and finite.min() > 0 and finite.max() > 10 * finite.min():
        return LogNorm(finite.min(), finite.max()), "viridis_r"
    lo, hi = (finite.min(), finite.max()) if finite.size else (0.0, 1.0)
    return Normalize(lo, hi if hi > lo else lo + 1.0), "viridis_r"


Overlay = Any  # Callable[[Axes, design, gains, case], None]


def robustness_map(
    rows: Sequence[Mapping[str, Any]],
    info: Mapping[str, Any],
    x: str,
    y: str | None,
    opts: ReportOptions,
    out: Path,
    *,
    overlay: Overlay | None = None,
    path: Path | None = None,
    title: str | None = None,
) -> Path:
    """Success rate (or a metric) over ``x`` and ``y``, one panel per design; the PNG path.

    Every cell's runs, successes, rate and interval also go to a CSV beside the PNG.
    ``overlay(ax, design, gains, case)`` draws on each panel after the map (a failure
    boundary); ``path`` and ``title`` replace the default file name and title.
    """
    import matplotlib.pyplot as plt
    from matplotlib.ticker import NullFormatter

    var = {v["name"]: v for v in info["variables"]}
    panel_rows, designs = _panel_keys(info)
    n_points = max(1, len({r["sample"] for r in rows}))
    success_map = opts.metric == "success"
    label = _map_label(opts)
    nr, nc = len(panel_rows), len(designs)
    csv = [
        "design,gains,case,"
        + (f"{x}_lo,{x}_hi" if y is not None else x)
        + (f",{y}_lo,{y}_hi" if y is not None else "")
        + ",runs,successes,value,ci_lo,ci_hi"
    ]

    def csv_row(d: str, g: str, c: str, where: Sequence[float], cell: tuple) -> None:
        value, n, k, lo, hi = cell
        nums = [*where, value, lo, hi]
        text = [repr(float(v)) if math.isfinite(v) else "" for v in nums]
        csv.append(
            ",".join(
                [
                    d,
                    g,
                    c,
                    *text[: len(where)],
                    str(n),
                    str(k) if k >= 0 else "",
                    *text[len(where) :],
                ]
            )
        )

    if y is None:
        fig, axes = plt.subplots(nr, 1, figsize=(6.4, 3.6 * nr + 0.6), squeeze=False)
        edges, centres, log = _axis(var[x], rows, n_points)
        xs = (
            centres
            if centres is not None
            else (np.sqrt(edges[1:] * edges[:-1]) if log else (edges[1:] + edges[:-1]) / 2)
        )
        for i, (g, c) in enumerate(panel_rows):
            ax = axes[i, 0]
            for d in designs:
                sel = [r for r in rows if (r["design"], r["gains"], r["case"]) == (d, g, c)]
                bins = _bin(np.array([r[x] for r in sel], dtype=float), edges, centres)
                cells = [
                    _cell([r for r, b in zip(sel, bins, strict=True) if b == k], opts)
                    for k in range(xs.size)
                ]
                for k, cell in enumerate(cells):
                    if cell[1]:
                        csv_row(d, g, c, [xs[k]], cell)
                ys = np.array([cl[0] for cl in cells])
                if success_map:
                    lo = np.array([cl[3] for cl in cells])
                    hi = np.array([cl[4] for cl in cells])
                    err = [
                        np.maximum(np.nan_to_num(ys - lo), 0.0),
                        np.maximum(np.nan_to_num(hi - ys), 0.0),
                    ]
                    ax.errorbar(xs, ys, yerr=err, fmt="o-", capsize=3, label=f"{d} (95 % CI)")
                else:
                    ax.plot(xs, ys, "o-", label=d)
                if overlay is not None:
                    overlay(ax, d, g, c)
            if log:
                ax.set_xscale("log")
                ax.xaxis.set_minor_formatter(NullFormatter())
            if success_map:
                ax.set_ylim(-0.05, 1.05)
            ax.set_xlabel(_axis_label(var[x]))
            ax.set_ylabel(label)
            ax.set_title(f"{g} gains, {c}" if nr > 1 else "")
            ax.grid(True, alpha=0.3)
            ax.legend()
        fig.suptitle(title or f"{info['name']}: {label} vs {x}")
        path = path or out / f"map_{_safe(x)}.png"
    else:
        ex, cx, logx = _axis(var[x], rows, n_points)
        ey, cy, logy = _axis(var[y], rows, n_points)
        Z = np.full((nr, nc, ey.size - 1, ex.size - 1), np.nan)
        N = np.zeros(Z.shape, dtype=int)  # runs per cell
        LO = np.full(Z.shape, np.nan)
        HI = np.full(Z.shape, np.nan)
        for i, (g, c) in enumerate(panel_rows):
            for j, d in enumerate(designs):
                sel = [r for r in rows if (r["design"], r["gains"], r["case"]) == (d, g, c)]
                if not sel:
                    continue
                bx = _bin(np.array([r[x] for r in sel], dtype=float), ex, cx)
                by = _bin(np.array([r[y] for r in sel], dtype=float), ey, cy)
                cells: dict[tuple[int, int], list[Mapping[str, Any]]] = {}
                for r, a, b in zip(sel, bx, by, strict=True):
                    if a >= 0 and b >= 0:
                        cells.setdefault((b, a), []).append(r)
                for (b, a), rs in sorted(cells.items()):
                    cell = _cell(rs, opts)
                    Z[i, j, b, a], N[i, j, b, a] = cell[0], cell[1]
                    LO[i, j, b, a], HI[i, j, b, a] = cell[3], cell[4]
                    csv_row(d, g, c, [ex[a], ex[a + 1], ey[b], ey[b + 1]], cell)
        norm, cmap = _norm(opts, Z[np.isfinite(Z)])
        fig, axes = plt.subplots(
            nr,
            nc,
            figsize=(4.0 * nc + 1.4, 3.6 * nr + 0.8),
            squeeze=False,
            sharex=True,
            sharey=True,
            layout="constrained",
        )
        n_cells = (ex.size - 1) * (ey.size - 1)
        annotate = n_cells <= 120 and overlay is None  # an overlay brings its own marks
        show_ci = success_map and n_cells <= 48
        mesh = None
        for i, (g, c) in enumerate(panel_rows):
            for j, d in enumerate(designs):
                ax = axes[i, j]
                ax.set_facecolor("0.85")
                mesh = ax.pcolormesh(
                    ex, ey, np.ma.masked_invalid(Z[i, j]), cmap=cmap, norm=norm, shading="flat"
                )
                if logx:
                    ax.set_xscale("log")
                    ax.xaxis.set_minor_formatter(NullFormatter())
                if logy:
                    ax.set_yscale("log")
                    ax.yaxis.set_minor_formatter(NullFormatter())
                counts = {int(v) for v in N[i, j][N[i, j] > 0]}
                uniform = len(counts) == 1
                if annotate:
                    for b in range(ey.size - 1):
                        for a in range(ex.size - 1):
                            v = Z[i, j, b, a]
                            if not math.isfinite(v):
                                continue
                            xm = math.sqrt(ex[a] * ex[a + 1]) if logx else (ex[a] + ex[a + 1]) / 2
                            ym = math.sqrt(ey[b] * ey[b + 1]) if logy else (ey[b] + ey[b + 1]) / 2
                            text = f"{100 * v:.0f}" if success_map else _fmt(v, 2)
                            if show_ci and N[i, j, b, a] > 1:
                                text += f"\n[{100 * LO[i, j, b, a]:.0f}-{100 * HI[i, j, b, a]:.0f}]"
                            if not uniform:
                                text += f"\nn={int(N[i, j, b, a])}"
                            ax.text(
                                xm,
                                ym,
                                text,
                                ha="center",
                                va="center",
                                fontsize=6 if n_cells > 48 else 7,
                                color="black",
                            )
                if cx is not None and cx.size <= 12:
                    ax.set_xticks(cx, [_fmt(t, 3) for t in cx])
                    ax.minorticks_off()
                if cy is not None and cy.size <= 12:
                    ax.set_yticks(cy, [_fmt(t, 3) for t in cy])
                    ax.minorticks_off()
                name = d if nr == 1 else f"{d} ({g} gains, {c})"
                if uniform:
                    n1 = counts.pop()
                    name += f", {n1} run{'s' if n1 != 1 else ''} per cell"
                ax.set_title(name, fontsize=10)
                if overlay is not None:
                    overlay(ax, d, g, c)
                    ax.set_xlim(ex[0], ex[-1])
                    ax.set_ylim(ey[0], ey[-1])
                if i == nr - 1:
                    ax.set_xlabel(_axis_label(var[x]))
                if j == 0:
                    ax.set_ylabel(_axis_label(var[y]))
        cbar = fig.colorbar(mesh, ax=axes, shrink=0.9)
        cbar.set_label(label + (" (cell text in %)" if success_map and annotate else ""))
        fig.suptitle(title or f"{info['name']}: {label}")
        path = path or out / f"map_{_safe(x)}__{_safe(y)}.png"
    save_figure(fig, path)
    atomic_write(path.with_suffix(".csv"), "\n".join(csv) + "\n")
    return path


def save_figure(fig: Any, path: Path, dpi: int = 110) -> Path:
    """Save a matplotlib figure as PNG through a temporary name, then close it."""
    import matplotlib.pyplot as plt

    try:
        with atomic_file(path, "wb") as f:
            fig.savefig(f, format="png", dpi=dpi)
    finally:
        plt.close(fig)
    return path


# -- distributions ---------------------------------------------------------------


def distribution_plot(
    rows: Sequence[Mapping[str, Any]], info: Mapping[str, Any], opts: ReportOptions, path: Path
) -> Path | None:
    """ECDFs of the RMS metrics and the fault-estimate RMS, one line per design (x gains x case)."""
    import matplotlib.pyplot as plt

    ran = [r for r in rows if r["status"] != "error"]
    if not ran:
        return None
    groups = _groups(ran, info)
    several = len(info["gains"]) > 1 or len(info["cases"]) > 1
    fig, axes = plt.subplots(
        1, len(DIST_METRICS), figsize=(5.0 * len(DIST_METRICS), 4.0), layout="constrained"
    )
    for ax, (key, title) in zip(axes, DIST_METRICS, strict=True):
        for d, g, c in groups:
            sel = [r for r in ran if (r["design"], r["gains"], r["case"]) == (d, g, c)]
            vals = np.sort(np.array([r[key] for r in sel if r.get(key) is not None], float))
            if not vals.size:
                continue
            vals = np.maximum(vals, 1e-6)
            frac = np.arange(1, vals.size + 1) / len(sel)  # missing values: the curve ends < 1
            ax.step(vals, frac, where="post", label=f"{d}, {g}, {c}" if several else d)
        if key != "fe_rms_V":
            ax.axvline(opts.success_deg, color="k", ls="--", lw=0.8, label="success threshold")
        ax.set_xscale("log")
        ax.set_ylim(0, 1.02)
        ax.set_xlabel(title)
        ax.set_ylabel("fraction of runs <= x")
        ax.grid(True, which="both", alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8, loc="best")
    fig.suptitle(
        f"{info['name']}: distributions over {len(ran)} runs "
        "(diverged runs have no value: curves end below 1)"
    )
    return save_figure(fig, path)
