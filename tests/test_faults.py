"""Tests of heli_mj_controllers.faults: eqs. (2)-(4), eq. (6) and the fault cases of Section 6.

Reference values are computed independently here from the formulas as printed in the paper.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from heli_mj.scenario import RunScenario
from heli_mj.scenario import load_scenario as load_run_scenario
from heli_mj.scenario import resolve_scenario as resolve_run_scenario
from heli_mj_controllers import faults
from heli_mj_controllers.faults import (
    BUILTIN,
    FaultComponent,
    Scenario,
    ScenarioError,
    apply_fault_table,
    builtin_scenario,
    sat,
    sat_scalar,
    satbar,
    satbar_derivative,
    satbar_scalar,
)


def load_scenario(path):
    """The actuator faults of a scenario file (the loader of heli_mj.scenario)."""
    return load_run_scenario(path).faults


def resolve_scenario(name):
    return resolve_run_scenario(name).faults


EXAMPLES = Path(__file__).resolve().parents[1] / "examples" / "scenarios"
U_MAX = 12.0  # V, Section 6
TOL = 1e-12  # V, formula agreement (a few ulps of 10 V signals)


def paper_fa1(t: float) -> float:
    """Front-motor fault of Sections 6.2-6.3 as printed (with the intervals made half-open)."""
    if 0.0 <= t < 10.0:
        return 0.1 * t + 0.08 * t**2
    if 10.0 <= t < 20.0:
        return 2.0 * math.cos(0.5 * math.pi * (t - 10.0)) + 7.0
    return 0.0


def paper_fa2(t: float) -> float:
    """Back-motor fault of Section 6.3 as printed."""
    if 0.0 <= t < 20.0:
        return math.sin(0.5 * t) + 0.5 * math.sin(t)
    return 0.0


TIMES = np.linspace(0.0, 25.0, 25001)  # 1 ms grid, past the end of the faults


# ----------------------------------------------------------------------------- built-ins


@pytest.mark.parametrize("u0", [(0.0, 0.0), (3.5, -2.25)])
def test_builtin_cases_match_printed_formulas(u0: tuple[float, float]) -> None:
    u = np.array(u0)
    cases = {
        "case1": (lambda t: 0.0, lambda t: 0.0),
        "case2": (paper_fa1, lambda t: 0.0),
        "case3": (paper_fa1, paper_fa2),
    }
    assert tuple(cases) == BUILTIN
    for name, (f1, f2) in cases.items():
        scen = builtin_scenario(name)
        got = np.array([scen.fa(t, u) for t in TIMES])
        want = np.array([[f1(t), f2(t)] for t in TIMES])
        np.testing.assert_allclose(got, want, rtol=0.0, atol=TOL, err_msg=name)
        v = np.array([scen.apply(t, u) for t in TIMES])
        np.testing.assert_allclose(v, want + u, rtol=0.0, atol=TOL, err_msg=name)


def test_case2_front_pieces_join_at_10s() -> None:
    scen = builtin_scenario("case2")
    u0 = np.zeros(2)
    # Both printed pieces give 0.1*10 + 0.08*100 = 9 = 2 cos(0) + 7 at t = 10 s.
    assert scen.fa(10.0, u0)[0] == pytest.approx(9.0, abs=TOL)
    for h in (1e-3, 1e-6, 1e-9):
        left = scen.fa(10.0 - h, u0)[0]
        right = scen.fa(10.0 + h, u0)[0]
        # Slopes: 0.1 + 0.16 t = 1.7 V/s on the left, |d/dt 2 cos| <= pi V/s on the right.
        assert abs(left - 9.0) <= 1.7 * h + TOL
        assert abs(right - 9.0) <= math.pi * h + TOL


def test_case_faults_end_at_20s() -> None:
    scen = builtin_scenario("case3")
    assert np.all(scen.fa(20.0, np.zeros(2)) == 0.0)
    assert scen.fa(20.0 - 1e-9, np.zeros(2))[0] == pytest.approx(5.0, abs=1e-6)  # 2cos(5pi)+7


def test_unknown_builtin() -> None:
    with pytest.raises(ScenarioError, match=r"unknown built-in scenario 'case4'"):
        builtin_scenario("case4")


# ----------------------------------------------------------------------------- mixing


def test_loe_plus_drift_mix() -> None:
    scen = Scenario(
        "mix",
        (FaultComponent.loe(0, 0.5, onset=1.0), FaultComponent.drift(0, (1.0,), onset=1.0)),
    )
    for u in (-7.0, 0.0, 3.0, 11.0):
        u0 = np.array([u, u])
        assert scen.apply(0.5, u0).tolist() == [u, u]  # before onset: healthy
        np.testing.assert_allclose(scen.apply(2.0, u0), [0.5 * u + 1.0, u], rtol=0, atol=TOL)
        np.testing.assert_allclose(scen.fa(2.0, u0), [-0.5 * u + 1.0, 0.0], rtol=0, atol=TOL)


def test_loe_factors_multiply_and_additives_sum() -> None:
    scen = Scenario(
        "multi",
        (
            FaultComponent.loe(1, 0.5),
            FaultComponent.loe(1, 0.8, onset=2.0, end=4.0),
            FaultComponent.drift(1, (0.5, 0.25, 0.0, 0.125), onset=1.0),
            FaultComponent.oscillation(1, 2.0, 3.0, phase=0.1, offset=-1.0, onset=0.5),
        ),
    )
    u0 = np.array([1.0, 6.0])
    for t in (0.0, 1.5, 3.0, 5.0):
        theta = 0.5 * (0.8 if 2.0 <= t < 4.0 else 1.0)
        tau_d = t - 1.0
        drift = 0.5 + 0.25 * tau_d + 0.125 * tau_d**3 if t >= 1.0 else 0.0
        osc = 2.0 * math.sin(3.0 * (t - 0.5) + 0.1) - 1.0 if t >= 0.5 else 0.0
        np.testing.assert_allclose(
            scen.apply(t, u0), [1.0, theta * 6.0 + drift + osc], rtol=0, atol=TOL
        )


def test_stuck_overrides_u0() -> None:
    scen = Scenario(
        "stuck",
        (FaultComponent.stuck(1, 2.0, onset=5.0, end=15.0), FaultComponent.loe(1, 0.3)),
    )
    for u in (-12.0, 0.0, 4.0, 30.0):
        u0 = np.array([u, u])
        assert scen.apply(10.0, u0).tolist() == [u, 2.0]
        assert scen.apply(15.0, u0)[1] == pytest.approx(0.3 * u, abs=TOL)  # ended, LOE stays
        assert scen.apply(4.999, u0)[1] == pytest.approx(0.3 * u, abs=TOL)
        assert scen.fa(10.0, u0)[1] == pytest.approx(2.0 - u, abs=TOL)


def test_applied_and_f0_saturate() -> None:
    scen = Scenario("s", (FaultComponent.drift(0, (5.0,)),))
    u0 = np.array([10.0, -14.0])
    np.testing.assert_array_equal(scen.applied(0.0, u0, U_MAX), [12.0, -12.0])
    np.testing.assert_array_equal(scen.f0(0.0, u0, U_MAX), [2.0, 2.0])  # eq. (2)


def test_freq_hz_equals_omega() -> None:
    a = Scenario.from_dict(
        {
            "name": "a",
            "fault": [{"motor": "front", "kind": "oscillation", "amplitude": 1.0, "freq_hz": 0.5}],
        }
    )
    assert a.components[0].omega == pytest.approx(math.pi, rel=1e-15)


# ----------------------------------------------------------------------------- saturation


def test_sat_exact() -> None:
    v = np.array([-20.0, -12.0, -11.99, 0.0, 5.0, 12.0, 12.5])
    np.testing.assert_array_equal(sat(v, U_MAX), [-12, -12, -11.99, 0, 5, 12, 12])
    assert [sat_scalar(x, U_MAX) for x in v] == sat(v, U_MAX).tolist()


@pytest.mark.parametrize("eps0", [0.05, 0.5, 2.0])
def test_satbar_properties(eps0: float) -> None:
    h = 1e-4
    v = np.arange(-20.0, 20.0 + h / 2, h)
    sb = satbar(v, U_MAX, eps0)
    # Independent evaluation of eq. (6) for v >= 0, odd extension.
    a = np.abs(v)
    ref = np.where(
        a <= U_MAX,
        a,
        np.where(a <= U_MAX + eps0, a - (a - U_MAX) ** 2 / (2 * eps0), U_MAX + eps0 / 2),
    )
    np.testing.assert_allclose(sb, np.sign(v) * ref, rtol=0, atol=1e-13)
    assert [satbar_scalar(x, U_MAX, eps0) for x in v[::997]] == sb[::997].tolist()
    # |satbar - sat| <= eps0/2, attained beyond u_max + eps0.
    err = np.abs(sb - sat(v, U_MAX))
    assert err.max() <= eps0 / 2 + 1e-13
    assert err.max() == pytest.approx(eps0 / 2, abs=1e-13)
    # 0 <= slope <= 1 (finite differences; rounding of the difference ~ 4 ulp(20) / h).
    slope = np.diff(sb) / h
    fd_tol = 4 * np.spacing(20.0) / h
    assert slope.min() >= -fd_tol and slope.max() <= 1.0 + fd_tol
    dsb = satbar_derivative(v, U_MAX, eps0)
    assert dsb.min() == 0.0 and dsb.max() == 1.0
    # Analytic derivative vs central difference (error <= h / (2 eps0) near the joins).
    central = (satbar(v + h, U_MAX, eps0) - satbar(v - h, U_MAX, eps0)) / (2 * h)
    np.testing.assert_allclose(central, dsb, rtol=0, atol=h / (2 * eps0) + fd_tol)


def test_saturations_and_the_fault_table_compute_in_float64() -> None:
    """Plumbing: sat, satbar, satbar_derivative and Scenario.apply / fa / f0 take float32
    (or integer) input and compute in float64: a float64 result equal, bit for bit, to that
    of the float64 copy of the same numbers (float32 arithmetic would round the blend of
    eq. (6), the LOE factor and the drift at ~1e-7)."""
    v32 = np.array([-20.0, -12.3, -12.1, 0.3, 11.9, 12.2, 12.45, 13.0], dtype=np.float32)
    for fn, args in ((sat, ()), (satbar, (0.5,)), (satbar_derivative, (0.5,))):
        for given in (v32, [-20, 0, 5, 13]):
            got = fn(given, U_MAX, *args)
            assert got.dtype == np.float64, fn.__name__
            np.testing.assert_array_equal(got, fn(np.asarray(given, np.float64), U_MAX, *args))
    scen = Scenario("mixed", (FaultComponent.loe(0, 0.3), FaultComponent.drift(1, (0.1, 0.7))))
    u32 = np.array([1.1, -2.3], dtype=np.float32)
    u64 = u32.astype(np.float64)
    for method, extra in (
        (scen.apply, ()),
        (scen.fa, ()),
        (scen.f0, (U_MAX,)),
        (scen.applied, (U_MAX,)),
    ):
        got = method(1.3, u32, *extra)
        assert got.dtype == np.float64
        np.testing.assert_array_equal(got, method(1.3, u64, *extra))
    np.testing.assert_allclose(
        scen.apply(1.3, u64), [0.3 * u64[0], u64[1] + 0.1 + 0.7 * 1.3], rtol=0, atol=1e-15
    )


def _one_sided_slopes(f, b: float, h: float) -> tuple[float, float]:
    return (f(b) - f(b - h)) / h, (f(b + h) - f(b)) / h


@pytest.mark.parametrize("eps0", [0.1, 1.0])
def test_satbar_c1_at_joins(eps0: float) -> None:
    h = 1e-6
    f = lambda x: satbar_scalar(x, U_MAX, eps0)  # noqa: E731
    # Second derivative is at most 1/eps0, so each one-sided difference is within
    # h / (2 eps0) of the derivative; rounding adds about 4 ulp(b) / h.
    for b in (U_MAX, U_MAX + eps0, -U_MAX, -(U_MAX + eps0)):
        fd_tol = h / eps0 + 4 * np.spacing(abs(b)) / h
        # Value: both neighbouring pieces of eq. (6), written out here, agree at b.
        s = math.copysign(1.0, b)
        blend = b - (b - U_MAX * s) ** 2 * s / (2 * eps0)
        outer = (U_MAX + eps0 / 2) * s
        inner_or_outer = b if abs(b) == U_MAX else outer
        assert blend == pytest.approx(inner_or_outer, abs=1e-14)
        assert abs(f(b + h) - f(b - h)) <= 2 * h + fd_tol * h
        left, right = _one_sided_slopes(f, b, h)
        assert abs(left - right) <= fd_tol, (b, left, right)
    # The same check catches the kink of the exact saturation.
    left, right = _one_sided_slopes(lambda x: sat_scalar(x, U_MAX), U_MAX, h)
    assert abs(left - right) == pytest.approx(1.0, abs=1e-6)


# ----------------------------------------------------------------------------- fault table


def _random_scenario(rng: np.random.Generator, k: int) -> Scenario:
    comps = []
    for _ in range(k):
        motor = int(rng.integers(2))
        kind = faults.KINDS[int(rng.integers(4))]
        onset = float(rng.uniform(0, 5))
        end = float(onset + rng.uniform(0.1, 10)) if rng.random() < 0.7 else math.inf
        if kind == "drift":
            c = FaultComponent.drift(
                motor, tuple(rng.normal(size=int(rng.integers(1, 5)))), onset, end
            )
        elif kind == "oscillation":
            c = FaultComponent.oscillation(motor, *rng.normal(size=4), onset=onset, end=end)
        elif kind == "stuck":
            c = FaultComponent.stuck(motor, float(rng.normal()), onset, end)
        else:
            c = FaultComponent.loe(motor, float(rng.uniform()), onset, end)
        comps.append(c)
    return Scenario("random", tuple(comps))


def _reference_apply(scen: Scenario, t: float, u0: np.ndarray) -> np.ndarray:
    """Independent straightforward evaluation of v = theta u0 + a."""
    v = np.zeros(2)
    for i in range(2):
        active = [c for c in scen.components if c.motor == i and c.onset <= t < c.end]
        theta = math.prod(c.effectiveness for c in active if c.kind == "loe")
        if any(c.kind == "stuck" for c in active):
            theta = 0.0
        a = 0.0
        for c in active:
            tau = t - c.onset
            if c.kind == "drift":
                a += sum(cj * tau**j for j, cj in enumerate(c.coeffs))
            elif c.kind == "oscillation":
                a += c.amplitude * math.sin(c.omega * tau + c.phase) + c.offset
            elif c.kind == "stuck":
                a += c.value
        v[i] = theta * u0[i] + a
    return v


def test_to_array_layout() -> None:
    table = builtin_scenario("case3").to_array()
    assert table.shape == (4, 8) and table.dtype == np.float64
    np.testing.assert_array_equal(table[0], [0, faults.DRIFT, 0, 10, 0, 0.1, 0.08, 0])
    np.testing.assert_array_equal(
        table[1], [0, faults.OSCILLATION, 10, 20, 2, 0.5 * math.pi, 0.5 * math.pi, 7]
    )
    np.testing.assert_array_equal(table[3], [1, faults.OSCILLATION, 0, 20, 0.5, 1, 0, 0])
    s = Scenario("s", (FaultComponent.stuck(1, 2.0, 5.0), FaultComponent.loe(0, 0.25)))
    np.testing.assert_array_equal(
        s.to_array(),
        [[1, faults.STUCK, 5, np.inf, 2, 0, 0, 0], [0, faults.LOE, 0, np.inf, 0.25, 0, 0, 0]],
    )
    assert builtin_scenario("case1").to_array().shape == (0, 8)
    table[0, 0] = 1.0  # a copy: the scenario is unchanged
    assert builtin_scenario("case3").to_array()[0, 0] == 0.0


def test_apply_fault_table_bit_for_bit_python_and_numba() -> None:
    python = apply_fault_table.py_func  # the same source, run as Python
    jitted = apply_fault_table
    rng = np.random.default_rng(1)
    scens = [builtin_scenario(n) for n in BUILTIN] + [_random_scenario(rng, 6) for _ in range(8)]
    for scen in scens:
        table = scen.to_array()
        for t in rng.uniform(0, 25, 50).tolist() + [0.0, 10.0, 20.0]:
            u0 = rng.normal(scale=8, size=2)
            v = scen.apply(t, u0)
            assert v.shape == (2,) and v.dtype == np.float64
            np.testing.assert_array_equal(python(table, t, u0), v)
            np.testing.assert_array_equal(jitted(table, t, u0), v)
            np.testing.assert_allclose(v, _reference_apply(scen, t, u0), rtol=1e-13, atol=TOL)


# ----------------------------------------------------------------------------- scaled/shifted


def test_scaled() -> None:
    scen = Scenario(
        "s",
        (
            FaultComponent.drift(0, (1.0, 2.0)),
            FaultComponent.oscillation(0, 2.0, 1.0, phase=0.3, offset=1.0),
            FaultComponent.stuck(1, 3.0, 1.0, 2.0),
            FaultComponent.loe(1, 0.8),
        ),
    )
    half = scen.scaled(0.5)
    assert half.components[0].coeffs == (0.5, 1.0)
    c = half.components[1]
    assert (c.amplitude, c.omega, c.phase, c.offset) == (1.0, 1.0, 0.3, 0.5)
    assert half.components[2].value == 1.5
    assert half.components[3].effectiveness == pytest.approx(0.9, abs=1e-15)
    assert scen.scaled(10.0).components[3].effectiveness == 0.0  # loss 2.0 clipped to 1
    u0 = np.array([4.0, 4.0])
    # Additive part scales linearly when no LOE/stuck is involved (front motor).
    for t in (0.0, 0.7, 3.0):
        np.testing.assert_allclose(half.fa(t, u0)[0], 0.5 * scen.fa(t, u0)[0], rtol=0, atol=TOL)
    assert scen.scaled(1.0) == scen
    zero = scen.scaled(0.0)
    assert zero.fa(0.5, u0).tolist() == [0.0, 0.0]
    with pytest.raises(ValueError, match="scale factor"):
        scen.scaled(-1.0)


def test_shifted() -> None:
    scen = builtin_scenario("case3")
    later = scen.shifted(2.5)
    assert later.components[1].onset == 12.5 and later.components[1].end == 22.5
    u0 = np.array([1.0, -1.0])
    for t in np.linspace(0, 25, 251):
        want = scen.apply(t - 2.5, u0) if t >= 2.5 else u0
        np.testing.assert_allclose(later.apply(t, u0), want, rtol=0, atol=TOL)
    assert (
        Scenario("x", (FaultComponent.loe(0, 0.5, 1.0),)).shifted(3.0).components[0].end == math.inf
    )
    with pytest.raises(ValueError, match="below 0"):
        scen.shifted(-1.0)


# ----------------------------------------------------------------------------- TOML


@pytest.mark.parametrize("name", BUILTIN)
def test_toml_round_trip_builtin(name: str, tmp_path: Path) -> None:
    scen = builtin_scenario(name)
    path = tmp_path / "resolved.toml"
    path.write_text(RunScenario(scen).to_toml())
    back = load_scenario(path)
    assert back == scen
    np.testing.assert_array_equal(back.to_array(), scen.to_array())
    assert Scenario.from_dict(scen.to_dict()) == scen
    assert resolve_scenario(str(path)) == scen
    assert resolve_scenario(name) == scen


def test_toml_round_trip_random_and_strings(tmp_path: Path) -> None:
    rng = np.random.default_rng(7)
    scen = _random_scenario(rng, 10)
    scen = Scenario('we"ird\\ name é', scen.components, "line1\nline2\t\x7f")
    path = tmp_path / "r.toml"
    path.write_text(RunScenario(scen).to_toml(), encoding="utf-8")
    assert load_scenario(path) == scen


@pytest.mark.parametrize("path", sorted(EXAMPLES.glob("*.toml")), ids=lambda p: p.name)
def test_examples_load(path: Path, tmp_path: Path) -> None:
    run = resolve_run_scenario(str(path))
    # each example sets something: actuator faults, sensor faults or a reference to track
    assert run.faults.components or run.sensor_faults or run.reference is not None
    again = tmp_path / path.name
    again.write_text(run.to_toml(), encoding="utf-8")
    assert load_run_scenario(again) == run


def test_example_stuck_back_values() -> None:
    scen = load_scenario(EXAMPLES / "stuck-back.toml")
    u0 = np.array([3.0, 4.0])
    assert scen.apply(4.0, u0).tolist() == [3.0, 4.0]
    assert scen.apply(5.0, u0).tolist() == [3.0, 2.0]
    assert scen.apply(15.0, u0).tolist() == [3.0, 4.0]


def test_no_fault_is_valid(tmp_path: Path) -> None:
    path = tmp_path / "ok.toml"
    path.write_text('name = "healthy"\n')
    scen = load_scenario(path)
    assert scen.components == () and scen.description == ""
    assert scen.apply(3.0, np.array([1.0, 2.0])).tolist() == [1.0, 2.0]


GOOD = '[[fault]]\nmotor = "front"\nkind = "stuck"\nvalue = 1.0\n'

BAD_TOML = {
    "unknown_top_key": (
        'name = "x"\ncolour = 1\n',
        r"colour: unknown key \(allowed: name, description, fault, sensor_fault, reference\)",
    ),
    "unknown_fault_key": (
        'name = "x"\n' + GOOD + "amplitude = 2.0\n",
        r"fault\[1\]\.amplitude:\ unknown\ key\ \(allowed:\ motor,\ onset,\ end,\ kind,\ value\)",
    ),
    "missing_name": (GOOD, r"name:\ required"),
    "empty_name": ('name = "  "\n', r"name:\ must\ be\ a\ non\-empty\ string"),
    "control_character_in_name": ('name = "a\\u001b[31mred"\n', r"name:\ must\ be\ printable"),
    "missing_motor": (
        'name = "x"\n[[fault]]\nkind = "stuck"\nvalue = 1.0\n',
        r"fault\[1\]\.motor:\ required",
    ),
    "missing_value": (
        'name = "x"\n[[fault]]\nmotor = "back"\nkind = "stuck"\n',
        r"fault\[1\]\.value:\ required",
    ),
    "bad_motor_int": (
        'name = "x"\n[[fault]]\nmotor = 0\nkind = "stuck"\nvalue = 1.0\n',
        r"fault\[1\]\.motor:\ must\ be\ one\ of\ 'front'\ or\ 'back',\ got\ 0",
    ),
    "bad_motor_name": (
        'name = "x"\n[[fault]]\nmotor = "left"\nkind = "stuck"\nvalue = 1.0\n',
        r"fault\[1\]\.motor:\ must\ be\ one\ of\ 'front'\ or\ 'back',\ got\ the\ string\ 'left'",
    ),
    "unknown_kind": (
        'name = "x"\n[[fault]]\nmotor = "back"\nkind = "bias"\n',
        r"fault\[1\]\.kind:\ must\ be\ one\ of\ 'drift',\ 'oscillation',\ 'stuck',\ 'loe',\ got\ 'bias'",
    ),
    "bool_is_not_number": (
        'name = "x"\n' + GOOD.replace("1.0", "true"),
        r"fault\[1\]\.value:\ must\ be\ a\ number,\ got\ true\ \(a\ boolean\)",
    ),
    "string_is_not_number": (
        'name = "x"\n' + GOOD + 'onset = "5"\n',
        r"fault\[1\]\.onset:\ must\ be\ a\ number,\ got\ the\ string\ '5'",
    ),
    "negative_onset": (
        'name = "x"\n' + GOOD + "onset = -1.0\n",
        r"fault\[1\]\.onset:\ must\ be\ >=\ 0\ s,\ got\ \-1\.0",
    ),
    "end_before_onset": (
        'name = "x"\n' + GOOD + '[[fault]]\nmotor = "back"\nkind = "loe"\n'
        "effectiveness = 0.5\nonset = 3.0\nend = 3.0\n",
        r"fault\[2\]\.end:\ must\ be\ >\ onset\ \(3\.0\ s\),\ got\ 3\.0",
    ),
    "nan": (
        'name = "x"\n' + GOOD.replace("1.0", "nan"),
        r"fault\[1\]\.value:\ must\ be\ a\ finite\ number,\ got\ nan",
    ),
    "inf_value": (
        'name = "x"\n' + GOOD.replace("1.0", "inf"),
        r"fault\[1\]\.value:\ must\ be\ a\ finite\ number,\ got\ inf",
    ),
    "effectiveness_range": (
        'name = "x"\n[[fault]]\nmotor = "back"\nkind = "loe"\neffectiveness = 1.5\n',
        r"fault\[1\]\.effectiveness:\ must\ be\ in\ \[0,\ 1\],\ got\ 1\.5",
    ),
    "omega_and_freq": (
        'name = "x"\n[[fault]]\nmotor = "back"\nkind = "oscillation"\namplitude = 1.0\n'
        "omega = 1.0\nfreq_hz = 1.0\n",
        r"fault\[1\]\.omega:\ give\ exactly\ one\ of\ 'omega'\ \[rad/s\]\ and\ 'freq_hz'\ \[Hz\]",
    ),
    "neither_omega_nor_freq": (
        'name = "x"\n[[fault]]\nmotor = "back"\nkind = "oscillation"\namplitude = 1.0\n',
        r"fault\[1\]\.omega:\ give\ exactly\ one\ of\ 'omega'\ \[rad/s\]\ and\ 'freq_hz'\ \[Hz\]",
    ),
    "coeffs_empty": (
        'name = "x"\n[[fault]]\nmotor = "front"\nkind = "drift"\ncoeffs = []\n',
        r"fault\[1\]\.coeffs:\ needs\ 1\ to\ 4\ coefficients,\ got\ 0",
    ),
    "coeffs_too_long": (
        'name = "x"\n[[fault]]\nmotor = "front"\nkind = "drift"\ncoeffs = [1, 2, 3, 4, 5]\n',
        r"fault\[1\]\.coeffs:\ needs\ 1\ to\ 4\ coefficients,\ got\ 5",
    ),
    "coeffs_not_numbers": (
        'name = "x"\n[[fault]]\nmotor = "front"\nkind = "drift"\ncoeffs = [1, "a"]\n',
        r"fault\[1\]\.coeffs\[2\]:\ must\ be\ a\ number,\ got\ the\ string\ 'a'",
    ),
    "syntax_error": ('name = "x"\n[[fault]\n', r"TOML syntax error: .*line 2"),
}


@pytest.mark.parametrize("case", list(BAD_TOML), ids=list(BAD_TOML))
def test_bad_toml(case: str, tmp_path: Path) -> None:
    text, pattern = BAD_TOML[case]
    path = tmp_path / f"{case}.toml"
    path.write_text(text)
    with pytest.raises(ScenarioError, match=re.escape(str(path)) + ": .*" + pattern) as info:
        load_scenario(path)
    assert "\n" not in str(info.value)


def test_missing_file(tmp_path: Path) -> None:
    path = tmp_path / "nope.toml"
    with pytest.raises(ScenarioError, match=re.escape(f"{path}: scenario file not found")):
        resolve_scenario(str(path))


def test_resolve_unknown_name() -> None:
    with pytest.raises(ScenarioError, match=r"unknown scenario 'case9': not a built-in"):
        resolve_scenario("case9")


def test_component_validation() -> None:
    with pytest.raises(ScenarioError, match=r"FaultComponent.end: must be > onset"):
        FaultComponent.stuck(0, 1.0, onset=2.0, end=1.0)
    with pytest.raises(ScenarioError, match=r"FaultComponent.motor"):
        FaultComponent.loe(2, 0.5)
    with pytest.raises(ScenarioError, match=r"FaultComponent.effectiveness"):
        FaultComponent.loe(0, -0.1)
    with pytest.raises(ScenarioError, match=r"Scenario.name"):
        Scenario("")


# ----------------------------------------------------------------------------- edges


def test_satbar_with_a_limit_below_one_volt() -> None:
    """Eq. (6) for u_max = 0.5 V, eps0 = 0.2 V (the sign of v, not v > 1, picks the side),
    against the same independent evaluation as above; and no floating-point warning at
    v = 0, where sign(v) = 0."""
    import warnings

    u_max, eps0 = 0.5, 0.2
    v = np.linspace(-1.0, 1.0, 2001)
    a = np.abs(v)
    ref = np.sign(v) * np.where(
        a <= u_max,
        a,
        np.where(a <= u_max + eps0, a - (a - u_max) ** 2 / (2 * eps0), u_max + eps0 / 2),
    )
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        np.testing.assert_allclose(satbar(v, u_max, eps0), ref, rtol=0, atol=1e-15)
        np.testing.assert_allclose(
            [satbar_scalar(x, u_max, eps0) for x in v], ref, rtol=0, atol=1e-15
        )
        np.testing.assert_allclose(
            satbar_derivative(v, u_max, eps0),
            np.clip(1 - (a - u_max) / eps0, 0, 1),
            rtol=0,
            atol=1e-15,
        )


def test_component_defaults_and_scaled_oscillation() -> None:
    """A component without onset/end is active from t = 0 for ever; scaling an oscillation
    scales amplitude and offset (factor 3, offset 2 V -> 6 V)."""
    for c in (
        FaultComponent.stuck(0, 3.0),
        FaultComponent.loe(1, 0.5),
        FaultComponent.drift(0, (1.0,)),
        FaultComponent.oscillation(1, 1.0, 2.0),
    ):
        assert (c.onset, c.end) == (0.0, math.inf)
    assert Scenario("s", (FaultComponent.stuck(0, 3.0),)).apply(0.0, np.array([1.0, 1.0]))[0] == 3.0
    c = FaultComponent.oscillation(0, 1.5, 2.0, phase=0.1, offset=2.0).scaled(3.0)
    assert (c.amplitude, c.omega, c.phase, c.offset) == (4.5, 2.0, 0.1, 6.0)


def test_scaled_and_shifted_refuse_what_is_not_a_number() -> None:
    scen = builtin_scenario("case2")
    for bad in (True, math.nan, math.inf):
        with pytest.raises(
            ValueError, match=re.escape(f"scale factor must be a finite number >= 0, got {bad!r}")
        ):
            scen.scaled(bad)
        with pytest.raises(
            ValueError, match=re.escape(f"time shift must be a finite number, got {bad!r}")
        ):
            scen.shifted(bad)
    # an onset may be moved to exactly 0 s, not below
    late = Scenario("late", (FaultComponent.stuck(0, 1.0, onset=2.0),))
    assert late.shifted(-2.0).components[0].onset == 0.0
    with pytest.raises(ValueError, match=re.escape("shift by -2.5 s moves onset 2.0 s below 0")):
        late.shifted(-2.5)


def test_from_dict_errors_are_one_line_naming_source_and_field() -> None:
    bad = {"name": "x", "fault": [{"motor": "left", "kind": "stuck", "value": 1.0}]}
    msg = "fault[1].motor: must be one of 'front' or 'back', got the string 'left'"
    with pytest.raises(ScenarioError, match="^" + re.escape(f"s.toml: {msg}") + "$"):
        Scenario.from_dict(bad, source="s.toml")
    with pytest.raises(ScenarioError, match="^" + re.escape(f"<dict>: {msg}") + "$"):
        Scenario.from_dict(bad)


def test_components_hold_the_validated_values() -> None:
    """A component re-reads its fields as the [[fault]] table they make: numbers become
    Python floats (motor an int), and what a file could not hold is refused (a boolean or a
    string for a number, an end of -inf or NaN), with the field named."""
    c = FaultComponent(
        np.int64(1), "oscillation", 1, 5, amplitude=2, omega=np.float32(3.0), phase=0, offset=1
    )
    for name in ("onset", "end", "amplitude", "omega", "phase", "offset"):
        assert type(getattr(c, name)) is float, name
    assert type(c.motor) is int and (c.onset, c.end, c.amplitude, c.omega) == (1.0, 5.0, 2.0, 3.0)
    assert [type(x) for x in FaultComponent.drift(0, (1, 2)).coeffs] == [float, float]
    assert type(FaultComponent.stuck(0, 3).value) is float
    assert type(FaultComponent.loe(0, 1).effectiveness) is float
    for bad in (True, "1"):
        with pytest.raises(ScenarioError, match=r"^FaultComponent\.onset: "):
            FaultComponent.stuck(0, 1.0, onset=bad)
    for end in (-math.inf, math.nan):
        with pytest.raises(
            ScenarioError,
            match="^"
            + re.escape(f"FaultComponent.end: must be a number of seconds or inf, got {end!r}")
            + "$",
        ):
            FaultComponent.stuck(0, 1.0, end=end)
    with pytest.raises(
        ScenarioError,
        match="^" + re.escape("FaultComponent.end: must be > onset (2.0 s), got 1.0") + "$",
    ):
        FaultComponent.stuck(0, 1.0, onset=2.0, end=1.0)
    assert "end" not in FaultComponent.stuck(0, 1.0).to_dict()
    assert FaultComponent.stuck(0, 1.0, end=3.0).to_dict()["end"] == 3.0


def test_scenario_checks_its_parts() -> None:
    c = FaultComponent.stuck(0, 1.0)
    s = Scenario("s", [c])  # type: ignore[arg-type]
    assert s.components == (c,) and isinstance(s.components, tuple)
    with pytest.raises(ScenarioError, match=r"^Scenario\.description: must be a string, got 3$"):
        Scenario("s", (), 3)  # type: ignore[arg-type]
    with pytest.raises(
        ScenarioError, match=r"^Scenario\.components\[1\]: must be a FaultComponent$"
    ):
        Scenario("s", (c, 1))  # type: ignore[arg-type]


def test_fault_table_rows_it_cannot_read_are_skipped_not_the_rest() -> None:
    """A row with a motor other than 0/1 or an unknown kind code is ignored, and the rows
    after it still apply (closed form: v = 0.5 u0 + 2 on the front motor, 5 V at u0 = 6 V)."""
    table = np.array(
        [
            [2, faults.STUCK, 0, np.inf, 9.0, 0, 0, 0],
            [0, 7, 0, np.inf, 9.0, 0, 0, 0],
            [0, faults.LOE, 0, np.inf, 0.5, 0, 0, 0],
            [0, faults.DRIFT, 0, np.inf, 2.0, 0, 0, 0],
        ],
        dtype=float,
    )
    u0 = np.array([6.0, 3.0])
    np.testing.assert_array_equal(apply_fault_table(table, 1.0, u0), [5.0, 3.0])
    np.testing.assert_array_equal(apply_fault_table(table[[1, 0, 2, 3]], 1.0, u0), [5.0, 3.0])


def test_builtin_names_descriptions_and_the_unknown_one() -> None:
    for name, section in zip(BUILTIN, ("6.1", "6.2", "6.3"), strict=True):
        scen = builtin_scenario(name)
        assert scen.name == name and scen.description.startswith(f"Section {section}: ")
    assert builtin_scenario("case1").description == "Section 6.1: fault-free"
    with pytest.raises(
        ScenarioError,
        match="^"
        + re.escape("unknown built-in scenario 'case9' (known: case1, case2, case3)")
        + "$",
    ):
        builtin_scenario("case9")
