"""Statistics of one metric over seeds, and when two designs differ on it.

Over the ``n`` seeds of one (gains, case, design), :class:`Stats` holds the mean, the
sample standard deviation (``ddof = 1``), the 95 % Student-t interval of the mean
(``mean +- t_{0.975, n-1} sd / sqrt(n)``) and the range. Two designs differ on a metric
when their means differ by at least the metric's *practical threshold*
(:func:`practical_threshold`: :data:`PRACTICAL_REL` of the larger mean, at least
:data:`PRACTICAL_ABS` of the metric); a smaller difference is "no practical difference"
whatever the intervals. A practical difference is *distinguishable* when the intervals do
not overlap (:func:`order`). Saturation has one threshold, :data:`SAT_LIMIT_FRACTION` of
the control periods: at or below it a run "avoids saturation", above it it "suffers" it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy import stats as _scipy_stats

from heli_mj.jobs.report_text import fmt_value

INTERVAL = "95 % Student-t interval of the mean over seeds"
CONFIDENCE = 0.95
SAT_LIMIT_FRACTION = 0.01  #: saturation threshold: "suffers" above, "avoids" at or below
PRACTICAL_REL = 0.05  #: a difference below this fraction of the larger mean is no difference
#: Smallest difference that matters, per metric (units of the metric): below the
#: resolution a reader of the paper's figures could see.
PRACTICAL_ABS = {
    "settling_censored_s": 0.1,
    "overshoot_deg": 0.1,
    "iae5_deg_s": 0.5,
    "fe_rms_V": 0.005,
    "rms_elev_last10_deg": 0.05,
    "rms_pitch_last10_deg": 0.05,
    "effort_rms_V": 0.05,
    "sat_fraction": SAT_LIMIT_FRACTION,
}


@dataclass(frozen=True)
class Stats:
    """One metric over seeds (units of the metric; ``missing``: seeds without a value,
    i.e. runs that diverged)."""

    n: int
    mean: float
    sd: float
    lo: float  #: lower end of the 95 % t-interval of the mean
    hi: float  #: upper end
    min: float
    max: float
    missing: int = 0


def stats(values: Sequence[float | None]) -> Stats:
    """Mean, sample sd, 95 % t-interval of the mean and range of the finite ``values``."""
    finite = np.array([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    missing = len(values) - finite.size
    n = int(finite.size)
    if n == 0:
        return Stats(0, math.nan, math.nan, math.nan, math.nan, math.nan, math.nan, missing)
    mean = float(np.mean(finite))
    sd = float(np.std(finite, ddof=1)) if n > 1 else 0.0
    half = (
        float(_scipy_stats.t.ppf(0.5 + CONFIDENCE / 2, n - 1)) * sd / math.sqrt(n) if n > 1 else 0.0
    )
    return Stats(
        n, mean, sd, mean - half, mean + half, float(finite.min()), float(finite.max()), missing
    )


def practical_threshold(key: str, a: Stats, b: Stats) -> float:
    """The smallest difference of means that counts on ``key`` (units of the metric):
    :data:`PRACTICAL_REL` of the larger |mean|, at least ``PRACTICAL_ABS[key]``."""
    larger = (
        max(abs(a.mean), abs(b.mean)) if math.isfinite(a.mean) and math.isfinite(b.mean) else 0.0
    )
    return max(PRACTICAL_ABS.get(key, 0.0), PRACTICAL_REL * larger)


def order(a: Stats, b: Stats, threshold: float = 0.0) -> str:
    """``"same"`` when the means differ by less than ``threshold`` (no practical
    difference, whatever the intervals); else ``"lower"`` / ``"higher"`` when a's interval
    lies below / above b's, else ``"overlap"``.

    A sample with runs that have no value (diverged) counts as higher than one without.
    """
    if a.missing != b.missing and (a.missing == 0 or b.missing == 0):
        return "higher" if a.missing else "lower"
    if abs(a.mean - b.mean) < threshold:
        return "same"
    if a.hi < b.lo:
        return "lower"
    if a.lo > b.hi:
        return "higher"
    return "overlap"


def fmt_stats(s: Stats, unit: str = "") -> str:
    """``mean +- sd [lo, hi] unit`` (the interval is the 95 % t-interval of the mean)."""
    unit = f" {unit}" if unit else ""
    miss = f", {s.missing} diverged" if s.missing else ""
    return f"{fmt_value(s.mean)} +- {fmt_value(s.sd, 2)} [{fmt_value(s.lo)}, {fmt_value(s.hi)}]{unit}{miss}"
