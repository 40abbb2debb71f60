"""heli-mj paper: the report is written, with the claims table, and its numbers hold.

The claim verdicts are recomputed here from the per-seed metrics the report stores in
``results.json``, by a small implementation of each criterion written again (the
standard library's statistics and scipy's t distribution, not the job's numpy code),
so a verdict that disagrees with its own numbers fails.
"""

from __future__ import annotations

import json
import math
import statistics

import pytest
from scipy.stats import t as student_t

from heli_mj.jobs import claim_stats, seed_samples
from heli_mj.jobs import claims as C
from heli_mj.jobs.paper import write_report
from heli_mj.jobs.paper_checks import FLOOR_HUG_EPS1, FLOOR_HUG_REL

N_SEEDS = 20


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper")
    path = write_report(out, progress=None)
    return out, path.read_text(), json.loads((out / "results.json").read_text())


def test_report_has_claims_figures_and_every_run(report):
    """Plumbing: sections, figures and the seed-0 runs are all there."""
    out, text, results = report
    assert "## Claims of Sections 5-6, checked" in text
    assert "The printed design does not reproduce" in text
    rows = [line for line in text.splitlines() if line.startswith("| ") and line[2].isdigit()]
    assert len(rows) >= 15
    assert len(results["runs"]) == 15  # 3 cases x (2 printed + 3 corrected)
    for case in ("case1", "case2", "case3"):
        for source in ("paper", "corrected"):
            for kind in ("angles", "efforts", "faults"):
                assert (out / "figures" / f"{case}-{source}-{kind}.png").stat().st_size > 10_000


def test_corrected_integrated_design_meets_the_issue_in_all_three_cases(report):
    """Physics: the corrected integrated design stabilises every case without stops or
    saturation (seed 0)."""
    _, _, results = report
    runs = [m for m in results["runs"] if m["gains"] == "corrected" and m["design"] == "integrated"]
    assert len(runs) == 3
    for m in runs:
        assert m["rms_elev_last10_deg"] < 1.0 and m["rms_pitch_last10_deg"] < 1.0, m
        assert not m["stop_hit"] and m["sat_fraction"] == 0.0 and not m["diverged"], m


def test_printed_design_is_reported_as_not_converging(report):
    """Physics: with the printed gains the angles do not settle; the printed LMI is infeasible."""
    _, _, results = report
    printed = [m for m in results["runs"] if m["gains"] == "paper" and m["design"] == "integrated"]
    # the sliding motion of Y1 = 0.1 has an eigenvalue +0.2 b1: the angles do not settle
    assert all(m["rms_elev_last10_deg"] > 1.0 for m in printed)
    assert not results["lmi"]["thm4_printed"]["feasible"]
    assert results["lmi"]["thm4_matched_min"]["gamma"] >= results["lmi"]["thm4_gamma_bound"]


# -- the multi-seed samples --------------------------------------------------------------


def test_every_design_and_case_has_twenty_seeds_and_seed_zero_is_the_reported_run(report):
    """Plumbing: 20 seeds per (gains, case, design) that ran, seed 0 equal to the metrics
    table's run (the claims rest on the same runs the report shows)."""
    _, _, results = report
    samples = results["seed_samples"]
    assert set(samples) == {
        f"{s}/{c}/{d}"
        for c in ("case1", "case2", "case3")
        for s, d in (
            ("paper", "nominal"),
            ("paper", "integrated"),
            ("corrected", "nominal"),
            ("corrected", "separated"),
            ("corrected", "integrated"),
        )
    }
    for key, runs in samples.items():
        assert [r["seed"] for r in runs] == list(range(N_SEEDS)), key
    for m in results["runs"]:
        s0 = samples[f"{m['gains']}/{m['case']}/{m['design']}"][0]
        for k in (
            "rms_elev_last10_deg",
            "rms_pitch_last10_deg",
            "settling_time_s",
            "sat_fraction",
            "fe_rms_V",
            "stop_hit",
        ):
            assert s0[k] == m[k], (k, m)
    # different seeds are different noise: the FE RMS of one design is not constant
    fe = [r["fe_rms_V"] for r in samples["corrected/case2/integrated"]]
    assert len(set(fe)) == N_SEEDS


# -- an independent implementation of every criterion ------------------------------------

STABLE, SAT, SIMILAR = 1.0, 0.01, 1.25
TRANSIENT = ("settling_censored_s", "overshoot_deg", "iae5_deg_s")
REP, NOT, ND, PART, NA = "reproduced", "not reproduced", "not distinguishable", "partly", "n/a"
SAME = "no practical difference"
# The practical thresholds, written out again: 5 % of the larger mean, at least these.
REL = 0.05
FLOOR = {
    "settling_censored_s": 0.1,
    "overshoot_deg": 0.1,
    "iae5_deg_s": 0.5,
    "fe_rms_V": 0.005,
    "rms_elev_last10_deg": 0.05,
    "rms_pitch_last10_deg": 0.05,
    "effort_rms_V": 0.05,
}


def interval(values):
    """(mean, lo, hi): the 95 % Student-t interval of the mean."""
    assert all(v is not None and math.isfinite(v) for v in values)
    m = statistics.fmean(values)
    half = (
        student_t.interval(0.95, len(values) - 1)[1]
        * statistics.stdev(values)
        / math.sqrt(len(values))
    )
    return m, m - half, m + half


def cmp(a, b, key):
    """ "same" if the means differ by less than the key's practical threshold; else -1 if
    interval a lies below b, +1 above, 0 if they overlap."""
    am, alo, ahi = interval(a)
    bm, blo, bhi = interval(b)
    if abs(am - bm) < max(FLOOR[key], REL * max(abs(am), abs(bm))):
        return "same"
    return -1 if ahi < blo else 1 if alo > bhi else 0


class Recompute:
    def __init__(self, samples, source):
        self.samples, self.source = samples, source

    def get(self, case, design):
        return self.samples.get(f"{self.source}/{case}/{design}")

    def values(self, case, design, key):
        return [r[key] for r in self.get(case, design)]

    @staticmethod
    def stab(r):
        e, p = r["rms_elev_last10_deg"], r["rms_pitch_last10_deg"]
        return not r["diverged"] and e is not None and p is not None and e < STABLE and p < STABLE

    def all_stab(self, case, design):
        runs = self.get(case, design)
        return None if runs is None else all(self.stab(r) for r in runs)

    def any_stab(self, case, design):
        runs = self.get(case, design)
        return None if runs is None else any(self.stab(r) for r in runs)

    def best(self, case, others, keys):
        rel = [
            cmp(self.values(case, "integrated", k), self.values(case, o, k), k)
            for k in keys
            for o in others
            if self.get(case, o) is not None
        ]
        if 1 in rel:
            return NOT
        if any(self.get(case, o) is None for o in others):
            return NA
        if 0 in rel:
            return ND
        if "same" in rel:
            return PART if -1 in rel else SAME
        return REP

    def osc(self, case):
        runs = self.get(case, "separated")
        if runs is None:
            return NA
        return REP if all(r["rms_pitch_last10_deg"] >= STABLE for r in runs) else NOT


def combine(outcomes):
    if NOT in outcomes:
        return NOT
    if NA in outcomes:
        return NA
    if all(o == REP for o in outcomes):
        return REP
    if all(o == SAME for o in outcomes):
        return SAME
    return ND if ND in outcomes else PART


def parts(flags):
    if all(flags):
        return REP
    return NOT if not any(flags) else PART


def expected(cid, R):
    """The outcome of claim ``cid`` from the per-seed samples (see heli_mj/jobs/claims.py)."""
    cases = ("case1", "case2", "case3")
    if cid == "5.1-separated-slow":
        if R.get("case1", "separated") is None:
            return NA
        flags, undecided = [], False
        for key in ("iae5_deg_s", "overshoot_deg", "settling_censored_s"):
            rel = [
                cmp(R.values(c, "separated", key), R.values(c, "integrated", key), key)
                for c in cases
            ]
            if -1 in rel or "same" in rel:
                flags.append(False)
            elif all(r == 1 for r in rel):
                flags.append(True)
            else:
                undecided = True
        out = parts(flags) if flags else ND
        return ND if undecided and out == REP else out
    if cid == "6.1-all-stabilise":
        got = [R.all_stab("case1", d) for d in ("nominal", "separated", "integrated")]
        return NOT if False in got else NA if None in got else REP
    if cid == "6.1-similar-effort":
        means = [
            statistics.fmean(R.values("case1", d, "effort_rms_V"))
            for d in ("nominal", "separated", "integrated")
            if R.get("case1", d)
        ]
        if max(means) / min(means) > SIMILAR:  # 'similar' is its own threshold
            return NOT
        return NA if len(means) < 3 else REP
    if cid == "6.1-best-transient":
        return R.best("case1", ("nominal", "separated"), TRANSIENT)
    if cid == "6.2-better-fe":
        return R.best("case2", ("separated",), ("fe_rms_V",))
    if cid == "6.2-only-integrated":
        if not R.all_stab("case2", "integrated"):
            return NOT
        if R.any_stab("case2", "nominal") or R.any_stab("case2", "separated"):
            return NOT
        return NA if R.get("case2", "separated") is None else REP
    if cid == "6.2-separated-pitch":
        runs = R.get("case2", "separated")
        if runs is None:
            return NA
        return parts(
            [
                all(r["rms_elev_last10_deg"] < STABLE for r in runs),
                all(r["rms_pitch_last10_deg"] >= STABLE for r in runs),
            ]
        )
    if cid in ("6.2-nominal-saturates", "6.3-nominal-saturates"):
        runs = R.get(cid[:3].replace("6.", "case"), "nominal")
        return parts([all(r["stop_hit"] for r in runs), all(r["sat_fraction"] > SAT for r in runs)])
    if cid == "6.3-better-fe":
        return R.best("case3", ("nominal", "separated"), ("fe_rms_V",))
    if cid == "6.3-better-stabilisation":
        return R.best(
            "case3", ("nominal", "separated"), ("rms_elev_last10_deg", "rms_pitch_last10_deg")
        )
    if cid == "6.3-separated-pitch":
        return R.osc("case3")
    if cid == "6-summary-best-transient":
        stab = [R.all_stab(c, "integrated") for c in cases]
        stab_out = NOT if False in stab else NA if None in stab else REP
        best = combine([R.best(c, ("nominal", "separated"), TRANSIENT) for c in cases])
        return combine([stab_out, best])
    if cid == "6-summary-integrated-no-saturation":  # avoids: at most SAT, the same split
        return (
            REP
            if all(r["sat_fraction"] <= SAT for c in cases for r in R.get(c, "integrated"))
            else NOT
        )
    if cid == "6-summary-separated-no-saturation":
        if R.get("case2", "separated") is None:
            return NA
        return (
            REP
            if all(
                r["sat_fraction"] <= SAT for c in ("case2", "case3") for r in R.get(c, "separated")
            )
            else NOT
        )
    if cid == "6-summary-separated-pitch":
        return combine([R.osc("case2"), R.osc("case3")])
    if cid == "6-summary-better-fe":
        return combine([R.best(c, ("separated",), ("fe_rms_V",)) for c in ("case2", "case3")])
    raise AssertionError(f"no independent criterion for claim {cid!r}")


def expected_lmi(cid, results):
    lmi, rep = results["lmi"], results["design_reports"]["paper"]
    table = {
        "lmi-thm4-printed": lmi["thm4_printed"]["feasible"],
        "lmi-thm4-matched": lmi["thm4_matched"]["feasible"],
        "lmi-thm2": lmi["thm2"]["feasible"],
        "lmi-thm3": lmi["thm3_printed"]["feasible"],
        "eq11-printed-gains": max(results["printed_consistency"].values()) < 5e-3,
        "sliding-motion": all(re < 0 for re, _ in rep["sliding_motion_eigs"]),
        "remark3": rep["smc"]["phi_covers_x0"] and rep["smc"]["varphi_ok"],
    }
    return REP if table[cid] else NOT


def test_every_claim_verdict_follows_from_its_numbers(report):
    """Plumbing and logic: each verdict equals the outcome recomputed independently from
    the stored per-seed metrics, and the statistics a claim prints are those of the samples
    (mean and 95 % t-interval to 1e-9; its mean appears in the table's text)."""
    _, text, results = report
    samples = results["seed_samples"]
    sim = [c for c in results["claims"] if c["source"] in ("paper", "corrected")]
    assert {c["id"] for c in sim} == {cid for cid, *_ in C.CLAIMS}
    assert len(sim) == 2 * len(C.CLAIMS)
    for c in results["claims"]:
        if c["source"] == "printed values":
            assert c["outcome"] == expected_lmi(c["id"], results), c["id"]
            continue
        assert c["outcome"] == expected(c["id"], Recompute(samples, c["source"])), (
            c["id"],
            c["source"],
            c["verdict"],
        )
        head = {
            REP: "reproduced",
            NOT: "**not reproduced**",
            ND: "not distinguishable",
            PART: "partly",
            NA: "n/a",
            SAME: SAME,
        }[c["outcome"]]
        assert c["verdict"].startswith(head)
        for cd, by_key in c["stats"].items():
            case, design = cd.split("/")
            for key, st in by_key.items():
                vals = [r[key] for r in samples[f"{c['source']}/{case}/{design}"]]
                m, lo, hi = interval(vals)
                assert st["n"] == len(vals) and st["missing"] == 0
                assert st["mean"] == pytest.approx(m, rel=1e-9, abs=1e-12)
                assert st["lo"] == pytest.approx(lo, rel=1e-9, abs=1e-9)
                assert st["hi"] == pytest.approx(hi, rel=1e-9, abs=1e-9)
                shown = f"{m:.3g}" if math.isfinite(m) else "n/a"
                assert shown in c["numbers"], (c["id"], key, shown)
    # every verdict is in the table, on its own row
    for i, c in enumerate(results["claims"], 1):
        row = next(line for line in text.splitlines() if line.startswith(f"| {i} | "))
        assert c["verdict"].replace("|", "/").split(":")[0] in row


def test_the_overclaims_of_the_issue_are_not_reproduced(report):
    """Physics: with the corrected gains, the numbers the issue quotes (integrated settles
    slowest in case 1, the separated design also stabilises cases 2 and 3 and saturates)
    make 'best transients', 'only integrated' and 'separated avoids saturation' fail."""
    _, _, results = report
    by = {(c["id"], c["source"]): c for c in results["claims"]}
    for cid in (
        "6.1-best-transient",
        "6.2-only-integrated",
        "6-summary-separated-no-saturation",
        "6.3-separated-pitch",
    ):
        assert by[(cid, "corrected")]["outcome"] == NOT, cid
    s = results["seed_samples"]
    settle = {
        d: statistics.fmean(r["settling_censored_s"] for r in s[f"corrected/case1/{d}"])
        for d in ("nominal", "separated", "integrated")
    }
    assert settle["integrated"] > settle["separated"] > settle["nominal"]
    assert all(r["sat_fraction"] > 0.03 for r in s["corrected/case2/separated"])


# -- the criteria on made-up numbers: each can pass and fail ------------------------------


def _world(changes=None, spread=None):
    """Per-seed samples of a made-up world in which every claim of the paper holds
    (seed k multiplies every value by 1 + 1e-3 k, or by ``1 + spread k / 20`` where
    ``spread`` names a (case, design))."""
    base = {
        "nominal": dict(
            rms_elev_last10_deg=10.0,
            rms_pitch_last10_deg=32.0,
            stop_hit=True,
            sat_fraction=0.2,
            fe_rms_V=3.0,
            settling_censored_s=20.0,
            overshoot_deg=5.0,
            iae5_deg_s=60.0,
            effort_rms_V=1.1,
        ),
        "separated": dict(
            rms_elev_last10_deg=0.2,
            rms_pitch_last10_deg=3.0,
            stop_hit=False,
            sat_fraction=0.0,
            fe_rms_V=0.3,
            settling_censored_s=20.0,
            overshoot_deg=8.0,
            iae5_deg_s=40.0,
            effort_rms_V=1.05,
        ),
        "integrated": dict(
            rms_elev_last10_deg=0.1,
            rms_pitch_last10_deg=0.1,
            stop_hit=False,
            sat_fraction=0.0,
            fe_rms_V=0.1,
            settling_censored_s=2.0,
            overshoot_deg=1.0,
            iae5_deg_s=20.0,
            effort_rms_V=1.0,
        ),
    }
    case1 = {
        "nominal": dict(
            rms_elev_last10_deg=0.2,
            rms_pitch_last10_deg=0.3,
            stop_hit=False,
            sat_fraction=0.0,
            settling_censored_s=3.0,
            iae5_deg_s=30.0,
        ),
        "separated": dict(rms_pitch_last10_deg=0.4, settling_censored_s=4.0),
    }
    changes, spread = changes or {}, spread or {}
    samples = {}
    for case in ("case1", "case2", "case3"):
        for design, vals in base.items():
            vals = {
                **vals,
                **(case1.get(design, {}) if case == "case1" else {}),
                **changes.get((case, design), {}),
            }
            w = spread.get((case, design), 0.02) / N_SEEDS
            samples[("corrected", case, design)] = [
                {
                    **{
                        k: (v * (1 + w * k_) if isinstance(v, float) and v else v)
                        for k, v in vals.items()
                    },
                    "seed": k_,
                    "diverged": False,
                    "settling_time_s": None,
                }
                for k_ in range(N_SEEDS)
            ]
    return samples


def _outcomes(samples):
    return {c.id: c.outcome for c in C.evaluate(samples, sources=("corrected",))}


def test_criteria_pass_in_a_world_where_the_paper_holds_and_fail_when_it_does_not():
    """Logic: on made-up per-seed numbers in which every claim holds, every verdict is
    'reproduced'; moving one number flips exactly the claims that read it."""
    ok = _outcomes(_world())
    assert set(ok.values()) == {REP}, ok
    stab = _outcomes(_world({("case2", "separated"): dict(rms_pitch_last10_deg=0.5)}))
    assert stab["6.2-only-integrated"] == NOT
    assert stab["6.2-separated-pitch"] == PART
    assert stab["6-summary-separated-pitch"] == NOT
    assert stab["6.3-separated-pitch"] == REP
    tie = _outcomes(_world({("case1", "integrated"): dict(settling_censored_s=3.0)}))
    assert tie["6.1-best-transient"] == PART  # better on two measures, the same on one
    assert tie["6-summary-best-transient"] == PART
    # settling 2.8 +- 0.59 s against nominal's 3.03 s: 0.23 s apart (above the 0.15 s
    # threshold), intervals overlapping
    overlap = _outcomes(
        _world(
            {("case1", "integrated"): dict(settling_censored_s=1.85)},
            spread={("case1", "integrated"): 1.08},
        )
    )
    assert overlap["6.1-best-transient"] == ND
    sat = _outcomes(_world({("case3", "separated"): dict(sat_fraction=0.04)}))
    assert sat["6-summary-separated-no-saturation"] == NOT
    assert sat["6-summary-integrated-no-saturation"] == REP
    effort = _outcomes(_world({("case1", "separated"): dict(effort_rms_V=1.3)}))
    assert effort["6.1-similar-effort"] == NOT


def test_a_difference_below_the_practical_threshold_is_no_difference_whatever_the_intervals():
    """Logic: the issue's claim 9 (IAE 20.1 against 20.0 deg s, 0.5 %: intervals apart
    because seeds varied only the noise) is no practical difference; 10 % is a difference.
    One saturation threshold: 0.39 % of the periods avoids saturation, 1.5 % suffers it."""
    close = _outcomes(_world({("case1", "nominal"): dict(iae5_deg_s=20.1)}))
    assert close["6.1-best-transient"] == PART
    fe = _outcomes(_world({("case2", "separated"): dict(fe_rms_V=0.1005)}))
    assert fe["6.2-better-fe"] == SAME
    fe10 = _outcomes(_world({("case2", "separated"): dict(fe_rms_V=0.11)}))
    assert fe10["6.2-better-fe"] == REP
    little = _outcomes(
        _world({(c, "separated"): dict(sat_fraction=0.0039) for c in ("case2", "case3")})
    )
    assert little["6-summary-separated-no-saturation"] == REP
    more = _outcomes(_world({("case2", "separated"): dict(sat_fraction=0.015)}))
    assert more["6-summary-separated-no-saturation"] == NOT
    nominal = _outcomes(_world({("case2", "nominal"): dict(sat_fraction=0.0039)}))
    assert nominal["6.2-nominal-saturates"] == PART  # at the stops, but avoids saturation


def test_seeds_other_than_the_first_vary_onset_pose_and_parameters_within_table_2():
    """Logic: seed_settings leaves the first seed at the paper's setting and draws, for
    every other seed, a fault onset delay in [0, 1] s, a pose within 1.5 deg of 30/18 deg
    and each Table 2 parameter within half a unit of its printed last digit."""
    from heli_mj_controllers.params import NOMINAL

    assert seed_samples.seed_settings(0, 0) == {} and seed_samples.seed_settings(7, 7) == {}
    drawn = [seed_samples.seed_settings(k, 0) for k in range(1, 40)]
    assert drawn[0] == seed_samples.seed_settings(1, 0)  # a pure function of the seed
    assert len({d["fault_shift_s"] for d in drawn}) == len(drawn)
    printed = {"J_eps": 0.91, "J_p": 0.0364, "K_f": 0.5, "m_h": 1.01, "L_a": 0.66, "L_h": 0.177}
    half_unit = {
        "J_eps": 0.005,
        "J_p": 0.00005,
        "K_f": 0.05,
        "m_h": 0.005,
        "L_a": 0.005,
        "L_h": 0.0005,
    }
    for d in drawn:
        assert 0.0 <= d["fault_shift_s"] <= 1.0
        assert abs(d["x0_deg"][0] - 30.0) <= 1.5 and abs(d["x0_deg"][1] - 18.0) <= 1.5
        assert d["x0_deg"][2:] == [0.0, 0.0]
        for k, v in d["plant_params"].items():
            assert getattr(NOMINAL, k) == printed[k]
            assert abs(v - printed[k]) <= half_unit[k]
    assert set(drawn[0]["plant_params"]) == set(printed)


def test_stats_interval_is_the_student_t_interval():
    """Logic: Stats against the closed form for a small sample (n = 3, t = 4.303)."""
    s = claim_stats.stats([1.0, 2.0, 3.0])
    assert (s.n, s.mean, s.sd, s.min, s.max) == (3, 2.0, 1.0, 1.0, 3.0)
    assert s.hi - s.mean == pytest.approx(4.3027 / math.sqrt(3), rel=2e-5)  # t table
    assert (
        claim_stats.order(claim_stats.stats([1.0, 1.1]), claim_stats.stats([5.0, 5.1])) == "lower"
    )
    assert (
        claim_stats.order(claim_stats.stats([1.0, 9.0]), claim_stats.stats([5.0, 5.1])) == "overlap"
    )


# -- gamma floor, corrected design, boundary layer, literal filter -----------------------


def test_gamma_floor_table_lies_below_every_minimal_gamma_and_hugs_it(report):
    """Physics: the floor gamma_min(eps1) is below every computed minimal gamma, within 1 %
    of it from eps1 = 50 up at the paper's eps3 without pole regions, and where it is
    infinite (eps1 <= 4/b1^2) the LMI is infeasible."""
    _, text, results = report
    rows = results["gamma_floor"]
    assert len(rows) >= 8
    for r in rows:
        if not math.isfinite(r["floor"]):
            # infeasible by a certificate: a solver crash ("solver failed") is no agreement
            assert not r["feasible"] and r["verdict"] == "infeasible", r
            continue
        if r["feasible"]:
            assert r["floor"] < r["min_gamma"], r
        if (
            r["eps1"] >= FLOOR_HUG_EPS1
            and r["eps3"] <= 0.015
            and not r["regions"]
            and r["feasible"]
        ):
            assert r["min_gamma"] < r["floor"] * (1 + FLOOR_HUG_REL), r
    paper = next(r for r in rows if r["eps1"] == 50.0 and not r["regions"])
    assert paper["min_gamma"] == pytest.approx(
        results["lmi"]["thm4_matched_min"]["gamma"], rel=1e-6
    )
    assert "gamma_min(eps1) = sigma / sqrt(1 - sigma^2 / eps1)" in text
    assert f"{paper['floor']:.5g}" in text


def test_corrected_design_section_lists_every_parameter_readably(report):
    """Plumbing: the corrected design's parameters are in the report as values (no raw dict),
    with gamma, its minimum, the ratio and the floor."""
    _, text, results = report
    sec = text.split("## The corrected design")[1].split("\n## ")[0]
    rec = results["corrected_design"]
    i, s = rec["integrated"], rec["separated"]
    assert "{" not in sec.replace("1_{4x2}", "")
    for v in (i["eps1"], i["eps3"]):
        assert f"| {v:.3g} |" in sec
    for v in (
        i["gamma"],
        i["gamma_min"],
        s["gamma_s1"],
        s["gamma_s1_min"],
        s["gamma_s2"],
        s["gamma_s2_min"],
    ):
        assert f"{v:.4g}" in sec
    assert i["gamma_ratio"] == pytest.approx(1.1, rel=1e-9)
    assert f"{i['theta0']:.3g}" in sec and f"{s['theta0']:.3g}" in sec
    assert "diag(2, 4)" in sec
    assert "8.876" in sec and "7.047" in sec  # which design each gamma belongs to


def test_boundary_layer_sentence_states_the_measured_figures(report):
    """Physics: with the corrected gains the paper's theta0 = 0.001 leaves the linearised
    loop stable behind the filter (radius ~0.998) and costs ~1.6-1.8 V RMS of u0 noise
    against 0.017 V at the design's theta0; the summary says so and no longer says it
    cannot run."""
    _, text, results = report
    summary = text.split("## Summary")[1].split("\n## ")[0]
    assert "cannot run" not in summary
    lin = {(r["design"], r["which"]): r for r in results["boundary_layer"]["linear"]}
    p = lin[("integrated", "paper theta0 = 0.001")]
    d = lin[("integrated", "design")]
    assert 0.997 < p["spectral_radius_with_filter"] < 1.0
    assert p["spectral_radius_without_filter"] > 1.0
    assert 1.4 < min(p["noise_rms_u0_V"]) and max(p["noise_rms_u0_V"]) < 2.0
    assert max(d["noise_rms_u0_V"]) < 0.02
    assert f"{p['spectral_radius_with_filter']:.5f}" in summary
    assert f"{p['noise_rms_u0_V'][0]:.3g}" in summary
    runs = [m for m in results["boundary_layer"]["runs"] if m["design"] == "integrated"]
    assert all(m["rms_elev_last10_deg"] < 1.0 for m in runs)  # it does run


def test_literal_filter_is_simulated_and_fails_everywhere(report):
    """Physics: read literally (tau = 2 pi 7 = 44 s) the filter leaves every design at the
    stops, and every linearised loop behind it is unstable."""
    _, text, results = report
    lit = results["literal_filter"]
    assert lit["tau_s"] == pytest.approx(2 * math.pi * 7.0, rel=1e-12)
    assert len(lit["runs"]) == 15
    assert all(
        m["stop_hit"] and not (m["rms_elev_last10_deg"] < 1.0 and m["rms_pitch_last10_deg"] < 1.0)
        for m in lit["runs"]
    )
    assert all(r["spectral_radius"] > 1.0 for r in lit["linear"])
    assert "## The printed filter read literally" in text


def test_a_stop_between_runs_writes_no_report_and_says_so(tmp_path):
    """Plumbing: the paper job polls its stop callback between runs; stopped after the
    third run it returns None and leaves no report, figures or results.json (a claim over
    20 seeds is never judged over fewer), only the gains it wrote first."""
    calls = []

    def stop() -> bool:
        calls.append(1)
        return len(calls) > 3

    seen = []
    assert write_report(tmp_path, progress=lambda d, n: seen.append(d), stop_requested=stop) is None
    assert seen == [1, 2, 3]
    assert not (tmp_path / "report.md").exists()
    assert not (tmp_path / "results.json").exists()
    assert not list((tmp_path / "figures").glob("*.png"))
    assert sorted(p.name for p in (tmp_path / "gains").glob("*.json")) == [
        "corrected-integrated.json",
        "corrected-nominal.json",
        "corrected-separated.json",
        "paper-integrated.json",
        "paper-nominal.json",
    ]
