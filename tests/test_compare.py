"""heli-mj compare: residuals are exact on known inputs, small at nominal, and show mismatch."""

from __future__ import annotations

import json

import numpy as np

from heli_mj.cli import main
from heli_mj.jobs.compare import residuals
from heli_mj.records.trajectory import Trajectory
from heli_mj_controllers.designs import SIGNAL_SHAPES


def test_residuals_of_identical_runs_are_zero_and_of_a_known_offset_exact():
    tr = Trajectory.empty(100, signals=SIGNAL_SHAPES)
    for name in ("x", "u", "fhat"):
        getattr(tr, name)[:] = np.random.default_rng(0).normal(size=getattr(tr, name).shape)
    rows = residuals(tr, tr)
    assert all(r["rms"] == 0.0 and r["max"] == 0.0 for r in rows)
    other = Trajectory.empty(100, signals=SIGNAL_SHAPES)
    for name in ("x", "u", "fhat"):
        getattr(other, name)[:] = getattr(tr, name)
    other.x[:, 0] += np.radians(0.5)
    rows = {r["signal"]: r for r in residuals(tr, other)}
    assert abs(rows["elevation"]["max"] - 0.5) < 1e-12
    assert abs(rows["elevation"]["rms"] - 0.5) < 1e-12


def test_compare_cli_prints_the_table_and_mismatch_shows(capsys, tmp_path):
    assert main(["compare", "--duration", "4", "--out", str(tmp_path / "nom")]) == 0
    text = capsys.readouterr().out
    assert "RMS resid" in text and "elevation" in text and "travel" in text
    nominal = {
        r["signal"]: r
        for r in json.loads((tmp_path / "nom" / "compare.json").read_text())["residuals"]
    }
    assert (tmp_path / "nom" / "compare.png").stat().st_size > 20_000
    # At nominal the rig matches eq. (1) at eps = p = 0; the residual comes from travel
    # coupling and soft stops and stays small next to the signal.
    assert nominal["elevation"]["rms"] < 0.05 * nominal["elevation"]["analytic_rms"]
    # and travel agrees to 10 % of its swing (0.36 deg RMS of 5.7 measured over these 4 s;
    # before the travel equation kept d/dt(J_lambda lambda'), issue 18, 7.7 deg RMS of 13.6)
    assert nominal["travel"]["rms"] < 0.1 * nominal["travel"]["analytic_rms"]
    assert (
        main(
            [
                "compare",
                "--duration",
                "4",
                "--set",
                "counterweight_offset=0.03",
                "--out",
                str(tmp_path / "cw"),
            ]
        )
        == 0
    )
    shifted = {
        r["signal"]: r
        for r in json.loads((tmp_path / "cw" / "compare.json").read_text())["residuals"]
    }
    # a counterweight offset needs trim thrust: the inputs move away from the analytic ones
    assert shifted["u front"]["rms"] > 5 * nominal["u front"]["rms"]


def test_a_controller_without_a_fault_estimate_prints_a_dash_not_nan():
    """Issue 18: a controller with no fault estimate records f_hat = NaN; compare printed
    ``nan`` in its rows (and wrote NaN, which is not JSON). Now: "-" and null."""
    from heli_mj.jobs.compare import residual_lines

    a = Trajectory.empty(50, signals=SIGNAL_SHAPES)
    b = Trajectory.empty(50, signals=SIGNAL_SHAPES)
    for tr in (a, b):
        tr.x[:] = 0.1
        tr.u[:] = 1.0
        tr.fhat[:] = np.nan
    rows = {r["signal"]: r for r in residuals(a, b)}
    assert rows["f_hat front"]["rms"] is None and rows["f_hat back"]["max"] is None
    assert rows["elevation"]["rms"] == 0.0
    json.dumps(list(rows.values()), allow_nan=False)
    text = "\n".join(residual_lines(list(rows.values())))
    assert "nan" not in text.lower()
    fhat = next(ln for ln in text.splitlines() if ln.startswith("f_hat front"))
    assert fhat.split()[-3:] == ["-", "-", "-"]
