"""The registry of variable kinds (heli_mj.jobs.study.variables): every name a study may
vary has exactly one kind, and a value set into a run configuration by its kind is the
value its kind reads back from that configuration (the realism switches: what they turn
on is there). Fast: no run."""

from __future__ import annotations

import math

import pytest

from heli_mj.jobs.study.variables import (
    KINDS,
    Variable,
    apply_values,
    base_value,
    kind_of,
    value_problem,
    variable_names,
)
from heli_mj.settings import RunConfig

BASE = RunConfig.from_dict(
    {"plant": "mujoco", "case": "case3", "design": "integrated", "gains": "corrected"}, "test"
)


def _a_valid_value(name: str) -> float:
    if name.endswith("_periods"):
        return 2.0
    b = base_value(name, BASE)
    return 0.95 * b if math.isfinite(b) and b != 0 else 1.0


@pytest.mark.parametrize("name", variable_names("mujoco"))
def test_a_value_set_by_its_kind_reads_back(name):
    assert sum(k.has(name) for k in KINDS) == 1
    value = _a_valid_value(name)
    assert value_problem(name, value, BASE, ["case3"]) is None
    cfg = apply_values(BASE, {name: value}, [Variable(name, (value,))])
    if name.startswith("realism."):
        assert base_value(name, cfg) == 0.0  # a switch is off in every base
        assert cfg.to_dict() != BASE.to_dict()
    else:
        assert base_value(name, cfg) == pytest.approx(value, rel=1e-12)
    b = base_value(name, BASE)
    if not name.startswith("realism.") and math.isfinite(b):  # 1 x the base value: the base
        relative = apply_values(BASE, {name: 1.0}, [Variable(name, (1.0,), relative=True)])
        assert base_value(name, relative) == b


def test_the_analytic_plant_has_no_mismatch_and_bad_values_say_why():
    assert not [n for n in variable_names("analytic") if n.startswith("mismatch.")]
    with pytest.raises(KeyError):
        kind_of("params")
    assert value_problem("noise_std", -1.0, BASE, ["case3"]) == "noise_std must be >= 0, got -1.0"
    assert "whole numbers" in value_problem("sensor.delay_periods", 1.5, BASE, ["case3"])
    assert "a switch" in value_problem("realism.encoders", 2.0, BASE, ["case3"])
