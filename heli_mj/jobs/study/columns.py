"""The columns of a study's stored rows: which metrics each run stores and of what kind.

A row also holds its labels (plant, case, design, gains), its varied values and a
robustness column per requirement (:func:`heli_mj.jobs.study.store.rho_column`).
"""

from __future__ import annotations

from heli_mj.records.metrics import METRIC_KEYS

# Metrics stored per run (the labels plant/case/design/gains are row columns already).
STORED_METRICS = tuple(k for k in METRIC_KEYS if k not in ("plant", "case", "design", "gains"))
TEXT_METRICS = frozenset({"diverged_reason"})
BOOL_METRICS = frozenset({"stop_hit", "diverged", "interrupted"})
NUMERIC_METRICS = tuple(
    k for k in STORED_METRICS if k not in TEXT_METRICS and k not in BOOL_METRICS and k != "wall_s"
)
TIMING_FIELDS = ("wall_s", "finished_at")  # differ between reruns; everything else must not
STATUSES = ("ok", "diverged", "error")
