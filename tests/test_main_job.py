"""The main job (issue 3): files, MCAP contents, video, interrupts and determinism."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from heli_mj.cli import main

SCALAR_TOPICS = ("/heli/state", "/heli/command", "/ftc/estimate", "/fault")


def _messages(path: Path) -> dict[str, list[tuple[int, bytes, str]]]:
    out: dict[str, list[tuple[int, bytes, str]]] = {}
    with open(path, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages():
            out.setdefault(channel.topic, []).append(
                (message.log_time, message.data, schema.name if schema else "")
            )
    return out


@pytest.fixture(scope="module")
def main_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("main") / "run"
    rc = main(["run", "--duration", "2", "--out", str(out)])
    assert rc == 0
    return out


def test_main_job_writes_every_file(main_run):
    for name in (
        "run.mcap",
        "video.mp4",
        "metrics.json",
        "angles.png",
        "efforts.png",
        "fault_estimates.png",
        "overlay_mujoco_vs_analytic.png",
        "gains.json",
        "scenario.toml",
        "config.json",
    ):
        assert (main_run / name).stat().st_size > 0, name
    m = json.loads((main_run / "metrics.json").read_text())
    assert (m["plant"], m["case"], m["design"], m["gains"]) == (
        "mujoco",
        "case3",
        "integrated",
        "corrected",
    )
    cfg = json.loads((main_run / "config.json").read_text())["config"]
    assert cfg["duration"] == 2.0 and cfg["plant"] == "mujoco"


def test_mcap_has_the_topics_schemas_and_one_message_per_control_period(main_run):
    msgs = _messages(main_run / "run.mcap")
    for topic in SCALAR_TOPICS:
        assert len(msgs[topic]) == 2000, topic  # 2 s at 1 kHz
        times = np.array([t for t, _, _ in msgs[topic]])
        np.testing.assert_array_equal(np.sort(times), np.arange(2000) * 1_000_000)
    assert msgs["/tf"][0][2] == "foxglove.FrameTransforms"
    assert msgs["/camera"][0][2] == "foxglove.CompressedVideo"  # H.264 Annex B
    assert len(msgs["/camera"]) == 60  # 30 fps x 2 s
    assert msgs["/log"][0][2] == "foxglove.Log"
    with open(main_run / "run.mcap", "rb") as f:
        reader = make_reader(f)
        names = {a.name for a in reader.iter_attachments()}
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        summary = reader.get_summary()
    assert {"heli3dof.xml", "config.json", "gains.json"} <= names
    info = next(iter(meta.values()))
    assert "seed" in info and "mujoco" in " ".join(info) + " ".join(info.values())
    assert summary is not None and summary.statistics.message_count > 8000
    assert all(c.compression == "zstd" for c in summary.chunk_indexes)


def test_video_decodes_with_30_fps_times_duration_frames_and_is_not_blank(main_run):
    import av

    with av.open(str(main_run / "video.mp4")) as container:
        stream = container.streams.video[0]
        frames = [f.to_ndarray(format="rgb24") for f in container.decode(stream)]
        assert (stream.codec_context.width, stream.codec_context.height) == (640, 480)
        assert stream.codec_context.name == "h264"
    assert len(frames) == 60
    assert frames[0].std() > 10.0
    assert np.abs(frames[0].astype(float) - frames[-1].astype(float)).mean() > 0.5  # the rig moved


def test_same_seed_gives_the_same_mcap_payloads(tmp_path):
    runs = []
    for name in ("a", "b"):
        out = tmp_path / name
        assert main(["run", "--duration", "1", "--no-video", "--out", str(out)]) == 0
        runs.append(_messages(out / "run.mcap"))
    for topic in (*SCALAR_TOPICS, "/tf"):
        assert [d for _, d, _ in runs[0][topic]] == [d for _, d, _ in runs[1][topic]], topic


def test_sigint_leaves_a_readable_mcap_and_says_interrupted(tmp_path):
    out = tmp_path / "int"
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "heli_mj.cli",
            "run",
            "--duration",
            "600",
            "--no-video",
            "--no-overlay-run",
            "--out",
            str(out),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    mcap = out / "run.mcap"
    partial = out / "run.mcap.partial"  # the MCAP streams here until it is closed
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and (
        not partial.exists() or partial.stat().st_size < 300_000
    ):
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, stderr
    assert "INTERRUPTED" in stdout and "Traceback" not in stderr
    msgs = _messages(mcap)
    n = len(msgs["/heli/state"])
    assert 0 < n < 600_000
    for topic in SCALAR_TOPICS:
        assert len(msgs[topic]) == n
    assert any(b"interrupted" in d for _, d, _ in msgs["/log"])
    m = json.loads((out / "metrics.json").read_text())
    assert m["interrupted"] is True


def _keys(d: dict, prefix: str = ""):
    for k, v in d.items():
        yield prefix + k, k
        if isinstance(v, dict):
            yield from _keys(v, f"{prefix}{k}.")
        if isinstance(v, list) and v and isinstance(v[0], dict):
            yield from _keys(v[0], f"{prefix}{k}[].")


def test_every_metrics_key_is_documented_with_its_unit(main_run):
    """Plumbing: each key of the main job's ``metrics.json`` and of a tracking run's
    (the ``tracking`` block and its steps) has its row in docs/metrics.md."""
    from heli_mj.jobs.experiment import RunConfig, run_experiment

    doc = (Path(__file__).resolve().parents[1] / "docs" / "metrics.md").read_text()
    root = Path(__file__).resolve().parents[1]
    tracking = run_experiment(
        RunConfig(
            plant="analytic",
            case=str(root / "examples" / "scenarios" / "lab-case3.toml"),
            duration=12.0,
            x0_deg=[0.0, 0.0, 0.0, 0.0],
        )
    ).metrics
    assert "tracking" in tracking and tracking["tracking"]["steps"]
    missing = [
        path
        for m in (json.loads((main_run / "metrics.json").read_text()), tracking)
        for path, key in _keys(m)
        if f"`{key}`" not in doc and f"`{key}[]`" not in doc
    ]
    assert not missing, missing
