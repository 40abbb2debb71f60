"""The paper report tells a solver failure from infeasibility (issue 18).

clarabel 0.11 raised "Solver 'CLARABEL' failed" on Theorem 4 at eps1 = 25, and the
gamma-floor table printed "infeasible" while ``results.json`` stored "solver error". Here
the solver is made to fail on every attempt and the table, the LMI checks and the JSON
they feed must say "solver failed" wherever no structural reason proves infeasibility.
"""

from __future__ import annotations

import json

import pytest

from heli_mj.jobs import paper_checks
from heli_mj.jobs.paper_report_sections import floor_lines
from heli_mj.jobs.report_text import lmi_text
from heli_mj_controllers import lmi as lmi_blocks
from heli_mj_controllers import synthesis as S


@pytest.fixture
def failing_solver(monkeypatch):
    monkeypatch.setattr(
        lmi_blocks, "solve_once", lambda problem, options: "error: Solver 'CLARABEL' failed."
    )


def test_gamma_floor_table_says_solver_failed_where_the_solver_failed(failing_solver):
    rows = paper_checks.gamma_floor_table(None)
    assert rows and all(not r["feasible"] for r in rows)
    assert {r["verdict"] for r in rows} == {S.SOLVER_FAILED}
    stored = json.loads(json.dumps(rows, default=str))  # what results.json holds
    assert all(r["verdict"] == "solver failed" and "solver failed" in r["reason"] for r in stored)
    lines = floor_lines(rows, {"thm4_gamma_bound": S.gamma_lower_bound(4)})
    table = [ln for ln in lines if ln.startswith("| ") and not ln.startswith(("| LMI", "|---"))]
    assert len(table) == len(rows)
    for ln in table:
        cells = [c.strip() for c in ln.strip("|").split("|")]
        assert cells[4] == "solver failed", ln  # the minimal-gamma column
        assert "infeasible" not in cells[4]


def test_lmi_checks_keep_structural_infeasibility_and_flag_solver_failures(failing_solver):
    lmi = paper_checks.lmi_checks()
    # printed Theorem 4: structurally infeasible whatever the solver does
    assert lmi["thm4_printed"]["verdict"] == S.INFEASIBLE
    assert lmi_text(lmi["thm4_printed"]).startswith("infeasible: ")
    # the matched Theorem 4's minimal gamma has no reason known before the solve: unknown,
    # so "solver failed" (gamma = 1 stays infeasible: it lies below the floor, no solve needed)
    assert lmi["thm4_matched_min"]["verdict"] == S.SOLVER_FAILED
    assert lmi_text(lmi["thm4_matched_min"]).startswith("solver failed: ")
