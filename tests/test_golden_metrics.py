"""The paper and quanser presets give the metrics they gave before the rig effects, the
trento preset and rig files existed, to the last digit.

``golden/main_job_metrics.json`` holds ``metrics.json`` of ``heli-mj run --no-video`` (case 3,
integrated design) as measured before those changes, on the MuJoCo rig (paper), the
analytic plant (paper) and the MuJoCo rig as the quanser preset; ``wall_s`` left out.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from heli_mj.cli import main

GOLDEN = json.loads((Path(__file__).parent / "golden" / "main_job_metrics.json").read_text())


@pytest.mark.parametrize("name", sorted(GOLDEN))
def test_main_job_metrics_unchanged(name, tmp_path):
    cfg = GOLDEN[name]["config"]
    out = tmp_path / name
    rc = main(
        [
            "run",
            "--no-video",
            "--out",
            str(out),
            "--plant",
            cfg["plant"],
            "--rig",
            cfg["rig"],
            "--gains",
            cfg["gains"],
            "--case",
            cfg["case"],
            "--duration",
            str(cfg["duration"]),
        ]
    )
    assert rc == 0
    got = json.loads((out / "metrics.json").read_text())
    got.pop("wall_s")
    assert got == GOLDEN[name]["metrics"]
