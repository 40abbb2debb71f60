"""The building blocks of the paper's claims (:mod:`heli_mj.jobs.claims`): the outcomes,
the per-run predicates (stabilised, saturated), the comparisons of designs over seeds at
their practical thresholds (:mod:`heli_mj.jobs.claim_stats`), the combination of a
claim's parts into one outcome, and :class:`ClaimContext`, which records the statistics
and counts each claim reads.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict
from typing import Any

from heli_mj.jobs.claim_stats import (
    SAT_LIMIT_FRACTION,
    Stats,
    fmt_stats,
    order,
    practical_threshold,
    stats,
)
from heli_mj.jobs.report_text import fmt_value
from heli_mj.jobs.seed_samples import Samples
from heli_mj.records.metrics import success

STABLE_DEG = 1.0  #: RMS over the last 10 s below this: the angle is stabilised (deg)
SIMILAR_FACTOR = 1.25  #: "similar efforts": largest mean within this factor of the smallest
TRANSIENT = ("settling_censored_s", "overshoot_deg", "iae5_deg_s")
TRANSIENT_TEXT = (
    "settling time (never settling counts as the run's duration), overshoot "
    "past zero, and the integral of |elevation| + |pitch| over the first 5 s"
)

REPRODUCED = "reproduced"
NOT_REPRODUCED = "not reproduced"
NOT_DISTINGUISHABLE = "not distinguishable"
PARTLY = "partly"
NOT_APPLICABLE = "n/a"
NO_DIFFERENCE = "no practical difference"
OUTCOMES = (REPRODUCED, NOT_REPRODUCED, NOT_DISTINGUISHABLE, PARTLY, NOT_APPLICABLE, NO_DIFFERENCE)

SOURCES = ("paper", "corrected")
CASES = ("case1", "case2", "case3")
UNITS = {
    "rms_elev_last10_deg": "deg",
    "rms_pitch_last10_deg": "deg",
    "settling_censored_s": "s",
    "overshoot_deg": "deg",
    "iae5_deg_s": "deg s",
    "effort_rms_V": "V",
    "fe_rms_V": "V",
    "sat_fraction": "",
}
LABELS = {
    "rms_elev_last10_deg": "RMS elevation",
    "rms_pitch_last10_deg": "RMS pitch",
    "settling_censored_s": "settling",
    "overshoot_deg": "overshoot",
    "iae5_deg_s": "IAE 0-5 s",
    "effort_rms_V": "RMS input",
    "fe_rms_V": "FE RMS",
    "sat_fraction": "saturated periods",
}


class ClaimContext:
    """Samples of one gain set, with the stats and counts each claim reads recorded."""

    def __init__(self, samples: Samples, source: str) -> None:
        self.samples = samples
        self.source = source
        self.stats: dict[str, dict[str, dict[str, float]]] = {}
        self.counts: dict[str, list[int]] = {}

    def runs(self, case: str, design: str) -> Sequence[Mapping[str, Any]] | None:
        return self.samples.get((self.source, case, design))

    def has(self, case: str, design: str) -> bool:
        return bool(self.runs(case, design))

    def stat(self, case: str, design: str, key: str) -> Stats:
        s = stats([r.get(key) for r in self.runs(case, design) or ()])
        self.stats.setdefault(f"{case}/{design}", {})[key] = asdict(s)
        return s

    def count(
        self, case: str, design: str, what: str, pred: Callable[[Mapping], bool]
    ) -> tuple[int, int]:
        runs = self.runs(case, design) or ()
        k, n = sum(1 for r in runs if pred(r)), len(runs)
        self.counts[f"{case}/{design}/{what}"] = [k, n]
        return k, n


def stabilised(r: Mapping[str, Any]) -> bool:
    """Both RMS over the last 10 s below :data:`STABLE_DEG` and no divergence."""
    return success(dict(r), STABLE_DEG)


def angle_below_in_run(key: str) -> Callable[[Mapping], bool]:
    return lambda r: not r.get("diverged") and r.get(key) is not None and r[key] < STABLE_DEG


def pitch_oscillates(r: Mapping[str, Any]) -> bool:
    v = r.get("rms_pitch_last10_deg")
    return bool(r.get("diverged")) or v is None or v >= STABLE_DEG


def avoids_saturation(r: Mapping[str, Any]) -> bool:
    """Avoids saturation: at most :data:`SAT_LIMIT_FRACTION` of the periods at the limit."""
    v = r.get("sat_fraction")
    return v is not None and v <= SAT_LIMIT_FRACTION


def suffers_saturation(r: Mapping[str, Any]) -> bool:
    """Suffers saturation: more than :data:`SAT_LIMIT_FRACTION` of the periods at the limit."""
    return (r.get("sat_fraction") or 0.0) > SAT_LIMIT_FRACTION


def compare_designs(ctx: ClaimContext, case: str, a: str, b: str, key: str) -> str:
    """:func:`order` of design a against b on ``key``, at the key's practical threshold."""
    sa, sb = ctx.stat(case, a, key), ctx.stat(case, b, key)
    return order(sa, sb, practical_threshold(key, sa, sb))


def stats_text(ctx: ClaimContext, case: str, designs: Sequence[str], key: str) -> str:
    parts = [
        f"{d} {fmt_stats(ctx.stat(case, d, key), UNITS.get(key, ''))}"
        for d in designs
        if ctx.has(case, d)
    ]
    return f"{LABELS.get(key, key)}: " + "; ".join(parts)


def is_best(
    ctx: ClaimContext, case: str, target: str, others: Sequence[str], keys: Sequence[str]
) -> tuple[str, str, str]:
    """Is ``target`` lower than every one of ``others`` on every key, with disjoint intervals?

    Returns (outcome, reason, numbers).
    """
    if not ctx.has(case, target):
        return NOT_APPLICABLE, f"{target} not run", ""
    numbers = [stats_text(ctx, case, [target, *others], k) for k in keys]
    worse, undecided, same, better = [], [], [], 0
    missing = [o for o in others if not ctx.has(case, o)]
    for key in keys:
        for o in others:
            if not ctx.has(case, o):
                continue
            rel = compare_designs(ctx, case, target, o, key)
            if rel == "higher":
                worse.append(f"{o} lower {LABELS.get(key, key)}")
            elif rel == "overlap":
                undecided.append(f"{LABELS.get(key, key)} vs {o}")
            elif rel == "same":
                same.append(f"{LABELS.get(key, key)} vs {o}")
            else:
                better += 1
    if any(ctx.has(case, o) for o in others):
        numbers.append(
            "practical thresholds: "
            + ", ".join(
                f"{LABELS.get(k, k)} {fmt_value(largest_threshold(ctx, case, target, others, k))}"
                f"{(' ' + UNITS[k]) if UNITS.get(k) else ''}"
                for k in keys
            )
        )
    if worse:
        lowest = [
            LABELS.get(k, k)
            for k in keys
            if all(
                compare_designs(ctx, case, target, o, k) == "lower"
                for o in others
                if ctx.has(case, o)
            )
        ]
        if lowest and len(keys) > 1:
            worse.append(f"{target} lowest on {', '.join(lowest)}")
        return NOT_REPRODUCED, "; ".join(worse), "\n".join(numbers)
    if missing:
        return NOT_APPLICABLE, f"{', '.join(missing)} not run", "\n".join(numbers)
    if undecided:
        reason = "intervals overlap: " + ", ".join(undecided)
        if same:
            reason += "; no practical difference: " + ", ".join(same)
        return NOT_DISTINGUISHABLE, reason, "\n".join(numbers)
    if same:
        if better:
            return PARTLY, "no practical difference: " + ", ".join(same), "\n".join(numbers)
        return NO_DIFFERENCE, ", ".join(same), "\n".join(numbers)
    return REPRODUCED, "", "\n".join(numbers)


def largest_threshold(
    ctx: ClaimContext, case: str, target: str, others: Sequence[str], key: str
) -> float:
    """The largest practical threshold of ``key`` between target and any of others."""
    a = ctx.stat(case, target, key)
    return max(
        (practical_threshold(key, a, ctx.stat(case, o, key)) for o in others if ctx.has(case, o)),
        default=math.nan,
    )


def combine_outcomes(outcomes: Sequence[str]) -> str:
    """One outcome for a claim made of several parts that must all hold."""
    if NOT_REPRODUCED in outcomes:
        return NOT_REPRODUCED
    if NOT_APPLICABLE in outcomes:
        return NOT_APPLICABLE
    if all(o == REPRODUCED for o in outcomes):
        return REPRODUCED
    if all(o == NO_DIFFERENCE for o in outcomes):
        return NO_DIFFERENCE
    if NOT_DISTINGUISHABLE in outcomes:
        return NOT_DISTINGUISHABLE
    return PARTLY


def facts_outcome(held: Sequence[tuple[str, bool | None]]) -> tuple[str, str]:
    """A claim of independent facts: all hold, none, some (partly), or one not run (n/a)."""
    if any(v is None for _, v in held):
        if any(v is False for _, v in held):
            return NOT_REPRODUCED, "; ".join(f"not: {t}" for t, v in held if v is False)
        return NOT_APPLICABLE, "; ".join(f"{t}: not run" for t, v in held if v is None)
    ok = [t for t, v in held if v]
    bad = [t for t, v in held if not v]
    if not bad:
        return REPRODUCED, ""
    if not ok:
        return NOT_REPRODUCED, "; ".join(f"not: {t}" for t in bad)
    return PARTLY, "; ".join([*ok, *(f"not: {t}" for t in bad)])


def in_all_seeds(
    ctx: ClaimContext, case: str, design: str, what: str, pred: Callable[[Mapping], bool]
) -> tuple[bool | None, str]:
    if not ctx.has(case, design):
        return None, f"{design} not run"
    k, n = ctx.count(case, design, what, pred)
    return k == n, f"{design} {what} in {k}/{n} seeds"


def in_no_seed(
    ctx: ClaimContext, case: str, design: str, what: str, pred: Callable[[Mapping], bool]
) -> tuple[bool | None, str]:
    if not ctx.has(case, design):
        return None, f"{design} not run"
    k, n = ctx.count(case, design, what, pred)
    return k == 0, f"{design} {what} in {k}/{n} seeds"


def verdict_text(outcome: str, reason: str) -> str:
    head = {
        REPRODUCED: "reproduced",
        NOT_REPRODUCED: "**not reproduced**",
        NOT_DISTINGUISHABLE: "not distinguishable",
        PARTLY: "partly",
        NOT_APPLICABLE: "n/a",
        NO_DIFFERENCE: "no practical difference",
    }[outcome]
    return f"{head}: {reason}" if reason else head


# Each claim: (id, section, the paper's words, the criterion, evaluator(ctx) -> (outcome,
# reason, numbers)).
