"""``examples/scenarios/lab.toml`` and ``heli-mj lab`` run the same task (issue 18).

``heli-mj run --case examples/scenarios/lab.toml --duration 60`` tracked travel to 6.42
deg RMS against 3.64 deg in ``heli-mj lab``: the file, described as the lab task, started
from the paper's 30/18 deg while ``heli-mj lab`` starts at rest and level. A scenario file
holds no pose, so the file's description and docs/tracking.md now name the option that
makes the two the same run.

Plumbing: the two configurations are compared field by field (a deterministic loop
gives equal configurations equal metrics); the number itself is in docs/tracking.md.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

from heli_mj.cli.parser import build_parser
from heli_mj.cli.run_config import config_from_args
from heli_mj.jobs.lab import CASES, LAB_X0_DEG, lab_config

ROOT = Path(__file__).resolve().parent.parent
SCENARIOS = ROOT / "examples" / "scenarios"


def _documented_command() -> list[str]:
    """The ``heli-mj run`` line of docs/tracking.md for the lab task."""
    text = (ROOT / "docs" / "tracking.md").read_text(encoding="utf-8")
    start = text.index("`heli-mj run --case examples/scenarios/lab.toml")
    line = text[start + 1 : text.index("`", start + 1)]
    return line.split()[1:]


def test_the_documented_run_of_lab_toml_is_the_run_of_heli_mj_lab(monkeypatch):
    monkeypatch.chdir(ROOT)
    argv = _documented_command()
    assert "--x0-deg" in argv
    cli = config_from_args(build_parser().parse_args(argv)).to_dict()
    lab = lab_config("mujoco", "case1", "integrated", duration=60.0).to_dict()
    cli["case"] = str(Path(cli["case"]).resolve())
    lab["case"] = str(Path(lab["case"]).resolve())
    assert cli == lab


def test_without_the_option_the_file_starts_elsewhere_and_says_so():
    plain = config_from_args(
        build_parser().parse_args(
            ["run", "--case", str(SCENARIOS / "lab.toml"), "--duration", "60"]
        )
    )
    assert plain.x0_deg != list(LAB_X0_DEG)  # the paper's start, as before
    for name in CASES.values():
        desc = tomllib.loads((SCENARIOS / f"{name}.toml").read_text())["description"]
        assert "--x0-deg 0,0,0,0" in desc, name
