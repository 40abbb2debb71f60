"""The command line: one-line errors with exit 2 on bad input, and real outputs on good input."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from heli_mj.cli import main


def _one_line_error(capsys, argv, code=2, match=""):
    rc = main(argv)
    err = capsys.readouterr().err.strip()
    assert rc == code, err
    assert len(err.splitlines()) == 1, err
    assert "Traceback" not in err
    assert match in err, err
    return err


@pytest.mark.parametrize(
    ("argv", "match"),
    [
        ([], "a command is required"),
        (["fly"], "invalid choice"),
        (["run", "--design", "best"], "invalid choice"),
        (["run", "--plant", "analytic", "--duration", "-3"], "positive number"),
        (["run", "--plant", "analytic", "--duration", "abc"], "expected a number"),
        (["run", "--plant", "analytic", "--seed", "-1"], "non-negative integer"),
        (["run", "--plant", "analytic", "--case", "case9"], "case9"),
        (["run", "--plant", "analytic", "--case", "missing.toml"], "missing.toml"),
        (["run", "--plant", "analytic", "--gains", "nope"], "--gains"),
        (
            ["run", "--plant", "analytic", "--gains", "missing.json"],
            "missing.json: gains file not found",
        ),
        (
            ["run", "--plant", "analytic", "--design", "separated", "--gains", "paper"],
            "prints no gains for the separated design",
        ),
        (["run", "--plant", "analytic", "--set", "J_eps"], "NAME=VALUE"),
        (["run", "--plant", "analytic", "--set", "J_eps=x"], "expected a number"),
        (["run", "--plant", "analytic", "--set", "J_eps=-1"], "J_eps"),
        (["run", "--plant", "analytic", "--set", "motor_lag_s=0.01"], "--plant mujoco"),
        (["run", "--plant", "analytic", "--dt-control", "0.0015"], "whole number"),
        (["synth", "--gamma", "1", "--min-gamma"], "not allowed with"),
        (["run", "--config", "missing.json"], "missing.json: config file not found"),
        (["run", "--plant", "analytic", "--duration", "0.0001"], "shorter than one control period"),
        (["run", "--plant", "mujoco", "--set", "foo=1"], "foo"),
        (["run", "--plant", "mujoco", "--set", "motor_lag_s=-1"], "motor_lag_s"),
        (["synth", "--param", "eps9=1"], "not a parameter of the integrated design"),
        (["synth", "--param", "eps1=-2"], "positive number"),
        (["synth", "--lambda", "2,x"], "--lambda"),
    ],
)
def test_bad_arguments_give_one_line_and_exit_2(capsys, argv, match, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    _one_line_error(capsys, argv, 2, match)


def test_bad_toml_gives_one_line_and_exit_2(capsys, tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\n[[fault]]\nmotor = "middle"\nkind = "stuck"\nvalue = 1.0\n')
    _one_line_error(
        capsys,
        ["run", "--plant", "analytic", "--case", str(bad), "--out", str(tmp_path / "o")],
        2,
        "motor",
    )
    broken = tmp_path / "broken.toml"
    broken.write_text("name = \n")
    _one_line_error(
        capsys,
        ["run", "--plant", "analytic", "--case", str(broken), "--out", str(tmp_path / "o")],
        2,
        "broken.toml",
    )


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("seed", -1),
        ("noise_std", -1.0),
        ("filter_hz", "a"),
        ("fault_scale", -2.0),
        ("x0_deg", [0, 0, 0]),
        ("duration", True),
    ],
)
def test_bad_config_file_fields_give_one_line_and_exit_2(capsys, tmp_path, field, value):
    from heli_mj.jobs.experiment import RunConfig

    path = tmp_path / "c.json"
    path.write_text(json.dumps({**RunConfig(plant="analytic").to_dict(), field: value}))
    _one_line_error(capsys, ["run", "--config", str(path)], 2, field)


def test_mujoco_run_with_a_finer_control_period_keeps_its_overlay(capsys, tmp_path):
    out = tmp_path / "fine"
    assert (
        main(
            ["run", "--dt-control", "0.0005", "--duration", "0.5", "--no-video", "--out", str(out)]
        )
        == 0
    )
    assert (out / "overlay_mujoco_vs_analytic.png").is_file()
    assert json.loads((out / "config.json").read_text())["config"]["dt_control"] == 0.0005


def test_config_json_replays_from_its_own_folder(capsys, tmp_path, monkeypatch):
    case = tmp_path / "mycase.toml"
    case.write_text('name = "mycase"\n[[fault]]\nmotor = "back"\nkind = "stuck"\nvalue = 1.5\n')
    monkeypatch.chdir(tmp_path)
    assert (
        main(
            [
                "run",
                "--plant",
                "analytic",
                "--case",
                "mycase.toml",
                "--duration",
                "2",
                "--out",
                "first",
                "--no-mcap",
            ]
        )
        == 0
    )
    first = json.loads((tmp_path / "first" / "metrics.json").read_text())
    assert first["case"] == "mycase"
    case.unlink()  # the replay must use the scenario.toml written beside config.json
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    assert (
        main(
            [
                "run",
                "--config",
                str(tmp_path / "first" / "config.json"),
                "--out",
                "again",
                "--no-mcap",
            ]
        )
        == 0
    )
    again = json.loads((elsewhere / "again" / "metrics.json").read_text())
    for key in ("rms_elev_last10_deg", "rms_pitch_last10_deg", "fe_rms_V", "case"):
        assert again[key] == first[key]


def test_bad_gains_file_gives_one_line_and_exit_2(capsys, tmp_path):
    bad = tmp_path / "g.json"
    bad.write_text(json.dumps({"Kx": [[1, 2]]}))
    _one_line_error(
        capsys,
        ["run", "--plant", "analytic", "--gains", str(bad)],
        2,
        "Kx: expected shape (2, 4), found (1, 2)",
    )
    bad.write_text(json.dumps({"Kx": [[1, 2, 3, 4], [5, 6, 7, 8]]}))
    _one_line_error(capsys, ["run", "--plant", "analytic", "--gains", str(bad)], 2, "H: required")
    bad.write_text("{not json")
    _one_line_error(
        capsys, ["run", "--plant", "analytic", "--gains", str(bad)], 2, "not valid JSON"
    )


def test_synth_printed_integrated_exits_1_with_a_reason(capsys):
    err = _one_line_error(
        capsys, ["synth", "--design", "integrated", "--variant", "printed"], 1, "Theorem 4"
    )
    assert "L_f" in err or "infeasible" in err.lower()


def test_synth_matched_min_gamma_writes_verified_gains(capsys, tmp_path):
    out = tmp_path / "g.json"
    assert (
        main(
            [
                "synth",
                "--design",
                "integrated",
                "--variant",
                "matched",
                "--min-gamma",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    text = capsys.readouterr().out
    assert "minimal gamma" in text
    data = json.loads(out.read_text())
    assert data["provenance"]["lmi_max_eig"] < 0
    assert data["provenance"]["theorem"] == 4


def test_synth_takes_the_theorem_scalars_and_a_sliding_surface(capsys, tmp_path):
    out = tmp_path / "g.json"
    assert (
        main(
            [
                "synth",
                "--variant",
                "matched",
                "--min-gamma",
                "--param",
                "eps1=500",
                "--lambda",
                "2,4",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    prov = json.loads(out.read_text())["provenance"]
    assert prov["parameters"]["eps1"] == 500.0
    # a larger eps1 lowers the minimal gamma (8.876 at the paper's eps1 = 50)
    assert prov["gamma"] < 8.0


def test_synth_corrected_writes_what_gains_corrected_runs(capsys, tmp_path):
    from heli_mj_controllers.gains import Gains
    from heli_mj_controllers.synthesis import corrected_gains

    out = tmp_path / "c.json"
    assert main(["synth", "--corrected", "--out", str(out)]) == 0
    g, ref = Gains.load(out), corrected_gains()
    for key in ("Kx", "H", "L1", "N1", "M"):
        assert (getattr(g, key) == getattr(ref, key)).all()
    assert (g.phi, g.varphi, g.theta0) == (ref.phi, ref.varphi, ref.theta0)
    _one_line_error(capsys, ["synth", "--corrected", "--min-gamma"], 2, "--corrected takes no")


def test_theorem3_refuses_a_meaningless_minimal_gamma():
    from heli_mj_controllers.synthesis import SynthesisError, theorem3

    with pytest.raises(SynthesisError, match="no positive lower bound"):
        theorem3(min_gamma=True)


def test_run_analytic_writes_metrics_plots_and_replayable_files(capsys, tmp_path):
    out = tmp_path / "run"
    rc = main(
        [
            "run",
            "--plant",
            "analytic",
            "--case",
            "case2",
            "--design",
            "integrated",
            "--gains",
            "paper",
            "--duration",
            "3",
            "--out",
            str(out),
            "--no-mcap",
        ]
    )
    assert rc == 0
    m = json.loads((out / "metrics.json").read_text())
    for key in (
        "plant",
        "case",
        "design",
        "gains",
        "max_abs_elev_after5_deg",
        "max_abs_pitch_after5_deg",
        "rms_elev_last10_deg",
        "rms_pitch_last10_deg",
        "settling_time_s",
        "sat_fraction",
        "stop_hit",
        "stop_time_s",
        "fe_rms_V",
        "final_eta_hat",
        "diverged",
        "wall_s",
    ):
        assert key in m
    assert (m["plant"], m["case"], m["design"], m["gains"]) == (
        "analytic",
        "case2",
        "integrated",
        "paper",
    )
    for name in (
        "gains.json",
        "scenario.toml",
        "config.json",
        "angles.png",
        "efforts.png",
        "fault_estimates.png",
    ):
        assert (out / name).stat().st_size > 0
    # the resolved scenario and gains replay the same run
    rc = main(
        [
            "run",
            "--plant",
            "analytic",
            "--case",
            str(out / "scenario.toml"),
            "--gains",
            str(out / "gains.json"),
            "--duration",
            "3",
            "--out",
            str(tmp_path / "replay"),
            "--no-mcap",
        ]
    )
    assert rc == 0
    m2 = json.loads((tmp_path / "replay" / "metrics.json").read_text())
    for key in ("rms_elev_last10_deg", "rms_pitch_last10_deg", "fe_rms_V", "final_eta_hat"):
        assert m2[key] == m[key]
    # and so does the run's own config.json
    assert (
        main(
            [
                "run",
                "--config",
                str(out / "config.json"),
                "--out",
                str(tmp_path / "again"),
                "--no-mcap",
            ]
        )
        == 0
    )
    m3 = json.loads((tmp_path / "again" / "metrics.json").read_text())
    for key in ("rms_elev_last10_deg", "rms_pitch_last10_deg", "fe_rms_V", "final_eta_hat"):
        assert m3[key] == m[key]


def test_console_script_entry_point(tmp_path):
    """The installed ``heli-mj`` script and ``python -m heli_mj.cli`` agree on errors."""
    proc = subprocess.run(
        [sys.executable, "-m", "heli_mj.cli", "run", "--design", "x"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert proc.returncode == 2
    assert len(proc.stderr.strip().splitlines()) == 1
    exe = Path(sys.executable).with_name("heli-mj")
    if exe.exists():
        proc = subprocess.run(
            [str(exe), "synth", "--variant", "nope"], capture_output=True, text=True, cwd=tmp_path
        )
        assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1


def test_rig_chain_is_the_preset_encoders_and_amplifier_limit(capsys, tmp_path):
    """Plumbing: --rig-chain runs what the config file with the preset's chain runs."""
    base = [
        "run",
        "--plant",
        "analytic",
        "--rig",
        "quanser",
        "--gains",
        "corrected-quanser",
        "--duration",
        "2",
        "--no-plots",
    ]
    assert main([*base, "--rig-chain", "--out", str(tmp_path / "a")]) == 0
    cfg = json.loads((tmp_path / "a" / "config.json").read_text())["config"]
    assert cfg["sensor"]["encoder_counts"] == [4096, 4096, 8192]
    assert cfg["command"]["limit_V"] == 24.0
    explicit = [*base, "--encoder-counts", "4096,4096,8192", "--command-limit", "24"]
    assert main([*explicit, "--out", str(tmp_path / "b")]) == 0
    a, b = (json.loads((tmp_path / x / "metrics.json").read_text()) for x in "ab")
    assert {k: v for k, v in a.items() if k != "wall_s"} == {
        k: v for k, v in b.items() if k != "wall_s"
    }
    # an explicit option overrides the preset's
    assert main([*base, "--rig-chain", "--command-limit", "20", "--out", str(tmp_path / "c")]) == 0
    cfg = json.loads((tmp_path / "c" / "config.json").read_text())["config"]
    assert cfg["command"]["limit_V"] == 20.0 and cfg["sensor"]["encoder_counts"][2] == 8192


def test_every_option_of_every_command_has_help_text():
    """Plumbing: ``--help`` of each command explains each of its options (none blank)."""
    import argparse

    from heli_mj.cli.parser import build_parser

    blank: list[str] = []

    def walk(parser: argparse.ArgumentParser, name: str) -> None:
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                for sub, subparser in action.choices.items():
                    walk(subparser, f"{name} {sub}")
            elif action.dest != "help" and not (action.help or "").strip():
                blank.append(f"{name} {'/'.join(action.option_strings) or action.dest}")

    walk(build_parser(), "heli-mj")
    assert not blank, blank


@pytest.mark.parametrize("rig", ["paper", "quanser", "trento"])
def test_list_settings_prints_each_name_with_its_default_unit_and_meaning(capsys, rig):
    """Plumbing: ``run --list-settings`` has a row per ``--set`` name with the default,
    the unit declared on the field (pydantic's ``json_schema_extra``) and its description;
    the units were once all blank."""
    import dataclasses

    from heli_mj.plants.presets import get_preset
    from heli_mj.plants.rig import Mismatch
    from heli_mj_controllers.params import HeliParams

    assert main(["run", "--list-settings", "--rig", rig]) == 0
    rows = {
        line.split()[0]: line
        for line in capsys.readouterr().out.splitlines()
        if line.startswith("    ")
    }
    preset = get_preset(rig)
    for cls in (HeliParams, Mismatch):
        for f in dataclasses.fields(cls):
            if cls is HeliParams and f.name in preset.fixed:
                assert f.name not in rows
                continue
            info = cls.__pydantic_fields__[f.name]
            unit = (info.json_schema_extra or {}).get("unit", "")
            words = rows[f.name].split()
            default = getattr(
                preset.params if cls is HeliParams else Mismatch(**preset.mismatch_defaults()),
                f.name,
            )
            assert float(words[1]) == pytest.approx(default, rel=1e-5), f.name
            assert " ".join(words[2:]).startswith(unit), (f.name, unit, rows[f.name])
            assert info.description and rows[f.name].rstrip().endswith(info.description)
    assert "J_p" in preset.fixed or rows["J_p"].split()[2:4] == ["kg", "m^2"]


BAD_CONTROLLERS = """
import numpy as np
class C:
    Ts = 1e-3
    def __init__(self, mode):
        self.mode = mode
    def reset(self):
        pass
    def step(self, t, y, r):
        if self.mode == "raise" and t > 0.5:
            raise RuntimeError("boom")
        if self.mode == "shape":
            return np.zeros(3)
        if self.mode == "nan" and t > 0.5:
            return np.array([np.nan, 0.0])
        return np.zeros(2)
def raising(params, Ts):
    raise ValueError("cannot build")
def step_raises(params, Ts):
    return C("raise")
def shape(params, Ts):
    return C("shape")
def nan(params, Ts):
    return C("nan")
"""


@pytest.mark.parametrize(
    "factory, message",
    [
        ("missing.py:make", "no such file"),
        ("bad.py:nope", "the module has no 'nope'"),
        ("no_such_module_here:make", "cannot import no_such_module_here"),
        ("bad.py:raising", "raising(params, Ts) raised ValueError: cannot build"),
        ("bad.py:step_raises", "step() raised at t = 0.5010 s: RuntimeError: boom"),
        ("bad.py:shape", "step() returned shape (3,), expected (2,)"),
    ],
)
def test_a_bad_user_controller_is_one_line_naming_it_and_the_log_is_whole(
    tmp_path, capsys, factory, message
):
    """Plumbing: each way a user controller fails (missing file, module or factory; the
    factory raising; step() raising or returning the wrong shape) is exit 2 with one line
    that names the controller; the MCAP is closed and keeps the periods before a failure
    in the loop (500 before step() raised at 0.501 s)."""
    from heli_mj.records.mcap import read_summary

    (tmp_path / "bad.py").write_text(BAD_CONTROLLERS)
    spec = str(tmp_path / factory) if ".py:" in factory else factory
    out = tmp_path / "run"
    rc = main(
        [
            "run",
            "--plant",
            "analytic",
            "--duration",
            "2",
            "--no-video",
            "--no-plots",
            "--controller",
            spec,
            "--out",
            str(out),
        ]
    )
    err = [
        line for line in capsys.readouterr().err.splitlines() if line.startswith("heli-mj: error")
    ]
    assert rc == 2 and len(err) == 1, err
    assert f"controller {spec}:" in err[0] and message in err[0], err[0]
    if factory in ("bad.py:step_raises", "bad.py:shape"):  # failed in the loop
        n = read_summary(out / "run.mcap")["topics"]["/heli/state"][2]
        assert n == (501 if "step_raises" in factory else 0)


def test_a_user_controller_returning_nan_ends_the_run_diverged_with_the_reason(tmp_path):
    """Plumbing: a non-finite command is not an input error but a run that diverged
    (exit 1), with the reason in metrics.json."""
    (tmp_path / "bad.py").write_text(BAD_CONTROLLERS)
    out = tmp_path / "run"
    rc = main(
        [
            "run",
            "--plant",
            "analytic",
            "--duration",
            "2",
            "--no-video",
            "--no-plots",
            "--controller",
            f"{tmp_path / 'bad.py'}:nan",
            "--out",
            str(out),
        ]
    )
    m = json.loads((out / "metrics.json").read_text())
    assert rc == 1 and m["diverged"] is True
    assert m["diverged_reason"] == "controller output is not finite"


def test_a_nan_command_on_the_rig_prints_no_mujoco_warning(tmp_path):
    """Issue 18: on the MuJoCo rig a NaN command reached mj_step, whose C code printed
    "WARNING: Nan, Inf or huge value in CTRL" and wrote MUJOCO_LOG.TXT into the working
    folder. The loop now ends the run before a plant sees the command: nothing printed by
    MuJoCo, no log file, and the run still ends diverged with its reason (a subprocess, so
    that output from C is seen)."""
    import os
    import subprocess
    import sys

    (tmp_path / "bad.py").write_text(BAD_CONTROLLERS)
    out = tmp_path / "run"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "heli_mj.cli",
            "run",
            "--duration",
            "1",
            "--no-video",
            "--no-plots",
            "--controller",
            "bad.py:nan",
            "--out",
            str(out),
        ],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=600,
        env=dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl")),
    )
    text = proc.stdout + proc.stderr
    assert proc.returncode == 1, text[-2000:]
    assert "Nan, Inf" not in text and "WARNING" not in text, text[-2000:]
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()
    m = json.loads((out / "metrics.json").read_text())
    assert m["diverged"] is True and m["diverged_reason"] == "controller output is not finite"
