"""A run is resolved once (issue 20): one ``heli-mj run`` parses its scenario once and
looks its rig up once, however many phases (setup, MCAP, simulation, plots, the
analytic overlay) consume them.

The counters wrap the one parser of scenarios (``heli_mj.scenario.resolve_scenario``)
and the one look-up of rigs (``heli_mj.plants.presets.get_preset`` called with a name; a
``RigPreset`` handed through is no look-up) in every module that holds them, so a
consumer that went back to the names would be counted wherever it imported them.
"""

from __future__ import annotations

import json
import sys
from collections import Counter
from pathlib import Path

import pytest

from heli_mj.cli import main
from heli_mj.plants import presets
from heli_mj.settings import RunConfig


@pytest.fixture
def counts(monkeypatch):
    import heli_mj.resolved  # noqa: F401  (loaded, so that its names are patched too)
    import heli_mj.scenario as scenario

    seen: Counter[str] = Counter()
    parse, look_up = scenario.resolve_scenario, presets.get_preset

    def counted_parse(name):
        seen["scenario"] += 1
        return parse(name)

    def counted_look_up(name):
        if isinstance(name, str):
            seen["rig"] += 1
        return look_up(name)

    for module in list(sys.modules.values()):
        if not getattr(module, "__name__", "").startswith("heli_mj"):
            continue
        if getattr(module, "resolve_scenario", None) is parse:
            monkeypatch.setattr(module, "resolve_scenario", counted_parse)
        if getattr(module, "get_preset", None) is look_up:
            monkeypatch.setattr(module, "get_preset", counted_look_up)
    return seen


RIG_FILE = Path(__file__).resolve().parents[1] / "examples" / "rigs" / "trento.toml"


@pytest.mark.parametrize(
    "rig", [[], ["--rig", str(RIG_FILE), "--gains", "corrected-trento"]], ids=["paper", "file"]
)
def test_one_mujoco_run_parses_its_scenario_once_and_looks_its_rig_up_once(tmp_path, counts, rig):
    """1 and 1: the command line's RunConfig looks the rig up when it is validated (the
    pose is checked against the rig's stops), and setup parses the scenario when it
    resolves the run; the MCAP, the simulation, the plots, the overlay's analytic run
    (a ``.replace()`` of the same rig) and the video take both from the resolved run. A
    rig file is read once too (its flattened copy for ``rig.toml`` is a record of its
    text, not a look-up)."""
    out = tmp_path / "run"
    assert main(["run", "--plant", "mujoco", *rig, "--duration", "0.2", "--out", str(out)]) == 0
    for name in ("run.mcap", "angles.png", "overlay_mujoco_vs_analytic.png", "video.mp4"):
        assert (out / name).is_file(), name  # every phase ran
    assert counts == {"scenario": 1, "rig": 1}


def test_a_replay_with_config_parses_its_scenario_once(tmp_path, counts):
    """``--config`` reads the run's ``config.json`` and checks its scenario file when it
    loads it: that parse is the run's one (the run is handed on resolved)."""
    first = tmp_path / "first"
    assert main(["run", "--duration", "0.1", "--no-plots", "--no-video", "--out", str(first)]) == 0
    counts.clear()
    again = tmp_path / "again"
    argv = ["run", "--config", str(first / "config.json"), "--no-plots", "--no-video"]
    argv += ["--out", str(again)]
    assert main(argv) == 0
    assert counts == {"scenario": 1, "rig": 1}
    a = json.loads((first / "metrics.json").read_text())
    b = json.loads((again / "metrics.json").read_text())
    for key in ("wall_s", "case", "gains"):  # the labels name the replay's files
        a.pop(key), b.pop(key)
    assert a == b  # the replay is the same run


def test_replace_keeps_the_rig_and_a_new_rig_is_looked_up(counts):
    cfg = RunConfig.make(plant="mujoco")
    assert counts["rig"] == 1
    ref = cfg.reference()
    assert counts["rig"] == 1 and ref.rig_preset() is cfg.rig_preset()
    other = cfg.replace(rig="quanser")
    assert counts["rig"] == 2 and other.rig_preset().params != cfg.rig_preset().params


def test_each_plant_takes_its_default_step_from_its_one_source():
    """The MuJoCo step is the MJCF's own ``<option timestep>`` (5e-4 s in
    assets/heli3dof.xml, read independently here), the analytic one 1e-3 s."""
    import xml.etree.ElementTree as ET

    from heli_mj.plants.rig import MODEL_XML

    mjcf = float(ET.parse(MODEL_XML).getroot().find("option").get("timestep"))
    assert mjcf == pytest.approx(5e-4, abs=0)
    assert RunConfig.make(plant="mujoco").plant_step() == mjcf
    assert RunConfig.make(plant="analytic").plant_step() == pytest.approx(1e-3, abs=0)
    with pytest.raises(ValueError, match="whole number of plant steps of 0.0005 s"):
        RunConfig.make(plant="mujoco", dt_control=7e-4)
