"""Confidence intervals of success rates: Wilson score and Clopper-Pearson (exact).

A rate of ``k`` successes in ``n`` runs is reported with its two-sided interval at
``confidence`` (95 % by default): "90 % over 80 runs" becomes "90.0 % (72/80; 95 % CI
81.5-94.8 %)". Both intervals treat the runs as independent Bernoulli trials of one
success probability, which is what a Monte Carlo cell is; a grid cell of one run has
the interval of one trial (wide: the honest width of one run).

- Wilson (the default): the score interval,
  ``(p + z^2/2n -+ z sqrt(p(1-p)/n + z^2/4n^2)) / (1 + z^2/n)``; never leaves [0, 1]
  and keeps close to its nominal coverage down to a few runs.
- Clopper-Pearson: inverts the binomial test, ``lo = B(a/2; k, n-k+1)`` and
  ``hi = B(1-a/2; k+1, n-k)`` (beta quantiles); conservative, coverage at least
  nominal; 0 in n gives the closed form ``hi = 1 - (a/2)^(1/n)``.
"""

from __future__ import annotations

import math
from statistics import NormalDist

METHODS = ("wilson", "clopper-pearson")


def _check(k: int, n: int, confidence: float) -> None:
    if not (0 <= k <= n):
        raise ValueError(f"expected 0 <= successes <= runs, got {k} of {n}")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must lie in (0, 1), got {confidence!r}")


def wilson(k: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """The Wilson score interval of ``k`` successes in ``n`` runs (NaN, NaN for n = 0)."""
    _check(k, n, confidence)
    if n == 0:
        return math.nan, math.nan
    z = NormalDist().inv_cdf(1.0 - (1.0 - confidence) / 2.0)
    p = k / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2.0 * n)) / denom
    half = z / denom * math.sqrt(p * (1.0 - p) / n + z * z / (4.0 * n * n))
    # 0 of n and n of n put an end exactly on 0 or 1 (the formula, rounded, just misses it)
    lo = 0.0 if k == 0 else max(0.0, centre - half)
    hi = 1.0 if k == n else min(1.0, centre + half)
    return lo, hi


def clopper_pearson(k: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """The Clopper-Pearson (exact) interval of ``k`` successes in ``n`` runs."""
    _check(k, n, confidence)
    if n == 0:
        return math.nan, math.nan
    from scipy.stats import beta

    a = 1.0 - confidence
    lo = 0.0 if k == 0 else float(beta.ppf(a / 2.0, k, n - k + 1))
    hi = 1.0 if k == n else float(beta.ppf(1.0 - a / 2.0, k + 1, n - k))
    return lo, hi


def interval(
    k: int, n: int, method: str = "wilson", confidence: float = 0.95
) -> tuple[float, float]:
    """The interval of ``method`` (``wilson`` or ``clopper-pearson``)."""
    if method == "wilson":
        return wilson(k, n, confidence)
    if method == "clopper-pearson":
        return clopper_pearson(k, n, confidence)
    raise ValueError(f"unknown interval {method!r}; expected {' or '.join(METHODS)}")


def percent(x: float) -> str:
    """``x`` (a fraction) in percent, one decimal (``-`` if NaN)."""
    return "-" if not math.isfinite(x) else f"{100.0 * x:.1f}"


def ci_text(k: int, n: int, method: str = "wilson", confidence: float = 0.95) -> str:
    """``81.5-94.8 %`` (``-`` without runs)."""
    lo, hi = interval(k, n, method, confidence)
    return "-" if n == 0 else f"{percent(lo)}-{percent(hi)} %"
