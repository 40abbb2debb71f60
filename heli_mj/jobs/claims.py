"""The claims of Sections 5-6 of the paper as explicit criteria on per-seed metrics.

Every simulation claim of Sections 5.1 and 6 is written here with all of its words
("all", "only", "best", "better", "similar", "avoids", "but") as a criterion on the
distribution of a metric over noise seeds, and :func:`evaluate` turns the per-seed
metrics into one verdict per claim and gain set. Nothing here runs a simulation or
reads a file: the verdicts are a pure function of the numbers they are computed from,
so a test can recompute each of them from ``results.json``.

The statistics and the practical thresholds of a comparison are those of
:mod:`heli_mj.jobs.claim_stats` ("better" and "best" need a practical difference with
disjoint intervals, with the lower mean: every metric here is lower-is-better); the
seeds and the per-seed sample are those of :mod:`heli_mj.jobs.seed_samples`; the
outcomes, predicates and comparisons the criteria are built from, those of
:mod:`heli_mj.jobs.claim_criteria`. Here: each claim's criterion and :data:`CLAIMS`, the
catalogue that pairs the paper's words with them.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

from heli_mj.jobs.claim_criteria import (
    CASES,
    LABELS,
    NOT_APPLICABLE,
    NOT_DISTINGUISHABLE,
    NOT_REPRODUCED,
    REPRODUCED,
    SIMILAR_FACTOR,
    SOURCES,
    STABLE_DEG,
    TRANSIENT,
    TRANSIENT_TEXT,
    UNITS,
    ClaimContext,
    angle_below_in_run,
    avoids_saturation,
    combine_outcomes,
    compare_designs,
    facts_outcome,
    in_all_seeds,
    in_no_seed,
    is_best,
    pitch_oscillates,
    stabilised,
    stats_text,
    suffers_saturation,
    verdict_text,
)
from heli_mj.jobs.claim_stats import (
    SAT_LIMIT_FRACTION,
    stats,
)
from heli_mj.jobs.report_text import fmt_value
from heli_mj.jobs.seed_samples import SAMPLE_KEYS, Samples
from heli_mj_controllers.designs import DESIGNS


@dataclass(frozen=True)
class Claim:
    """One claim checked on one gain set.

    ``stats`` holds, per ``"case/design"``, the :class:`Stats` (as dicts) of every metric
    the verdict read; ``counts`` the per-seed counts (``"case/design/what"`` -> ``[k, n]``).
    """

    id: str
    section: str
    source: str
    claim: str
    criterion: str
    numbers: str
    outcome: str
    verdict: str
    stats: dict[str, dict[str, dict[str, float]]] = field(default_factory=dict)
    counts: dict[str, list[int]] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def _c_all_stabilise(ctx: ClaimContext) -> tuple[str, str, str]:
    res = [in_all_seeds(ctx, "case1", d, "stabilised", stabilised) for d in DESIGNS]
    numbers = "; ".join(t for _, t in res)
    failing = [d for d, (v, _) in zip(DESIGNS, res, strict=True) if v is False]
    if failing:  # "all three": one failing design is enough
        return NOT_REPRODUCED, f"{', '.join(failing)} not stabilised in every seed", numbers
    if any(v is None for v, _ in res):
        return NOT_APPLICABLE, "separated not run", numbers
    return REPRODUCED, "", numbers


def _c_similar_effort(ctx: ClaimContext) -> tuple[str, str, str]:
    have = [d for d in DESIGNS if ctx.has("case1", d)]
    means = {d: ctx.stat("case1", d, "effort_rms_V").mean for d in have}
    numbers = stats_text(ctx, "case1", have, "effort_rms_V")
    ratio = max(means.values()) / min(means.values()) if len(means) > 1 else 1.0
    numbers += f"; largest/smallest mean {ratio:.3g}"
    if ratio > SIMILAR_FACTOR:
        return NOT_REPRODUCED, f"ratio {ratio:.3g} > {SIMILAR_FACTOR:g}", numbers
    if len(have) < len(DESIGNS):
        return NOT_APPLICABLE, "separated not run", numbers
    return REPRODUCED, f"ratio {ratio:.3g} <= {SIMILAR_FACTOR:g}", numbers


def _best_transient(case: str) -> Callable[[ClaimContext], tuple[str, str, str]]:
    def f(ctx: ClaimContext) -> tuple[str, str, str]:
        return is_best(ctx, case, "integrated", ["nominal", "separated"], TRANSIENT)

    return f


def _better(
    case: str, others: Sequence[str], keys: Sequence[str]
) -> Callable[[ClaimContext], tuple[str, str, str]]:
    def f(ctx: ClaimContext) -> tuple[str, str, str]:
        return is_best(ctx, case, "integrated", others, keys)

    return f


def _only_integrated(case: str) -> Callable[[ClaimContext], tuple[str, str, str]]:
    def f(ctx: ClaimContext) -> tuple[str, str, str]:
        i, ti = in_all_seeds(ctx, case, "integrated", "stabilised", stabilised)
        n, tn = in_no_seed(ctx, case, "nominal", "stabilised", stabilised)
        s, ts = in_no_seed(ctx, case, "separated", "stabilised", stabilised)
        numbers = "; ".join((ti, tn, ts))
        if i is False:
            return NOT_REPRODUCED, "integrated does not stabilise in every seed", numbers
        others = [d for d, v in (("nominal", n), ("separated", s)) if v is False]
        if others:
            verb = "stabilises" if len(others) == 1 else "stabilise"
            return NOT_REPRODUCED, f"{' and '.join(others)} also {verb}", numbers
        if i is None or n is None or s is None:
            return NOT_APPLICABLE, "separated not run", numbers
        return REPRODUCED, "", numbers

    return f


def _separated_pitch(case: str, elevation: bool) -> Callable[[ClaimContext], tuple[str, str, str]]:
    def f(ctx: ClaimContext) -> tuple[str, str, str]:
        parts, texts = [], []
        if elevation:
            v, t = in_all_seeds(
                ctx,
                case,
                "separated",
                "elevation RMS < 1 deg",
                angle_below_in_run("rms_elev_last10_deg"),
            )
            parts.append(("elevation stabilised in every seed", v))
            texts.append(t)
        v, t = in_all_seeds(ctx, case, "separated", "pitch RMS >= 1 deg", pitch_oscillates)
        parts.append(("pitch oscillates (RMS >= 1 deg) in every seed", v))
        texts.append(t)
        outcome, reason = facts_outcome(parts)
        numbers = "; ".join(texts)
        if ctx.has(case, "separated"):
            numbers += "\n" + stats_text(
                ctx, case, ["separated", "integrated"], "rms_pitch_last10_deg"
            )
        return outcome, reason, numbers

    return f


def _nominal_saturates(case: str) -> Callable[[ClaimContext], tuple[str, str, str]]:
    def f(ctx: ClaimContext) -> tuple[str, str, str]:
        a, ta = in_all_seeds(ctx, case, "nominal", "at a stop", lambda r: bool(r.get("stop_hit")))
        u, tu = in_all_seeds(
            ctx,
            case,
            "nominal",
            f"inputs at +-12 V in > {SAT_LIMIT_FRACTION:.0%} of periods",
            suffers_saturation,
        )
        outcome, reason = facts_outcome(
            [("angles at the stops in every seed", a), ("inputs at the limits in every seed", u)]
        )
        numbers = f"{ta}; {tu}\n" + stats_text(ctx, case, ["nominal"], "sat_fraction")
        return outcome, reason, numbers

    return f


def _no_saturation(
    design: str, cases: Sequence[str]
) -> Callable[[ClaimContext], tuple[str, str, str]]:
    def f(ctx: ClaimContext) -> tuple[str, str, str]:
        res = [
            in_all_seeds(
                ctx,
                c,
                design,
                f"at most {SAT_LIMIT_FRACTION:.0%} of periods at +-12 V",
                avoids_saturation,
            )
            for c in cases
        ]
        numbers = "; ".join(f"{c}: {t}" for c, (_, t) in zip(cases, res, strict=True))
        for c in cases:
            if ctx.has(c, design):
                numbers += (
                    f"\n{c}: {stats_text(ctx, c, [design], 'sat_fraction')}, max "
                    f"{fmt_value(ctx.stat(c, design, 'sat_fraction').max)}"
                )
        vals = [v for v, _ in res]
        if any(v is None for v in vals):
            return NOT_APPLICABLE, f"{design} not run", numbers
        bad = [c for c, v in zip(cases, vals, strict=True) if not v]
        if bad:
            return NOT_REPRODUCED, f"{design} saturates in {', '.join(bad)}", numbers
        return REPRODUCED, "", numbers

    return f


def _per_case(
    fn: Callable[[str], Callable[[ClaimContext], tuple[str, str, str]]], cases: Sequence[str]
) -> Callable[[ClaimContext], tuple[str, str, str]]:
    def f(ctx: ClaimContext) -> tuple[str, str, str]:
        res = [fn(c)(ctx) for c in cases]
        outcome = combine_outcomes([o for o, _, _ in res])
        reason = "; ".join(
            f"{c}: {o}" + (f" ({r})" if r else "") for c, (o, r, _) in zip(cases, res, strict=True)
        )
        numbers = "\n".join(
            f"{c}: {line}"
            for c, (_, _, n) in zip(cases, res, strict=True)
            for line in n.split("\n")
            if line
        )
        return outcome, reason, numbers

    return f


def _summary_transient(ctx: ClaimContext) -> tuple[str, str, str]:
    stab = [in_all_seeds(ctx, c, "integrated", "stabilised", stabilised) for c in CASES]
    best, best_reason, best_numbers = _per_case(_best_transient, CASES)(ctx)
    failing = [c for c, (v, _) in zip(CASES, stab, strict=True) if v is False]
    stab_outcome = (
        NOT_REPRODUCED
        if failing
        else NOT_APPLICABLE
        if any(v is None for v, _ in stab)
        else REPRODUCED
    )
    outcome = combine_outcomes([stab_outcome, best])
    reason = (
        f"not stabilised in {', '.join(failing)}; "
        if failing
        else "stabilises in every case and seed; "
    ) + f"transients: {best_reason}"
    numbers = "; ".join(f"{c}: {t}" for c, (_, t) in zip(CASES, stab, strict=True))
    return outcome, reason, numbers + "\n" + best_numbers


def _separated_slow(ctx: ClaimContext) -> tuple[str, str, str]:
    """Section 5.1: three properties of the separated design against the integrated one."""
    words = (
        ("slow transient", "iae5_deg_s"),
        ("large overshoot", "overshoot_deg"),
        ("long settling time", "settling_censored_s"),
    )
    if not all(ctx.has(c, d) for c in CASES for d in ("separated", "integrated")):
        return NOT_APPLICABLE, "separated not run", ""
    held, undecided, numbers = [], [], []
    for word, key in words:
        rel = [compare_designs(ctx, c, "separated", "integrated", key) for c in CASES]
        numbers += [f"{c}: {stats_text(ctx, c, ['separated', 'integrated'], key)}" for c in CASES]
        if "lower" in rel or "same" in rel:
            same = [c for c, r in zip(CASES, rel, strict=True) if r == "same"]
            note = f"; no practical difference in {', '.join(same)}" if same else ""
            held.append(
                (f"{word} ({LABELS[key]} higher than integrated in every case{note})", False)
            )
        elif all(r == "higher" for r in rel):
            held.append((f"{word} ({LABELS[key]} higher than integrated in every case)", True))
        else:
            undecided.append(word)
    outcome, reason = facts_outcome(held) if held else (NOT_DISTINGUISHABLE, "")
    if undecided:
        reason = "; ".join(filter(None, [reason, f"not distinguishable: {', '.join(undecided)}"]))
        if outcome == REPRODUCED:
            outcome = NOT_DISTINGUISHABLE
    return outcome, reason, "\n".join(numbers)


CLAIMS: tuple[tuple[str, str, str, str, Callable[[ClaimContext], tuple[str, str, str]]], ...] = (
    (
        "5.1-separated-slow",
        "5.1",
        "Without taking the estimation error into account [the separated design] will have slow "
        "transient performance with large overshoot and long settling time",
        "three properties, each checked in every case against integrated (higher by at least the practical threshold, with disjoint intervals): "
        "slow transient = higher integral of |elevation| + |pitch| over the first 5 s; large "
        "overshoot = higher overshoot past zero; long settling = higher settling time (never "
        "settling counts as the run's duration)",
        _separated_slow,
    ),
    (
        "6.1-all-stabilise",
        "6.1",
        "Case 1: all of the three control approaches can stabilise the elevation and pitch angles",
        f"nominal, separated and integrated each have RMS of both angles over the last 10 s "
        f"< {STABLE_DEG:g} deg (and no divergence) in every seed",
        _c_all_stabilise,
    ),
    (
        "6.1-similar-effort",
        "6.1",
        "Case 1: ... with similar control efforts",
        f"the mean RMS applied input (both motors, whole run) of the three designs within a "
        f"factor {SIMILAR_FACTOR:g} of each other (heli-mj's threshold for 'similar')",
        _c_similar_effort,
    ),
    (
        "6.1-best-transient",
        "6.1",
        "Case 1: the proposed integrated design has the best transient angle responses",
        f"integrated lower than nominal and than separated, by at least the practical threshold, with disjoint intervals, on each of "
        f"{TRANSIENT_TEXT}",
        _best_transient("case1"),
    ),
    (
        "6.2-better-fe",
        "6.2",
        "Case 2: the proposed integrated design has better FE performance than the separated design",
        "FE RMS (||f0 - f_hat|| over 2-20 s) of integrated lower than separated, by at least the practical threshold, with disjoint intervals",
        _better("case2", ["separated"], ["fe_rms_V"]),
    ),
    (
        "6.2-only-integrated",
        "6.2",
        "Case 2: only the proposed integrated design can stabilise both the elevation and pitch "
        "angles",
        f"integrated stabilises (RMS of both angles < {STABLE_DEG:g} deg) in every seed, nominal "
        f"and separated in none",
        _only_integrated("case2"),
    ),
    (
        "6.2-separated-pitch",
        "6.2",
        "Case 2: the separated design stabilises the elevation angle but has oscillatory pitch "
        "angle response",
        f"separated: elevation RMS < {STABLE_DEG:g} deg in every seed, and pitch RMS >= "
        f"{STABLE_DEG:g} deg (not stabilised) in every seed",
        _separated_pitch("case2", elevation=True),
    ),
    (
        "6.2-nominal-saturates",
        "6.2",
        "Case 2: the nominal design suffers from saturations in the angles and control inputs",
        f"nominal: contact with a stop in every seed, and an input at +-12 V in more than "
        f"{SAT_LIMIT_FRACTION:.0%} of the control periods (the saturation threshold) in every seed",
        _nominal_saturates("case2"),
    ),
    (
        "6.3-better-fe",
        "6.3",
        "Case 3: compared with the other two approaches, the integrated approach achieves better "
        "performances of FE ...",
        "FE RMS of integrated lower than nominal and than separated, by at least the practical threshold, with disjoint intervals",
        _better("case3", ["nominal", "separated"], ["fe_rms_V"]),
    ),
    (
        "6.3-better-stabilisation",
        "6.3",
        "Case 3: ... and output stabilisation",
        "RMS elevation and RMS pitch over the last 10 s of integrated each lower than nominal and "
        "than separated, by at least the practical threshold, with disjoint intervals",
        _better("case3", ["nominal", "separated"], ["rms_elev_last10_deg", "rms_pitch_last10_deg"]),
    ),
    (
        "6.3-nominal-saturates",
        "6.3",
        "Case 3: the nominal design has saturations in the angles and control inputs",
        f"as for case 2: stop contact, and inputs at +-12 V in > {SAT_LIMIT_FRACTION:.0%} of "
        f"periods, in every seed",
        _nominal_saturates("case3"),
    ),
    (
        "6.3-separated-pitch",
        "6.3",
        "Case 3: the separated design suffers from significant oscillation in the pitch angle "
        "response",
        f"separated: pitch RMS over the last 10 s >= {STABLE_DEG:g} deg in every seed",
        _separated_pitch("case3", elevation=False),
    ),
    (
        "6-summary-best-transient",
        "6 (summary)",
        "Compared with the nominal and separated designs, the integrated design stabilises the "
        "elevation and pitch motions with the best transient performance ... no matter if "
        "actuator faults exist or not",
        "in each of cases 1-3: integrated stabilises in every seed, and is best on the three "
        "transient measures as in 6.1",
        _summary_transient,
    ),
    (
        "6-summary-integrated-no-saturation",
        "6 (summary)",
        "... and meanwhile [the integrated design] avoids actuator saturation, no matter if "
        "actuator faults exist or not",
        f"integrated: at most {SAT_LIMIT_FRACTION:.0%} of the control periods with an applied "
        f"input at +-12 V (the saturation threshold), in every seed of cases 1-3",
        _no_saturation("integrated", CASES),
    ),
    (
        "6-summary-separated-no-saturation",
        "6 (summary)",
        "Although the separated design can also avoid actuator saturation in the presence of "
        "actuator faults",
        f"separated: at most {SAT_LIMIT_FRACTION:.0%} of the control periods at +-12 V, in every "
        "seed of cases 2 and 3",
        _no_saturation("separated", ("case2", "case3")),
    ),
    (
        "6-summary-separated-pitch",
        "6 (summary)",
        "... it [the separated design] suffers from pitch angle oscillation",
        f"separated: pitch RMS over the last 10 s >= {STABLE_DEG:g} deg in every seed of cases 2 "
        f"and 3",
        _per_case(lambda c: _separated_pitch(c, elevation=False), ("case2", "case3")),
    ),
    (
        "6-summary-better-fe",
        "6 (summary)",
        "The proposed integrated design approach achieves more accurate fault estimation than the "
        "separated design",
        "FE RMS of integrated lower than separated, by at least the practical threshold, with disjoint intervals, in cases 2 and 3 (the "
        "cases with faults)",
        _per_case(lambda c: _better(c, ["separated"], ["fe_rms_V"]), ("case2", "case3")),
    ),
)


def evaluate(samples: Samples, sources: Sequence[str] = SOURCES) -> list[Claim]:
    """Every claim of :data:`CLAIMS` on every gain set: a pure function of ``samples``.

    Args:
        samples: ``(source, case, design) -> [per-seed sample, ...]`` (:func:`sample`);
            a missing key is a design that was not run (the paper prints no separated gains).
        sources: The gain sets to check, in order.
    """
    out = []
    for cid, section, text, criterion, fn in CLAIMS:
        for source in sources:
            ctx = ClaimContext(samples, source)
            outcome, reason, numbers = fn(ctx)
            out.append(
                Claim(
                    cid,
                    section,
                    source,
                    text,
                    criterion,
                    numbers,
                    outcome,
                    verdict_text(outcome, reason),
                    ctx.stats,
                    ctx.counts,
                )
            )
    return out


def design_stats(samples: Samples) -> dict[str, dict[str, dict[str, float]]]:
    """``"source/case/design" -> metric -> Stats`` (as dicts) for every sampled metric."""
    keys = [k for k in SAMPLE_KEYS if k in UNITS]
    return {
        "/".join(key): {k: asdict(stats([r.get(k) for r in runs])) for k in keys}
        for key, runs in samples.items()
    }
