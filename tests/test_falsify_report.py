"""The searches' shared report scaffold and result base (issue 20), without running a study:
numbers as the reports write them, and a report written from a frozen result returned as a
copy with its file set."""

from __future__ import annotations

import dataclasses
import json
import math

import pytest

from heli_mj.jobs.falsify.report import box_text, fixed, fmt
from heli_mj.jobs.falsify.sensitivity import ArmSensitivity, SensitivityResult, write_report
from heli_mj.jobs.falsify.space import Arm

BOX = [
    {"name": "x", "lo": 0.5, "hi": 2.0, "relative": True, "log": True},
    {"name": "y", "lo": -20.0, "hi": 20.0, "relative": False, "log": False},
]


def test_numbers_are_written_to_significant_digits_and_a_missing_one_is_named():
    assert fmt(0.000123456) == "0.0001235"
    assert fmt(12346.0) == "1.235e+04"
    assert fmt(2.0) == "2" and fmt(3, 2) == "3" and fmt(0.123456, 5) == "0.12346"
    assert fmt(math.nan) == "n/a" and fmt(None, missing="-") == "-"
    assert fmt(math.inf) == "+inf" and fmt(-math.inf) == "-inf"
    assert fixed(0.12345) == "0.123" and fixed(math.nan) == "-" and fixed(math.inf) == "-"


def test_the_box_is_written_once_for_every_search():
    assert box_text(BOX) == "`x` in [0.5, 2] (x base value); `y` in [-20, 20]"
    assert box_text(BOX, log_scale=True) == (
        "`x` in [0.5, 2] (x base value), log scale; `y` in [-20, 20]"
    )


def _result(out) -> SensitivityResult:
    arm = Arm(
        0, "case3", ("integrated", "integrated", None), "integrated", "integrated", "paper", "case3"
    )
    indices = {
        "ST": [0.9, 0.1],
        "ST_conf": [0.05, 0.02],
        "S1": [0.8, 0.05],
        "S1_conf": [0.04, 0.01],
    }
    a = ArmSensitivity(arm, 16, indices, ["x", "y"], "", (-1.0, 2.0))
    return SensitivityResult(
        out=out,
        study="box",
        space=BOX,
        arms=[a],
        ran=10,
        reused=6,
        wall_s=1.26,
        executor="this process",
        interrupted=False,
        requirement={"name": "tight", "text": "always(abs(elev_deg) <= 15)"},
        method="sobol",
        samples=4,
        seed=1,
        variables=["x", "y"],
    )


def test_a_report_is_written_from_a_frozen_result_and_returned_as_a_copy(tmp_path):
    r = _result(tmp_path)
    assert r.runs == 16 and r.runs_text() == "10 run now, 6 already stored"
    with pytest.raises(dataclasses.FrozenInstanceError):
        r.report = tmp_path  # assigning a field must fail
    written = write_report(r)
    assert r.report is None  # the finished result is not changed
    assert written.report == tmp_path / "sensitivity-tight.md"
    assert dataclasses.replace(written, report=None) == r
    md = written.report.read_text()
    assert "- box: `x` in [0.5, 2] (x base value); `y` in [-20, 20]" in md
    assert "- runs: 16 (10 run now, 6 already stored) in 1.3 s" in md
    assert "| integrated | 1 | `x` | 0.900 ± 0.050 | 0.800 ± 0.040 |" in md
    assert "| integrated | 2 | `y` | 0.100 ± 0.020 | 0.050 ± 0.010 |" in md
    assert "- **warning**: 4 base samples is too few" in md  # below 64
    data = json.loads((tmp_path / "sensitivity-tight.json").read_text())
    assert data["runs"] == 16 and data["designs"][0]["robustness_range"] == [-1.0, 2.0]
    assert (tmp_path / "sensitivity-tight.png").stat().st_size > 5_000
