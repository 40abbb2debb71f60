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
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from heli_mj.jobs.study.errors import StudyError
from heli_mj.jobs.study.figures import distribution_plot, robustness_map
from heli_mj.jobs.study.store import PARQUET_NAME, Store, export_parquet
from heli_mj.jobs.study.study import ReportOptions
from heli_mj.jobs.study.summary import summary_markdown
from heli_mj.records.files import atomic_write

MAX_AUTO_VARIABLES = 4  # automatic maps: every pair among the first four varied quantities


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
