"""Rig files (``--rig FILE``, docs/rigs.md): the format agreed with ``heli-mj identify``,
every preset as a file read back equal, chains of bases, one-line errors, and the record in
config.json that replays a run exactly."""

from __future__ import annotations

import hashlib
import json

import pytest

from heli_mj.cli import main
from heli_mj.plants.presets import PRESETS, get_preset
from heli_mj.plants.rigfile import RigFileError, load_preset, preset_text


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_every_preset_is_a_rig_file_read_back_equal(name, tmp_path):
    preset = PRESETS[name]
    path = tmp_path / f"{name}.toml"
    path.write_text(preset_text(preset))
    back = load_preset(str(path))
    assert back.params == preset.params
    assert dict(back.effects) == dict(preset.effects)
    assert back.layout == preset.layout
    assert (back.encoder_counts, back.command_limit_V, back.control_model) == (
        preset.encoder_counts,
        preset.command_limit_V,
        preset.control_model,
    )


def _write(path, text):
    path.write_text(text)
    return str(path)


def test_set_names_reach_params_and_effects_and_bases_chain(tmp_path):
    (tmp_path / "sub").mkdir()
    lab = _write(
        tmp_path / "lab.toml",
        '# heli-mj rig file (docs/rigs.md)\nname = "lab"\n'
        'base = "trento"\n[set]\nK_f = 0.15\nelev_damping = 0.07\n',
    )
    mine = _write(
        tmp_path / "sub" / "mine.toml",
        'name = "mine"\ndescription = "lab, less drag"\nbase = "../lab.toml"\n'
        "[set]\ndrag_torque_back = -0.05\nelev_damping = 0.09\n",
    )
    rig = get_preset(mine)
    assert rig.params.K_f == 0.15
    effects = dict(rig.effects)
    assert (effects["elev_damping"], effects["drag_torque_back"], effects["drag_torque_front"]) == (
        0.09,
        -0.05,
        -0.0676,
    )
    assert rig.layout == PRESETS["trento"].layout
    assert get_preset(lab).params.K_f == 0.15


@pytest.mark.parametrize(
    "text, problem",
    [
        ('name = "x"\nbase = "trento"\ncolour = 1\n', "colour"),
        ('name = "x"\nbase = "trento"\n[set]\nK_ff = 0.1\n', "set.K_ff: unknown name"),
        ('name = "x"\nbase = "trento"\n[set]\nJ_eps = 0.1\n', "J_eps"),
        ('name = "x"\nbase = "nowhere"\n', "base: unknown rig 'nowhere'"),
        ('name = "x"\nbase = "self.toml"\n', "circle"),
        ('base = "paper"\n', "name"),
        ('name = "x"\nbase = "paper"\n[set]\nK_f = "0.5"\n', "K_f: expected a number"),
        ('name = "x"\nbase = "paper"\n[set]\nelev_damping = -1.0\n', "elev_damping"),
        ('name = "x"\nbase = "paper"\n[set\n', "TOML syntax error"),
    ],
)
def test_bad_rig_files_get_one_line_naming_the_file(text, problem, tmp_path):
    path = _write(tmp_path / "self.toml", text)
    with pytest.raises(RigFileError) as err:
        load_preset(path)
    msg = str(err.value)
    assert "\n" not in msg and msg.startswith(path) and problem in msg, msg


def test_cli_bad_rig_file_exits_2_with_one_line(tmp_path, capsys):
    path = _write(tmp_path / "bad.toml", 'name = "x"\nbase = "trento"\n[set]\nnope = 1\n')
    rc = main(
        ["run", "--rig", path, "--no-video", "--duration", "0.01", "--out", str(tmp_path / "out")]
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and path in err[0] and "set.nope" in err[0], err


def test_run_records_the_rig_file_and_its_replay_is_exact(tmp_path):
    path = _write(
        tmp_path / "lab.toml",
        'name = "lab"\nbase = "trento"\n[set]\nK_f = 0.15\ntravel_friction = 0.01\n',
    )
    out = tmp_path / "run"
    args = ["--no-video", "--no-mcap", "--no-plots", "--duration", "0.3", "--case", "case1"]
    assert main(["run", "--rig", path, "--out", str(out), *args]) == 0
    config = json.loads((out / "config.json").read_text())
    record = config["rig_file"]
    text = (tmp_path / "lab.toml").read_text()
    assert record["content"] == text
    assert record["sha256"] == hashlib.sha256(text.encode()).hexdigest()
    assert (out / "rig.toml").read_text() == record["flattened"]
    assert config["replay"]["rig"] == "rig.toml"
    again = tmp_path / "again"
    assert (
        main(
            [
                "run",
                "--config",
                str(out / "config.json"),
                "--out",
                str(again),
                "--no-video",
                "--no-mcap",
                "--no-plots",
            ]
        )
        == 0
    )
    a = json.loads((out / "metrics.json").read_text())
    b = json.loads((again / "metrics.json").read_text())
    for key in ("wall_s", "gains", "rig"):  # the time, and labels: the files the replay read
        a.pop(key)
        b.pop(key)
    assert a == b


def test_a_missing_rig_file_is_one_line(capsys, tmp_path):
    missing = str(tmp_path / "nowhere.toml")
    assert main(["run", "--rig", missing, "--no-video", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "nowhere.toml" in err[0] and "rig file not found" in err[0], err
