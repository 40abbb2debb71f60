"""A motor's voltage-to-thrust map given as a measured table (a rig file's
``[thrust_table]``, :class:`heli_mj.actuation.thrust_map.ThrustTable`): the interpolation
against NumPy's and the straight lines beyond the ends, the table against the closed-form C1
map it samples (the interpolation error bound of linear interpolation), on both plants of
the trento rig, the rig file's one-line errors and its record, and what a controller is told
of the map (:class:`heli_mj.loop.rig_info.ThrustMap`)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from heli_mj.actuation.thrust_map import MAX_TABLE_POINTS, ThrustTable, equivalent_voltage
from heli_mj.cli import main
from heli_mj.jobs.experiment import RunConfig, run_experiment
from heli_mj.plants.presets import PRESETS, get_preset
from heli_mj.plants.rigfile import RigFileError, flattened_text, load_preset

TRENTO = PRESETS["trento"].mismatch_defaults()
KNEE, KNEE_R, RATIO = (
    TRENTO["thrust_knee_V"],
    TRENTO["thrust_knee_reverse_V"],
    TRENTO["thrust_reverse_ratio"],
)


def _c1(v):
    return float(equivalent_voltage(float(v), KNEE, KNEE_R, RATIO))


def _rig(tmp_path, table_lines, base="trento", name="lab", extra=""):
    path = tmp_path / f"{name}.toml"
    path.write_text(
        f'# heli-mj rig file (docs/rigs.md)\nname = "{name}"\nbase = "{base}"\n'
        + extra
        + "[thrust_table]\n"
        + table_lines
    )
    return str(path)


def _column(values):
    return "[" + ", ".join(repr(float(v)) for v in values) + "]"


def test_interpolation_is_numpys_inside_and_the_end_segments_beyond():
    """Independent truth: ``np.interp`` between the points; beyond them the straight line
    through the two end points, written here."""
    v = (-10.0, -3.0, 0.0, 1.5, 4.0, 9.0)
    q = (-2.0, -0.4, 0.0, 0.6, 3.1, 8.5)
    table = ThrustTable(v, q)
    for x in np.linspace(-10.0, 9.0, 77):
        assert table.equivalent_voltage(x) == pytest.approx(np.interp(x, v, q), abs=1e-12)
    lo = q[0] + (-14.0 - v[0]) * (q[1] - q[0]) / (v[1] - v[0])
    hi = q[-1] + (12.0 - v[-1]) * (q[-1] - q[-2]) / (v[-1] - v[-2])
    assert table.equivalent_voltage(-14.0) == pytest.approx(lo, abs=1e-12)
    assert table.equivalent_voltage(12.0) == pytest.approx(hi, abs=1e-12)


@pytest.mark.parametrize(
    ("v", "q", "says"),
    [
        ((0.0,), (0.0,), "1 points; expected 2 to 64"),
        ((0.0, 1.0), (0.0,), "voltage_V has 2 points and the thrust column 1"),
        ((0.0, 1.0, 1.0), (0.0, 1.0, 2.0), "voltage_V[2] = 1.0 does not exceed"),
        ((0.0, float("nan")), (0.0, 1.0), "voltage_V[1]: expected a finite number"),
        (tuple(range(MAX_TABLE_POINTS + 1)), tuple(range(MAX_TABLE_POINTS + 1)), "65 points"),
    ],
)
def test_a_bad_table_is_one_line(v, q, says):
    with pytest.raises(ValueError, match=None) as exc:
        ThrustTable(tuple(map(float, v)), tuple(map(float, q)))
    assert says in str(exc.value) and "\n" not in str(exc.value)


def test_the_mujoco_rigs_motors_push_with_the_tables_thrust(tmp_path):
    """MuJoCo's actuator force, after a few periods at constant volts, against the thrust
    ``np.interp`` gives from the table (in N), and on the trento rig itself against the
    C1 formula: the table replaces the base rig's map."""
    from heli_mj.plants.mujoco_rig import MujocoPlant

    v_pts, f_pts = [-12.0, -1.0, 0.0, 0.5, 2.0, 12.0], [-0.6, -0.05, 0.0, 0.01, 0.2, 1.6]
    rig = _rig(tmp_path, f"voltage_V = {_column(v_pts)}\nthrust_N = {_column(f_pts)}\n")
    for name in ("trento", rig):
        preset = get_preset(name)
        plant = MujocoPlant(preset.params, preset=preset, dt_control=1e-3)
        plant.reset(np.zeros(6))
        for volts in ((0.7, -0.4), (3.0, -5.0)):
            for k in range(5):
                plant.step(k * 1e-3, np.array(volts))
            force = plant.extras()["actuator_force"]
            if name == "trento":
                want = [preset.params.K_f * _c1(v) for v in volts]
            else:
                want = np.interp(volts, v_pts, f_pts)
            assert force == pytest.approx(want, rel=1e-12, abs=1e-15), (name, volts)


def test_a_fine_table_of_the_c1_map_flies_the_trento_control_model_as_the_c1_map_does(tmp_path):
    """The table samples the closed-form C1 map every 0.4 V over the command range (61
    points). Linear interpolation of a function with ``|q''| <= 1 / v_k`` errs by at most
    ``h^2 / (8 v_k)`` = 0.02 V here (``r / v_r`` < ``1 / v_k`` in reverse). On the trento
    rig's analytic plant (the benchmark's control model, eq. 5) the FE/FTC design's run on
    the table then stays within a hundredth of a degree of its run on the C1 map, and it is
    not equal (the table is a different map). (On the MuJoCo rig this run reaches the pitch
    stop, where the two runs part; the MuJoCo plant's map is checked directly above.)"""
    grid = np.linspace(-12.0, 12.0, 61)
    q = [_c1(v) for v in grid]
    table = ThrustTable(tuple(grid), tuple(q))
    bound = 0.4**2 / (8 * min(KNEE, KNEE_R / RATIO))
    for x in np.linspace(-12.0, 12.0, 1001):
        assert abs(table.equivalent_voltage(x) - _c1(x)) <= bound + 1e-12
    rig = _rig(tmp_path, f"voltage_V = {_column(grid)}\nequivalent_V = {_column(q)}\n")
    cfg = dict(
        plant="analytic",
        gains="corrected-trento",
        case="case1",
        duration=4.0,
        disturbance_scale=0.0,
    )
    a = run_experiment(RunConfig(rig="trento", **cfg)).trajectory
    b = run_experiment(RunConfig(rig=rig, **cfg)).trajectory
    diff = np.degrees(np.max(np.abs(a.x[:, :2] - b.x[:, :2])))
    assert 0.0 < diff < 0.01, diff


def test_a_run_on_a_table_rig_records_the_table_for_its_replay(tmp_path):
    rig = _rig(tmp_path, "voltage_V = [-12.0, 0.0, 12.0]\nthrust_N = [-0.3, 0.0, 1.5]\n")
    out = tmp_path / "run"
    args = ["run", "--rig", rig, "--gains", "corrected-trento", "--duration", "0.5"]
    args += ["--no-video", "--no-plots", "--no-overlay-run", "--no-mcap", "--out", str(out)]
    assert main(args) == 0
    flat = (out / "rig.toml").read_text()
    assert "[thrust_table]" in flat
    assert load_preset(str(out / "rig.toml")).thrust_table == load_preset(rig).thrust_table


def test_a_two_point_linear_table_is_the_linear_map_on_the_paper_rig(tmp_path):
    """``q(v) = v`` as a table of two points: the same run as the paper rig's own linear map,
    to rounding (the interpolation's one multiply and divide per period)."""
    rig = _rig(tmp_path, "voltage_V = [-24.0, 24.0]\nequivalent_V = [-24.0, 24.0]\n", "paper")
    cfg = dict(plant="mujoco", case="case3", duration=3.0)
    a = run_experiment(RunConfig(rig="paper", **cfg)).trajectory
    b = run_experiment(RunConfig(rig=rig, **cfg)).trajectory
    assert np.max(np.abs(a.x - b.x)) < 1e-9


def test_thrust_in_newtons_is_divided_by_the_rigs_K_f_and_the_record_replays(tmp_path):
    rig = _rig(
        tmp_path,
        "voltage_V = [-12.0, 0.0, 12.0]\nthrust_N = [-0.3, 0.0, 1.5]\n",
        extra="[set]\nK_f = 0.15\n",
    )
    table = load_preset(rig).thrust_table
    assert table is not None
    assert table.equivalent_V == pytest.approx((-0.3 / 0.15, 0.0, 1.5 / 0.15), rel=1e-15)
    back = tmp_path / "flat.toml"
    back.write_text(flattened_text(rig))
    assert load_preset(str(back)).thrust_table == table
    child = tmp_path / "child.toml"
    child.write_text(f'name = "child"\nbase = "{rig}"\n[set]\nelev_damping = 0.06\n')
    assert load_preset(str(child)).thrust_table == ThrustTable(
        (-12.0, 0.0, 12.0), (-0.3 / 0.15, 0.0, 1.5 / 0.15)
    )


@pytest.mark.parametrize(
    ("lines", "extra", "says"),
    [
        ("voltage_V = [0.0, 1.0]\n", "", "thrust_table: expected one column beside voltage_V"),
        (
            "voltage_V = [0.0, 1.0]\nthrust_N = [0.0, 1.0]\nequivalent_V = [0.0, 1.0]\n",
            "",
            "not both",
        ),
        ("voltage_V = [1.0, 0.0]\nequivalent_V = [0.0, 1.0]\n", "", "strictly increasing"),
        ('voltage_V = [0.0, "a"]\nequivalent_V = [0.0, 1.0]\n', "", "voltage_V"),
        ("voltage_V = [0.0, 1.0]\nthrust = [0.0, 1.0]\n", "", "thrust"),
        (
            "voltage_V = [0.0, 1.0]\nequivalent_V = [0.0, 1.0]\n",
            "[set]\nthrust_knee_V = 0.8\n",
            "set.thrust_knee_V: shapes the C1 thrust map",
        ),
    ],
)
def test_a_bad_thrust_table_in_a_rig_file_is_one_line_and_exit_2(
    tmp_path, capsys, lines, extra, says
):
    rig = _rig(tmp_path, lines, extra=extra)
    with pytest.raises(RigFileError) as exc:
        get_preset(rig)
    assert says in str(exc.value) and "\n" not in str(exc.value)
    code = main(["run", "--rig", rig, "--no-video", "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and says in err[0]


def test_a_run_that_sets_a_knee_on_a_table_rig_is_refused(tmp_path, capsys):
    rig = _rig(tmp_path, "voltage_V = [-12.0, 12.0]\nequivalent_V = [-12.0, 12.0]\n")
    code = main(
        [
            "run",
            "--rig",
            rig,
            "--set",
            "thrust_knee_V=0.5",
            "--no-video",
            "--out",
            str(tmp_path / "o"),
        ]
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "thrust map is a table" in err[0]


def test_a_controller_is_told_the_rigs_own_map():
    """What a factory's ``rig`` says of the thrust, against the C1 formula written here
    (``q = v^2 / (2 v_k)`` below the knee, ``v - v_k / 2`` above, reverse alike with ``r``)."""
    from heli_mj.loop.rig_info import describe_rig

    params = PRESETS["trento"].params
    info = describe_rig("trento", params, 1e-3)
    assert info.thrust.kind == "c1"
    K = params.K_f
    assert info.thrust.thrust_N(0.5 * KNEE) == pytest.approx(K * (0.5 * KNEE) ** 2 / (2 * KNEE))
    assert info.thrust.thrust_N(5.0) == pytest.approx(K * (5.0 - KNEE / 2))
    assert info.thrust.thrust_N(-3.0) == pytest.approx(K * RATIO * (-3.0 + KNEE_R / 2))
    assert describe_rig("paper", PRESETS["paper"].params, 1e-3).thrust.kind == "linear"
    assert info.friction_Nm == (0.0, 0.0, 0.0) or all(f >= 0 for f in info.friction_Nm)
    assert info.damping_Nms_per_rad == (0.05, 0.0031, 0.25)


def test_a_controller_on_a_table_rig_is_told_the_table(tmp_path):
    from heli_mj.loop.rig_info import describe_rig

    rig = _rig(tmp_path, "voltage_V = [-12.0, 0.0, 12.0]\nthrust_N = [-0.3, 0.0, 1.5]\n")
    info = describe_rig(rig, get_preset(rig).params, 1e-3)
    assert info.thrust.kind == "table"
    assert info.thrust.thrust_N(6.0) == pytest.approx(0.75, rel=1e-12)
    assert json.loads(json.dumps(info.to_dict()))["thrust"]["table"]["voltage_V"] == [
        -12.0,
        0.0,
        12.0,
    ]
