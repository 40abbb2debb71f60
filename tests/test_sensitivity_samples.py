"""``heli-mj sensitivity --samples`` (issue 18): checked before anything loads; a small N warned.

``--samples 6`` was refused only after the compiled loop had loaded, and ``--samples 4``
printed ST = 2.077 +- 1.645 with no word that four base samples are too few. The rule
(:data:`RELIABLE_SAMPLES`): Saltelli's estimators have an error of order 1/sqrt(N) in
index units, so below N = 64 (error about 0.1) the report and the command line warn.
"""

from __future__ import annotations

import math

from heli_mj.cli import main, study_commands
from heli_mj.jobs.falsify import sensitivity as S
from heli_mj.jobs.falsify.sensitivity import analyse, design_matrix


def test_a_bad_sample_count_is_refused_before_the_loop_loads(tmp_path, capsys, monkeypatch):
    def no_loading(*a, **k):
        raise AssertionError("the loop was loaded before --samples was checked")

    monkeypatch.setattr(study_commands, "prepare_loop", no_loading)
    monkeypatch.setattr("heli_mj.jobs.study.load_study", no_loading)
    rc = main(
        [
            "sensitivity",
            str(tmp_path / "any.toml"),
            "--requirement",
            "r",
            "--samples",
            "6",
            "--out",
            str(tmp_path / "x"),
        ]
    )
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and "power of 2" in err, err


def test_the_rule_for_too_few_samples():
    assert S.samples_warning("sobol", 64) is None and S.samples_warning("sobol", 1024) is None
    w = S.samples_warning("sobol", 4)
    assert w is not None and "4 base samples" in w and "--samples 64" in w
    assert S.samples_warning("morris", 9) is not None and S.samples_warning("morris", 10) is None


def test_the_rule_matches_the_estimators_error_on_a_known_function():
    """Physics of the rule: for y = 4 x0 + x1 (ST0 = 16/17) the spread of the Sobol
    estimate of ST0 over seeds is about 1/sqrt(N) times a constant of order one: at N = 4 an
    index leaves [0, 1] for some seed, at N = 64 every estimate is within 0.2 of the truth."""

    def st0(n: int, seed: int) -> float:
        x = design_matrix(3, n, "sobol", seed=seed)
        return float(analyse(x, 4.0 * x[:, 0] + x[:, 1], "sobol", seed=seed)["ST"][0])

    small = [st0(4, s) for s in range(12)]
    large = [st0(64, s) for s in range(12)]
    assert any(not 0.0 <= v <= 1.0 for v in small if math.isfinite(v)), small
    assert all(abs(v - 16 / 17) < 0.2 for v in large), large


def test_a_small_run_is_warned_on_the_command_line(tmp_path, capsys, monkeypatch):
    """The warning is printed before the work starts (here the work is cut short: the
    stand-in setup fails, which the command line reports as exit 1)."""

    def stop(*a, **k):
        raise RuntimeError("stopped here")

    monkeypatch.setattr(study_commands, "_search_setup", stop)
    rc = main(
        [
            "sensitivity",
            str(tmp_path / "any.toml"),
            "--requirement",
            "r",
            "--samples",
            "4",
            "--out",
            str(tmp_path / "x"),
        ]
    )
    err = capsys.readouterr().err
    assert rc == 1 and "stopped here" in err
    assert "warning: 4 base samples is too few" in err
