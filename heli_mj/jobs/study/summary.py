"""The text of a study's ``summary.md``: rates with their intervals, the ranking of the
controllers, the requirements and the worst runs with the command that replays each.

What counts as a success, and how rates and intervals are given, is said in
:mod:`heli_mj.jobs.study.report`.
"""

from __future__ import annotations

import json
import math
import os
import shlex
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from heli_mj.jobs.study.columns import NUMERIC_METRICS
from heli_mj.jobs.study.stats import ci_text, percent
from heli_mj.jobs.study.store import PARQUET_NAME, rho_column
from heli_mj.jobs.study.study import ReportOptions
from heli_mj.records.files import atomic_write
from heli_mj.records.metrics import success


def is_success(row: Mapping[str, Any], threshold_deg: float) -> bool:
    """A stored row is a success (see :mod:`heli_mj.jobs.study.report`)."""
    return row.get("status") != "error" and success(dict(row), threshold_deg)


def groups(rows: Sequence[Mapping[str, Any]], info: Mapping[str, Any]) -> list[tuple[str, ...]]:
    """Every (design, gains, case) that ``rows`` hold, in the study's order."""
    keys = [(d, g, c) for c in info["cases"] for g in info["gains"] for d in info["designs"]]
    present = {(r["design"], r["gains"], r["case"]) for r in rows}
    return [k for k in keys if k in present]


def fmt_rho(v: Any) -> str:
    """A robustness value: 3 significant digits, +-inf spelt out, n/a for none."""
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "n/a"
    if isinstance(v, float) and math.isinf(v):
        return "+inf" if v > 0 else "-inf"
    return fmt(float(v))


def fmt(v: Any, digits: int = 3) -> str:
    """A number with ``digits`` significant digits, ``-`` for none or a non-finite one."""
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    if isinstance(v, float):
        return f"{v:.{digits}g}"
    return str(v)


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
        f"{fmt(info['duration'])} s; study seed {info['seed']} (each run's noise seed, the "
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
        f"Success: both RMS over the last 10 s below {fmt(thr)} deg and no divergence. "
        "Rates are over the runs that ran (ok or diverged); errors are listed below. "
        f"The interval is the two-sided 95 % {_METHOD_NAMES[method]} interval of the rate "
        "(the runs taken as independent trials).",
        "",
        "| design | gains | case | runs | successes | rate | 95 % CI |",
        "|---|---|---|---:|---:|---:|---:|",
    ]
    rates = []
    by_design: dict[str, list[bool]] = {}
    for d, g, c in groups(rows, info):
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
                L.append(f"| {k} | {vals.size} | {fmt(q[0])} | {fmt(q[1])} | {fmt(q[2])} |")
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
            f"| {i} | {d} | {100 * k / n:.1f} % ({k}/{n}) | {ci_text(k, n, method)} | {fmt(med)} |"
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
    for d, g, c in groups(rows, info):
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
                f"{fmt_rho(float(vals.min()))} | {fmt_rho(float(np.median(vals)))} | "
                f"{int(np.count_nonzero(succ & (vals < 0)))} | "
                f"{int(np.count_nonzero(~succ & (vals >= 0)))} |"
            )
    return L


def _describe(v: Mapping[str, Any]) -> str:
    rel = " (x base value)" if v.get("relative") else ""
    if v["kind"] == "grid":
        vals = v["values"]
        shown = (
            ", ".join(fmt(x, 4) for x in vals)
            if len(vals) <= 8
            else (f"{len(vals)} values from {fmt(min(vals), 4)} to {fmt(max(vals), 4)}")
        )
        return f"grid [{shown}]{rel}"
    if v["dist"] == "normal":
        return f"normal(mean {fmt(v['mean'], 4)}, std {fmt(v['std'], 4)}){rel}"
    return f"{v['dist']}({fmt(v['low'], 4)}, {fmt(v['high'], 4)}){rel}"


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
        values = ", ".join(f"{n} = {fmt(r.get(n), 5)}" for n in names)
        state = (
            "DIVERGED"
            if r["diverged"]
            else (
                f"RMS elev {fmt(r['rms_elev_last10_deg'])} deg, pitch "
                f"{fmt(r['rms_pitch_last10_deg'])} deg"
            )
        )
        rho = [
            f"rho {q['name']} {fmt_rho(r.get(rho_column(q['name'])))}"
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
