"""Confidence intervals of success rates against closed forms and scipy."""

from __future__ import annotations

import math

import pytest
from helpers.oracles import rate_text
from scipy.stats import binomtest, norm

from heli_mj.jobs.study.stats import ci_text, clopper_pearson, interval, wilson


def _wilson_closed_form(k: int, n: int, conf: float) -> tuple[float, float]:
    # The score interval solved as a quadratic in p: (p - phat)^2 = z^2 p (1 - p) / n
    z = norm.ppf(1 - (1 - conf) / 2)
    a = 1 + z * z / n
    b = -(2 * k / n + z * z / n)
    c = (k / n) ** 2
    disc = math.sqrt(b * b - 4 * a * c)
    return (-b - disc) / (2 * a), (-b + disc) / (2 * a)


@pytest.mark.parametrize("n", [1, 5, 10, 30, 100, 1000])
@pytest.mark.parametrize("conf", [0.9, 0.95, 0.99])
def test_wilson_is_the_score_interval(n, conf):
    for k in sorted({0, 1, n // 3, n // 2, n - 1, n}):
        lo, hi = wilson(k, n, conf)
        elo, ehi = _wilson_closed_form(k, n, conf)
        assert lo == pytest.approx(elo, abs=1e-12) and hi == pytest.approx(ehi, abs=1e-12)
        ref = binomtest(k, n).proportion_ci(confidence_level=conf, method="wilson")
        assert (lo, hi) == pytest.approx((ref.low, ref.high), abs=1e-12)
        assert 0.0 <= lo <= k / n <= hi <= 1.0


@pytest.mark.parametrize("n", [1, 5, 10, 30, 100, 1000])
@pytest.mark.parametrize("conf", [0.9, 0.95, 0.99])
def test_clopper_pearson_closed_forms_and_scipy(n, conf):
    a = 1 - conf
    # No success: [0, 1 - (a/2)^(1/n)]; all successes: [(a/2)^(1/n), 1] (closed forms).
    assert clopper_pearson(0, n, conf) == pytest.approx((0.0, 1 - (a / 2) ** (1 / n)), abs=1e-12)
    assert clopper_pearson(n, n, conf) == pytest.approx(((a / 2) ** (1 / n), 1.0), abs=1e-12)
    if n > 1:  # one success in n: the upper end solves P(X <= 1) = a/2
        _, hi = clopper_pearson(1, n, conf)
        assert (1 - hi) ** n + n * hi * (1 - hi) ** (n - 1) == pytest.approx(a / 2, abs=1e-10)
    for k in sorted({0, 1, n // 3, n // 2, n - 1, n}):
        ref = binomtest(k, n).proportion_ci(confidence_level=conf, method="exact")
        assert clopper_pearson(k, n, conf) == pytest.approx((ref.low, ref.high), abs=1e-10)


def test_known_values_and_text():
    assert clopper_pearson(3, 1000) == pytest.approx((0.00061910, 0.00874202), abs=1e-8)
    assert wilson(3, 1000) == pytest.approx((0.00102078, 0.00878301), abs=1e-8)
    assert interval(72, 80) == wilson(72, 80)
    assert rate_text(72, 80) == "90.0 % (72/80; 95 % CI 81.5-94.8 %)"
    assert ci_text(0, 0) == "-" and all(math.isnan(v) for v in wilson(0, 0))
    with pytest.raises(ValueError):
        wilson(3, 2)
    with pytest.raises(ValueError):
        interval(1, 2, "bayes")
