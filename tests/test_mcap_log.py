"""Tests for heli_mj.records.mcap: MCAP run records read back with the ``mcap`` reader."""

from __future__ import annotations

import os

# MuJoCo picks its GL back end when first imported: headless unless the user chose
# (as heli_mj/__init__ does), so that rendering tests later in the session work.
os.environ.setdefault("MUJOCO_GL", "egl")

import io  # noqa: E402
import json  # noqa: E402
import signal  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from google.protobuf import descriptor_pb2, descriptor_pool  # noqa: E402
from google.protobuf.descriptor import FieldDescriptor  # noqa: E402
from mcap.reader import make_reader  # noqa: E402
from mcap.writer import CompressionType, Writer  # noqa: E402
from mcap_protobuf.decoder import DecoderFactory  # noqa: E402

from heli_mj.records import mcap_blocks  # noqa: E402
from heli_mj.records.events import episodes, run_events  # noqa: E402
from heli_mj.records.foxglove_layout import (  # noqa: E402
    LAYOUT_FILE,
    PANEL_TYPES,
    panel_ids,
    plot_paths,
    run_layout,
    write_layout,
)
from heli_mj.records.mcap import (  # noqa: E402
    DEFAULT_GEOMETRY,
    FRAMES,
    SCALAR_FIELDS,
    SCALAR_SPECS,
    RunLogger,
    controller_message,
    default_metadata,
    read_summary,
)
from heli_mj.records.protobuf_rows import (  # noqa: E402
    Field,
    FlatMessage,
    frame_transforms_message,
    frame_transforms_rows,
)
from heli_mj.records.trajectory import Trajectory  # noqa: E402
from heli_mj_controllers.designs import SIGNAL_SHAPES  # noqa: E402
from heli_mj_controllers.faults import FaultComponent, Scenario  # noqa: E402
from heli_mj_controllers.params import NOMINAL  # noqa: E402

DT = 0.001
N = 2000

# A stand-in for the rig: the same joint names, a pivot off the travel axis, an
# elevation axis along -y and the helicopter 0.5 m out, plus a "track" camera.
STAND_IN_XML = """
<mujoco>
  <worldbody>
    <light pos="0 0 3"/>
    <geom name="floor" type="plane" size="2 2 0.1"/>
    <body name="base" pos="0.1 0.2 0">
      <geom type="box" size="0.1 0.1 0.01" rgba="0.2 0.2 0.2 1"/>
      <body name="post" pos="0 0 0.02">
        <geom type="cylinder" fromto="0 0 0 0 0 0.5" size="0.02"/>
        <body name="yoke" pos="0 0 0.5">
          <joint name="travel" axis="0 0 1"/>
          <geom type="box" size="0.02 0.02 0.02"/>
          <camera name="track" pos="-0.5 -1.5 0.5" mode="targetbody" target="heli"/>
          <body name="arm" pos="0 0 0.05">
            <joint name="elevation" axis="0 -1 0"/>
            <geom type="capsule" fromto="-0.3 0 0 0.5 0 0" size="0.01"/>
            <body name="heli" pos="0.5 0 0">
              <joint name="pitch" axis="1 0 0"/>
              <geom type="box" size="0.02 0.15 0.01" rgba="1 0.5 0 1"/>
              <geom type="cylinder" pos="0 0.15 0.03" size="0.08 0.003"/>
              <geom type="sphere" pos="0 -0.15 0.03" size="0.03" group="3"/>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


def synthetic_trajectory(n: int = N, *, extras: bool = True, seed: int = 0) -> Trajectory:
    """A trajectory whose every signal is distinct, smooth-ish and nonzero."""
    rng = np.random.default_rng(seed)
    shapes = {"actuator_force": (2,), "limit_force": (2,)}
    traj = Trajectory.empty(n, extra=shapes if extras else None, signals=SIGNAL_SHAPES)
    t = np.arange(n) * DT
    traj.t[:] = t
    traj.x[:] = np.column_stack(
        [
            0.5 * np.cos(3 * t),
            0.3 * np.sin(5 * t),
            -1.5 * np.sin(3 * t),
            1.5 * np.cos(5 * t),
            (0.2 * t if extras else 0.0 * t),
            np.full(n, 0.2 if extras else 0.0),
        ]
    )
    traj.y[:] = traj.x + 1e-3 * rng.standard_normal(traj.x.shape)
    traj.xhat[:] = traj.x[:, :4] + 1e-2 * rng.standard_normal((n, 4))
    traj.fhat[:] = rng.standard_normal((n, 2))
    traj.s[:] = rng.standard_normal((n, 2))
    traj.eta_hat[:] = 1.0 + t
    traj.r[:, 0] = np.deg2rad(5.0) * (t >= 0.5)
    traj.r[:, 4] = 0.1 * t
    traj.u_ctrl[:] = 6.0 + 8.0 * rng.standard_normal((n, 2))
    # a command path that clips the controller's output at 15 V
    traj.u0[:] = np.clip(traj.u_ctrl, -15.0, 15.0)
    fa = np.zeros((n, 2))
    fa[t >= 1.0, 1] = -3.0
    traj.v[:] = traj.u0 + fa
    traj.u[:] = np.clip(traj.v, -12.0, 12.0)
    traj.contact[:] = rng.random((n, 2)) < 0.2
    if extras:
        traj.extra["actuator_force"][:] = 0.49 * traj.u
        traj.extra["limit_force"][:] = 0.0
    return traj


def write_run(
    path: Path, traj: Trajectory, *, blocks: int = 1000, stop: int | None = None, **kwargs
) -> Path:
    """Write ``traj`` like the runner does: blocks of rows, then close."""
    stop = traj.n if stop is None else stop
    kwargs.setdefault(
        "metadata", default_metadata(seed=7, plant="analytic", case="c1", design="paper")
    )
    kwargs.setdefault(
        "attachments",
        {
            "config.json": json.dumps({"seed": 7}),
            "heli3dof.xml": STAND_IN_XML,
            "blob.bin": b"\x00\x01",
        },
    )
    with RunLogger(path, **kwargs) as log:
        log.log(0.0, "info", "run started")
        for start in range(0, stop, blocks):
            log.write(traj, start, min(stop, start + blocks))
        log.log(float(traj.t[stop - 1]), "warning", "run ended")
    return path


def decoded(path: Path) -> dict[str, list[tuple[int, int, object]]]:
    """topic -> [(log_time, publish_time, decoded protobuf message)]."""
    out: dict[str, list] = {}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _schema, channel, message, proto in reader.iter_decoded_messages(log_time_order=True):
            out.setdefault(channel.topic, []).append(
                (message.log_time, message.publish_time, proto)
            )
    return out


def raw_messages(path: Path) -> dict[str, list[tuple[int, int, bytes]]]:
    """topic -> [(log_time, sequence, payload)] in file order."""
    out: dict[str, list] = {}
    with open(path, "rb") as f:
        for _s, c, m in make_reader(f).iter_messages(log_time_order=False):
            out.setdefault(c.topic, []).append((m.log_time, m.sequence, m.data))
    return out


@pytest.fixture(scope="module")
def traj() -> Trajectory:
    return synthetic_trajectory()


@pytest.fixture(scope="module")
def run_file(tmp_path_factory: pytest.TempPathFactory, traj: Trajectory) -> Path:
    return write_run(tmp_path_factory.mktemp("mcap") / "run.mcap", traj)


@pytest.fixture(scope="module")
def messages(run_file: Path) -> dict[str, list[tuple[int, int, object]]]:
    return decoded(run_file)


def values(msgs: list, field: str) -> np.ndarray:
    return np.array([getattr(m, field) for _, _, m in msgs])


def test_topics_schemas_and_encodings(run_file: Path) -> None:
    summary = read_summary(run_file)
    topics = summary["topics"]
    expected = {
        "/heli/state": "heli_mj.State",
        "/heli/reference": "heli_mj.Reference",
        "/heli/command": "heli_mj.Command",
        "/ftc/estimate": "heli_mj.Estimate",
        "/fault": "heli_mj.Fault",
        "/controller": "heli_mj.Controller",
        "/tf": "foxglove.FrameTransforms",
        "/scene": "foxglove.SceneUpdate",
        "/log": "foxglove.Log",
    }
    assert {k: v[0] for k, v in topics.items()} == expected
    assert all(v[1] == "protobuf" for v in topics.values())
    with open(run_file, "rb") as f:
        s = make_reader(f).get_summary()
    assert s is not None
    assert {sch.encoding for sch in s.schemas.values()} == {"protobuf"}
    # Indexed, zstd-compressed chunks (the default): one per write() block, and one for
    # the "run ended" line logged after the last block.
    assert s.chunk_indexes and {c.compression for c in s.chunk_indexes} == {"zstd"}
    assert len(s.chunk_indexes) == N // 1000 + 1
    assert summary["recovered"] is False and summary["note"] == ""


def test_one_message_per_row_with_sim_time_stamps(messages: dict, traj: Trajectory) -> None:
    stamps = np.rint(traj.t * 1e9).astype(np.int64)
    for topic in SCALAR_FIELDS:
        msgs = messages[topic]
        assert len(msgs) == N, topic
        np.testing.assert_array_equal([m[0] for m in msgs], stamps)
        np.testing.assert_array_equal([m[1] for m in msgs], stamps)
        np.testing.assert_array_equal(values(msgs, "t"), traj.t)
    # 100 Hz /tf at dt = 1 ms: every 10th row.
    tf = messages["/tf"]
    assert len(tf) == N // 10
    np.testing.assert_array_equal([m[0] for m in tf], stamps[::10])
    tf0 = tf[1][2].transforms[0]
    assert tf0.timestamp.seconds * 10**9 + tf0.timestamp.nanos == stamps[10]


def test_scalar_values_round_trip(messages: dict, traj: Trajectory) -> None:
    st, cmd = messages["/heli/state"], messages["/heli/command"]
    est, fault = messages["/ftc/estimate"], messages["/fault"]
    x = traj.x
    np.testing.assert_array_equal(values(st, "elevation_rad"), x[:, 0])
    np.testing.assert_array_equal(values(st, "pitch_rad"), x[:, 1])
    np.testing.assert_array_equal(values(st, "elevation_rate_rad_s"), x[:, 2])
    np.testing.assert_array_equal(values(st, "pitch_rate_rad_s"), x[:, 3])
    np.testing.assert_allclose(values(st, "elevation_deg"), np.degrees(x[:, 0]), rtol=1e-15)
    np.testing.assert_allclose(values(st, "pitch_rate_deg_s"), np.degrees(x[:, 3]), rtol=1e-15)
    np.testing.assert_array_equal(values(st, "travel_rad"), traj.x[:, 4])
    np.testing.assert_array_equal(values(st, "travel_rate_rad_s"), traj.x[:, 5])
    np.testing.assert_allclose(values(st, "travel_deg"), np.degrees(traj.x[:, 4]))
    np.testing.assert_array_equal(values(st, "stop_elevation"), traj.contact[:, 0])
    np.testing.assert_array_equal(values(st, "stop_pitch"), traj.contact[:, 1])

    for i, side in enumerate(("front", "back")):
        np.testing.assert_array_equal(values(cmd, f"u0_{side}"), traj.u0[:, i])
        np.testing.assert_array_equal(values(cmd, f"ctrl_{side}"), traj.v[:, i])
        np.testing.assert_array_equal(values(cmd, f"applied_{side}"), traj.u[:, i])
        np.testing.assert_array_equal(
            values(cmd, f"force_{side}"), traj.extra["actuator_force"][:, i]
        )
        np.testing.assert_array_equal(
            values(cmd, f"saturated_{side}"), traj.u[:, i] != traj.v[:, i]
        )
        np.testing.assert_array_equal(values(est, f"fhat_{side}"), traj.fhat[:, i])
        np.testing.assert_array_equal(values(fault, f"fa_{side}"), traj.fa[:, i])
        np.testing.assert_array_equal(values(fault, f"f0_{side}"), traj.f0[:, i])
    assert values(cmd, "saturated_front").any() and not values(cmd, "saturated_front").all()
    np.testing.assert_array_equal(values(est, "xhat_elevation_rad"), traj.xhat[:, 0])
    np.testing.assert_array_equal(values(est, "xhat_pitch_rate_rad_s"), traj.xhat[:, 3])
    np.testing.assert_array_equal(values(est, "y_pitch_rad"), traj.y[:, 1])
    np.testing.assert_allclose(values(est, "xhat_pitch_deg"), np.degrees(traj.xhat[:, 1]))
    np.testing.assert_array_equal(values(est, "s_1"), traj.s[:, 0])
    np.testing.assert_array_equal(values(est, "s_2"), traj.s[:, 1])
    np.testing.assert_array_equal(values(est, "eta_hat"), traj.eta_hat)


def test_schema_fields_are_named_scalars(messages: dict) -> None:
    for topic, fields in SCALAR_FIELDS.items():
        desc = messages[topic][0][2].DESCRIPTOR
        assert tuple(f.name for f in desc.fields) == fields
        assert {f.type for f in desc.fields} <= {
            FieldDescriptor.TYPE_DOUBLE,
            FieldDescriptor.TYPE_BOOL,
        }
    assert "elevation_deg" in SCALAR_FIELDS["/heli/state"]
    assert {"force_front", "force_back"} <= set(SCALAR_FIELDS["/heli/command"])


def test_attachments_metadata_and_log(run_file: Path, messages: dict) -> None:
    summary = read_summary(run_file)
    assert sorted(summary["attachments"]) == ["blob.bin", "config.json", "heli3dof.xml"]
    meta = summary["metadata"]["heli-mj"]
    for key in (
        "heli_mj_version",
        "mujoco_version",
        "numpy_version",
        "python_version",
        "git_revision",
    ):
        assert meta[key]
    assert meta["mujoco_version"] == mujoco.__version__
    assert (meta["seed"], meta["plant"], meta["case"], meta["design"]) == (
        "7",
        "analytic",
        "c1",
        "paper",
    )
    with open(run_file, "rb") as f:
        atts = {a.name: a for a in make_reader(f).iter_attachments()}
    assert atts["heli3dof.xml"].data.decode() == STAND_IN_XML
    assert atts["heli3dof.xml"].media_type == "application/xml"
    assert json.loads(atts["config.json"].data) == {"seed": 7}
    assert atts["blob.bin"].data == b"\x00\x01"
    logs = messages["/log"]
    assert [m.message for _, _, m in logs] == ["run started", "run ended"]
    assert [m.level for _, _, m in logs] == [2, 3]  # INFO, WARNING
    assert logs[1][0] == round(float(N - 1) * DT * 1e9)


def test_partial_write_then_close_is_readable(tmp_path: Path, traj: Trajectory) -> None:
    path = write_run(tmp_path / "partial.mcap", traj, blocks=300, stop=600)
    summary = read_summary(path)
    for topic in SCALAR_FIELDS:
        assert summary["topics"][topic][2] == 600
    msgs = decoded(path)
    np.testing.assert_array_equal(values(msgs["/heli/state"], "elevation_rad"), traj.x[:600, 0])
    assert summary["end_ns"] == round(599 * DT * 1e9)
    assert "config.json" in summary["attachments"]


def test_exception_inside_with_leaves_valid_file(tmp_path: Path, traj: Trajectory) -> None:
    path = tmp_path / "crash.mcap"
    with pytest.raises(RuntimeError), RunLogger(path, metadata={"seed": "1"}) as log:
        log.write(traj, 0, 250)
        raise RuntimeError("simulated crash")
    assert read_summary(path)["topics"]["/fault"][2] == 250


def test_rewriting_rows_does_not_duplicate(tmp_path: Path, traj: Trajectory) -> None:
    path = tmp_path / "grow.mcap"
    with RunLogger(path) as log:
        assert log.write(traj, 0, 100) == 100
        assert log.write(traj, 0, 100) == 0
        assert log.write(traj, 0, 250) == 150
        assert log.rows_written == 250
        with pytest.raises(ValueError):
            log.write(traj, 0, N + 1)
    assert read_summary(path)["topics"]["/heli/state"][2] == 250
    stamps = [m[0] for m in decoded(path)["/heli/state"]]
    assert stamps == sorted(set(stamps))


def test_same_trajectory_gives_identical_payloads(tmp_path: Path, traj: Trajectory) -> None:
    a = raw_messages(write_run(tmp_path / "a.mcap", traj))
    b = raw_messages(write_run(tmp_path / "b.mcap", traj, blocks=700))
    assert sum(map(len, a.values())) > 4 * N
    assert a == b  # per topic; the interleaving in the file follows the block size
    # Same blocks: the very same bytes.
    write_run(tmp_path / "a2.mcap", traj)
    assert (tmp_path / "a.mcap").read_bytes() == (tmp_path / "a2.mcap").read_bytes()
    c = raw_messages(write_run(tmp_path / "c.mcap", synthetic_trajectory(seed=1)))
    assert a["/heli/state"] != c["/heli/state"]


def test_without_extras_travel_is_zero_and_force_is_kf_u(tmp_path: Path) -> None:
    traj = synthetic_trajectory(300, extras=False)
    path = write_run(tmp_path / "analytic.mcap", traj, metadata={"K_f": "0.25"})
    msgs = decoded(path)
    assert not values(msgs["/heli/state"], "travel_rad").any()
    np.testing.assert_allclose(values(msgs["/heli/command"], "force_back"), 0.25 * traj.u[:, 1])
    path = write_run(tmp_path / "analytic2.mcap", traj, metadata={})
    np.testing.assert_allclose(
        values(decoded(path)["/heli/command"], "force_front"), NOMINAL.K_f * traj.u[:, 0]
    )


def test_nan_is_kept(tmp_path: Path) -> None:
    traj = synthetic_trajectory(50)
    traj.xhat[:10] = np.nan
    traj.eta_hat[20] = np.inf
    msgs = decoded(write_run(tmp_path / "nan.mcap", traj))["/ftc/estimate"]
    xhat = values(msgs, "xhat_elevation_rad")
    assert np.isnan(xhat[:10]).all() and np.isfinite(xhat[10:]).all()
    assert values(msgs, "eta_hat")[20] == np.inf


def compose(tfs: dict[str, object], frame: str) -> tuple[np.ndarray, np.ndarray]:
    """World pose (position, rotation matrix) of ``frame`` from one FrameTransforms."""
    parents = dict(FRAMES)
    chain = []
    while frame != "world":
        chain.append(tfs[frame])
        frame = parents[frame]
    pos, rot = np.zeros(3), np.eye(3)
    for tf in reversed(chain):
        q = np.array([tf.rotation.w, tf.rotation.x, tf.rotation.y, tf.rotation.z])
        r = np.zeros(9)
        mujoco.mju_quat2Mat(r, q)
        tr = np.array([tf.translation.x, tf.translation.y, tf.translation.z])
        pos, rot = pos + rot @ tr, rot @ r.reshape(3, 3)
    return pos, rot


def tf_by_child(msg: object) -> dict[str, object]:
    return {tf.child_frame_id: tf for tf in msg.transforms}


def test_default_geometry_tf(messages: dict, traj: Trajectory) -> None:
    g = DEFAULT_GEOMETRY
    assert g.arm_length == NOMINAL.L_a
    for k in (0, 50, 150):
        stamp, _, msg = messages["/tf"][k]
        row = 10 * k
        tfs = tf_by_child(msg)
        assert [(t.child_frame_id, t.parent_frame_id) for t in msg.transforms] == list(FRAMES)
        e, p, tr = traj.x[row, 0], traj.x[row, 1], traj.x[row, 4]
        pos, rot = compose(tfs, "heli")
        expected = np.array(
            [
                g.arm_length * np.cos(e) * np.cos(tr),
                g.arm_length * np.cos(e) * np.sin(tr),
                g.post_height + g.arm_length * np.sin(e),
            ]
        )
        np.testing.assert_allclose(pos, expected, atol=1e-12)
        # Positive pitch raises the front motor (+y of the heli frame).
        front = pos + rot @ np.array([0.0, g.motor_offset, 0.0])
        back = pos + rot @ np.array([0.0, -g.motor_offset, 0.0])
        assert np.sign(front[2] - back[2]) == np.sign(p)


def check_tf_against_mujoco(
    model: mujoco.MjModel, path: Path, traj: Trajectory, heli_body: str
) -> None:
    data = mujoco.MjData(model)
    adr = {j: model.joint(j).qposadr[0] for j in ("travel", "elevation", "pitch")}
    tf = decoded(path)["/tf"]
    assert len(tf) == len(traj.t[::10])
    for k in (0, 7, len(tf) - 1):
        row = 10 * k
        data.qpos[adr["travel"]] = traj.x[row, 4]
        data.qpos[adr["elevation"]] = traj.x[row, 0]
        data.qpos[adr["pitch"]] = traj.x[row, 1]
        mujoco.mj_kinematics(model, data)
        pos, rot = compose(tf_by_child(tf[k][2]), "heli")
        body = model.body(heli_body).id
        np.testing.assert_allclose(pos, data.xpos[body], atol=1e-9)
        np.testing.assert_allclose(rot, data.xmat[body].reshape(3, 3), atol=1e-9)


def test_model_geometry_tf_and_scene(tmp_path: Path) -> None:
    model = mujoco.MjModel.from_xml_string(STAND_IN_XML)
    traj = synthetic_trajectory(400)
    path = write_run(tmp_path / "model.mcap", traj, model=model)
    check_tf_against_mujoco(model, path, traj, "heli")
    scene = decoded(path)["/scene"]
    assert len(scene) == 1  # rows 0 only: 0.4 s at 1 Hz
    ents = {e.frame_id: e for e in scene[0][2].entities}
    assert set(ents) == {"base", "travel", "arm", "heli"}
    assert all(e.frame_locked for e in ents.values())
    # base plate + post, yoke, arm capsule, heli frame + rotor (the group-3 sphere is hidden)
    assert len(ents["base"].cubes) == 1 and len(ents["base"].cylinders) == 1
    assert len(ents["heli"].cubes) == 1 and len(ents["heli"].cylinders) == 1
    assert not ents["heli"].spheres
    assert ents["heli"].cylinders[0].pose.position.y == pytest.approx(0.15)


def test_real_rig_tf_and_scene(tmp_path: Path) -> None:
    rig = pytest.importorskip("heli_mj.plants.rig")
    model = rig.build_model(scene=True)
    traj = synthetic_trajectory(300)
    path = write_run(
        tmp_path / "rig.mcap",
        traj,
        model=model,
        attachments={"heli3dof.xml": rig.MODEL_XML.read_text()},
    )
    check_tf_against_mujoco(model, path, traj, "helicopter")
    ents = {e.frame_id: e for e in decoded(path)["/scene"][0][2].entities}
    assert set(ents) == {"base", "travel", "arm", "heli"}
    assert len(ents["heli"].cylinders) >= 4  # motors and propellers


def test_camera_topics(tmp_path: Path) -> None:
    path = tmp_path / "cam.mcap"
    with RunLogger(path) as log:
        log.write_camera(0.0, b"\x00\x00\x00\x01\x67", "h264")
        log.write_camera_h264(1 / 30, b"\x00\x00\x00\x01\x41")
        with pytest.raises(ValueError):
            log.write_camera(2 / 30, b"\xff\xd8", "jpeg")
        with pytest.raises(ValueError):
            log.write_camera(2 / 30, b"", "gif")
        with pytest.raises(ValueError, match="does not look like jpeg"):
            log.write_camera(2 / 30, b"\x00\x00\x00\x01\x41", "jpeg")  # H.264 called JPEG
        with pytest.raises(ValueError, match="does not look like h264"):
            log.write_camera(2 / 30, b"\xff\xd8\xff", "h264")
    msgs = decoded(path)["/camera"]
    assert read_summary(path)["topics"]["/camera"][0] == "foxglove.CompressedVideo"
    assert [m.format for _, _, m in msgs] == ["h264", "h264"]
    assert msgs[1][0] == round(1e9 / 30)
    path = tmp_path / "jpeg.mcap"
    with RunLogger(path) as log:
        log.write_camera(0.5, b"\xff\xd8\xff", "jpg")
    assert read_summary(path)["topics"]["/camera"][:2] == ("foxglove.CompressedImage", "protobuf")
    assert decoded(path)["/camera"][0][2].format == "jpeg"


def test_closed_logger_and_bad_input(tmp_path: Path, traj: Trajectory) -> None:
    log = RunLogger(tmp_path / "x.mcap")
    with pytest.raises(ValueError):
        log.log(0.0, "loud", "?")
    with pytest.raises(ValueError):
        log.log(-1.0, "info", "before the start")
    log.close()
    log.close()  # idempotent
    with pytest.raises(ValueError):
        log.write(traj, 0, 10)
    assert read_summary(tmp_path / "x.mcap")["message_count"] == 0


def test_default_metadata() -> None:
    meta = default_metadata(seed=3, design="robust", extra_key=1.5)
    assert meta["seed"] == "3" and meta["design"] == "robust" and meta["extra_key"] == "1.5"
    assert meta["plant"] == "unknown"
    rev = meta["git_revision"]
    sha = rev.removesuffix("-dirty")
    assert rev == "unknown" or (len(sha) == 40 and int(sha, 16) >= 0)
    assert all(isinstance(v, str) for v in meta.values())


@pytest.mark.parametrize("compression", ["lz4", "zstd", "none"])
def test_every_write_path_gives_the_same_file(
    tmp_path: Path, traj: Trajectory, compression: str
) -> None:
    """The chunk path (numpy blocks into mcap's private chunk builder) and the public path
    (numpy-encoded messages, one Writer.add_message each) write exactly the file that
    messages built with the protobuf library and Writer.add_message give. This is the
    test that fails if the private members the chunk path relies on behave differently."""
    model = mujoco.MjModel.from_xml_string(STAND_IN_XML)
    files = {}
    for path in ("protobuf", "public", "chunk"):
        out = write_run(
            tmp_path / f"{path}.mcap",
            traj,
            model=model,
            compression=compression,
            write_path=path,
            blocks=700,
        )
        files[path] = out.read_bytes()
    assert files["chunk"] == files["protobuf"]
    assert files["public"] == files["protobuf"]
    assert read_summary(tmp_path / "chunk.mcap")["message_count"] > 6 * N


# --------------------------------------------------------------------------- encoders

# doubles whose encoding is easy to get wrong: zeros of both signs, NaN, infinities,
# the smallest subnormal, the largest double
AWKWARD = np.array(
    [0.0, -0.0, 1.0, -1.5, np.nan, np.inf, -np.inf, 5e-324, 1.7976931348623157e308, 1e-300, 12.0]
)


def awkward(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    return np.where(
        rng.random(shape) < 0.5, rng.choice(AWKWARD, size=shape), rng.standard_normal(shape)
    )


def test_flat_message_bytes_are_serialize_to_string() -> None:
    # 20 doubles and 2 bools: fields 16-22 have two-byte tags
    spec = FlatMessage(
        "heli_mj.Test",
        (
            Field("t", unit="s"),
            *(Field(f"v{i}") for i in range(19)),
            Field("a", "bool"),
            Field("b", "bool"),
        ),
    )
    rng = np.random.default_rng(3)
    n = 400
    doubles = awkward(rng, (n, 20))
    bools = rng.random((n, 2)) < 0.5
    buf, size = spec.encode_block(doubles, bools)
    reference = spec.reference(doubles, bools)
    # the wire format counted by hand: 15 one-byte and 7 two-byte tags, 8-byte doubles,
    # one-byte bools; every field present (proto2 optional fields, all set)
    assert size == 15 + 7 * 2 + 20 * 8 + 2 * 1
    assert {len(r) for r in reference} == {size}
    assert [buf[i * size : (i + 1) * size] for i in range(n)] == reference
    # parsed by the protobuf library, bit for bit (NaN stays NaN, -0.0 stays -0.0)
    back = [spec.message_class.FromString(r) for r in reference[:50]]
    got = np.array([[getattr(m, f) for f in spec.double_names] for m in back])
    np.testing.assert_array_equal(got.view(np.uint64), doubles[:50].view(np.uint64))
    assert [[m.a, m.b] for m in back] == bools[:50].tolist()


def test_flat_message_schema_is_a_protobuf_descriptor() -> None:
    spec = SCALAR_SPECS["/heli/command"]
    fds = descriptor_pb2.FileDescriptorSet.FromString(spec.descriptor_set())
    (fdp,) = fds.file
    assert fdp.syntax == "proto2" and fdp.package == "heli_mj"
    pool = descriptor_pool.DescriptorPool()
    pool.Add(fdp)
    desc = pool.FindMessageTypeByName("heli_mj.Command")
    assert tuple(f.name for f in desc.fields) == SCALAR_FIELDS["/heli/command"]
    assert [f.number for f in desc.fields] == list(range(1, len(desc.fields) + 1))
    assert {f.name for f in desc.fields if f.type == FieldDescriptor.TYPE_BOOL} == {
        "saturated_front",
        "saturated_back",
    }
    with pytest.raises(ValueError, match="before bool"):
        FlatMessage("a.B", (Field("x", "bool"), Field("y")))
    with pytest.raises(ValueError, match="duplicate"):
        FlatMessage("a.B", (Field("x"), Field("x")))
    with pytest.raises(ValueError, match="identifier"):
        Field("not a name")


def test_frame_transforms_bytes_are_serialize_to_string() -> None:
    rng = np.random.default_rng(4)
    frames = [("base", "world"), ("travel", "base"), ("camera", "travel"), ("x", "")]
    n = 300
    trans = awkward(rng, (n, len(frames), 3))
    quat = awkward(rng, (n, len(frames), 4))
    stamps = rng.integers(0, 10**13, n)
    stamps[:6] = [0, 1, 999_999_999, 10**9, 2**40, 10**9 + 1]
    data, mask = frame_transforms_rows(stamps, frames, trans, quat)
    for i in range(n):
        expected = frame_transforms_message(int(stamps[i]), frames, trans[i], quat[i])
        assert data[i][mask[i]].tobytes() == expected.SerializeToString(), i
    # proto3 leaves zeros off the wire: a row of zero poses at t = 0 is just the names,
    # empty timestamps and empty vectors
    data, mask = frame_transforms_rows(
        np.zeros(1, dtype=np.int64), [("a", "b")], np.zeros((1, 1, 3)), np.zeros((1, 1, 4))
    )
    # transforms: tag + len; timestamp, translation, rotation: tag + 0; two one-char names
    assert data[0][mask[0]].tobytes() == bytes([0x0A, 12, 0x0A, 0, 0x12, 1]) + b"b" + bytes(
        [0x1A, 1]
    ) + b"a" + bytes([0x22, 0, 0x2A, 0])


# --------------------------------------------------------------------------- write paths


def test_chunk_path_private_members_and_pin() -> None:
    """The chunk path's private members exist, and the pin says where it was tested."""
    assert mcap_blocks.TESTED_MCAP[0] <= mcap_blocks.mcap_version() < mcap_blocks.TESTED_MCAP[1]
    w = Writer(io.BytesIO())
    w.start()
    for name in mcap_blocks.PRIVATE_MEMBERS:
        assert hasattr(w, name), name
    builder = w._Writer__chunk_builder
    for name in (
        "record_writer",
        "message_indices",
        "num_messages",
        "message_start_time",
        "message_end_time",
    ):
        assert hasattr(builder, name), name
    assert mcap_blocks.chunk_path_available(w)
    pyproject = (Path(__file__).resolve().parent.parent / "pyproject.toml").read_text()
    (low, high) = mcap_blocks.TESTED_MCAP
    assert f'"mcap>={low[0]}.{low[1]},<{high[0]}.{high[1]}"' in pyproject


def test_without_private_members_the_public_path_is_used(
    tmp_path: Path, traj: Trajectory, monkeypatch
) -> None:
    w = Writer(io.BytesIO())
    w.start()
    del w._Writer__chunk_builder  # as in a release that renamed it
    assert not mcap_blocks.chunk_path_available(w)
    monkeypatch.setattr(mcap_blocks, "_warned", False)
    with pytest.warns(RuntimeWarning, match="message by message"):
        assert mcap_blocks.BlockAppender(w, "auto").path == "public"
    with pytest.raises(ValueError, match="private members"):
        mcap_blocks.BlockAppender(w, "chunk")
    # an mcap outside the tested range: the logger falls back by itself, same file
    fast = write_run(tmp_path / "fast.mcap", traj).read_bytes()
    monkeypatch.setattr(mcap_blocks, "mcap_version", lambda: (1, 7))
    with RunLogger(tmp_path / "probe.mcap") as log:
        assert log.write_path == "public"
    assert write_run(tmp_path / "slow.mcap", traj).read_bytes() == fast


def test_blocks_and_single_messages_share_a_chunk() -> None:
    """A block on a channel between single add_message calls keeps the index in order."""

    def write(mixed: bool) -> bytes:
        buf = io.BytesIO()
        w = Writer(buf, compression=CompressionType.NONE)
        w.start()
        sid = w.register_schema("x", "", b"")
        cid = w.register_channel("/x", "", sid)
        blocks = mcap_blocks.BlockAppender(w, "chunk" if mixed else "public")
        w.add_message(cid, log_time=5, data=b"a", publish_time=5, sequence=0)
        block = blocks.new_block(3, 2)
        block[:, blocks.header :] = np.frombuffer(b"bbccdd", dtype=np.uint8).reshape(3, 2)
        blocks.add_fixed(cid, 1, np.array([1, 9, 3]), block)
        w.add_message(cid, log_time=2, data=b"e", publish_time=2, sequence=4)
        w.finish()
        return buf.getvalue()

    assert write(True) == write(False)


# --------------------------------------------------------------------------- new topics


def test_reference_and_command_path_topics(messages: dict, traj: Trajectory) -> None:
    ref, cmd = messages["/heli/reference"], messages["/heli/command"]
    assert len(ref) == N and SCALAR_FIELDS["/heli/reference"][0] == "t"
    np.testing.assert_array_equal(values(ref, "elevation_rad"), traj.r[:, 0])
    np.testing.assert_array_equal(values(ref, "travel_rate_rad_s"), traj.r[:, 5])
    np.testing.assert_allclose(
        values(ref, "elevation_deg"), np.where(traj.t >= 0.5, 5.0, 0.0), rtol=1e-15
    )
    np.testing.assert_allclose(values(ref, "travel_deg"), np.degrees(0.1 * traj.t), rtol=1e-15)
    # the state and reference share field names, so they plot together
    assert set(SCALAR_FIELDS["/heli/reference"]) < set(SCALAR_FIELDS["/heli/state"])
    for i, side in enumerate(("front", "back")):
        np.testing.assert_array_equal(values(cmd, f"u_ctrl_{side}"), traj.u_ctrl[:, i])
        np.testing.assert_array_equal(values(cmd, f"u0_{side}"), traj.u0[:, i])
    clipped = values(cmd, "u_ctrl_front") != values(cmd, "u0_front")
    np.testing.assert_array_equal(clipped, np.abs(traj.u_ctrl[:, 0]) > 15.0)
    assert clipped.any()


def test_controller_topic_flattens_the_declared_signals(messages: dict, traj: Trajectory) -> None:
    ctl = messages["/controller"]
    names = [f.name for f in ctl[0][2].DESCRIPTOR.fields]
    # SIGNAL_SHAPES: xhat (4,), fhat (2,), s (2,), eta_hat (), pitch_ref ()
    assert names == [
        "t",
        "xhat_0",
        "xhat_1",
        "xhat_2",
        "xhat_3",
        "fhat_0",
        "fhat_1",
        "s_0",
        "s_1",
        "eta_hat",
        "pitch_ref",
    ]
    np.testing.assert_array_equal(values(ctl, "xhat_2"), traj.signals["xhat"][:, 2])
    np.testing.assert_array_equal(values(ctl, "fhat_1"), traj.signals["fhat"][:, 1])
    np.testing.assert_array_equal(values(ctl, "eta_hat"), traj.signals["eta_hat"])


def test_controller_topic_from_declared_shapes(tmp_path: Path) -> None:
    shapes = {"gain": (), "k": (2, 3), "missing": (2,)}
    traj = Trajectory.empty(30, signals={"gain": (), "k": (2, 3)})
    traj.t[:] = np.arange(30) * DT
    traj.signals["gain"][:] = np.arange(30.0)
    traj.signals["k"][:] = np.arange(30 * 6.0).reshape(30, 2, 3)
    path = tmp_path / "ctl.mcap"
    with RunLogger(path, signal_shapes=shapes) as log:
        log.write(traj, 0, 30)
    ctl = decoded(path)["/controller"]
    names = [f.name for f in ctl[0][2].DESCRIPTOR.fields]
    assert names == [
        "t",
        "gain",
        "k_0_0",
        "k_0_1",
        "k_0_2",
        "k_1_0",
        "k_1_1",
        "k_1_2",
        "missing_0",
        "missing_1",
    ]
    np.testing.assert_array_equal(values(ctl, "k_1_0"), traj.signals["k"][:, 1, 0])
    np.testing.assert_array_equal(values(ctl, "gain"), np.arange(30.0))
    assert np.isnan(values(ctl, "missing_1")).all()  # declared but not recorded
    # a controller without signals has no /controller topic
    path = tmp_path / "none.mcap"
    with RunLogger(path, signal_shapes={}) as log:
        log.write(traj, 0, 30)
    assert "/controller" not in read_summary(path)["topics"]
    with pytest.raises(ValueError, match="duplicate"):
        controller_message({"a": (2,), "a_0": ()})


def test_units_in_channel_metadata(run_file: Path, messages: dict) -> None:
    units = read_summary(run_file)["units"]
    assert units["/heli/state"]["elevation_deg"] == "deg"
    assert units["/heli/state"]["pitch_rate_rad_s"] == "rad/s"
    assert units["/heli/state"]["t"] == "s"
    assert units["/heli/command"]["u_ctrl_front"] == "V"
    assert units["/heli/command"]["force_back"] == "N"
    assert units["/heli/reference"]["travel_rad"] == "rad"
    assert units["/fault"]["f0_back"] == "V"
    assert units["/controller"]["xhat_3"] == "rad/s" and units["/controller"]["fhat_0"] == "V"
    assert "s_0" not in units["/controller"]  # unknown units are left out
    assert units["/tf"] == {"translation": "m"}
    # every unit names a field of the topic's message
    for topic in (*SCALAR_FIELDS, "/controller"):
        fields = {d.name for d in messages[topic][0][2].DESCRIPTOR.fields}
        assert units[topic] and set(units[topic]) <= fields, topic


def camera_world_pose(tf_msg: object) -> tuple[np.ndarray, np.ndarray]:
    tfs = tf_by_child(tf_msg)
    pos, rot = compose({k: v for k, v in tfs.items() if k != "camera"}, "travel")
    cam = tfs["camera"]
    assert cam.parent_frame_id == "travel"
    q = np.array([cam.rotation.w, cam.rotation.x, cam.rotation.y, cam.rotation.z])
    r = np.zeros(9)
    mujoco.mju_quat2Mat(r, q)
    tr = np.array([cam.translation.x, cam.translation.y, cam.translation.z])
    return pos + rot @ tr, rot @ r.reshape(3, 3)


@pytest.mark.parametrize("which", ["stand-in", "rig"])
def test_camera_frame_in_tf(tmp_path: Path, which: str) -> None:
    """The camera frame is MuJoCo's camera pose, turned into the optical frame."""
    if which == "rig":
        rig = pytest.importorskip("heli_mj.plants.rig")
        model = rig.build_model(scene=True)
        target = None  # the rig's track camera is fixed on the travel body, aimed by xyaxes
    else:
        model = mujoco.MjModel.from_xml_string(STAND_IN_XML)
        target = "heli"  # moves with elevation: the camera pose changes with the angles
    traj = synthetic_trajectory(300)
    path = write_run(tmp_path / "cam.mcap", traj, model=model)
    tf = decoded(path)["/tf"]
    data = mujoco.MjData(model)
    cam = model.camera("track").id
    for k in (0, 13, len(tf) - 1):
        row = 10 * k
        for joint, col in (("travel", 4), ("elevation", 0), ("pitch", 1)):
            data.qpos[model.joint(joint).qposadr[0]] = traj.x[row, col]
        mujoco.mj_forward(model, data)
        pos, rot = camera_world_pose(tf[k][2])
        np.testing.assert_allclose(pos, data.cam_xpos[cam], atol=1e-9)
        # optical frame: x right, y down, z forward = MuJoCo's camera x, -y, -z
        np.testing.assert_allclose(
            rot, data.cam_xmat[cam].reshape(3, 3) @ np.diag([1, -1, -1]), atol=1e-9
        )
        if target is None:
            continue
        # and the camera looks at its target body (targetbody mode): +z points at it
        look = data.xpos[model.body(target).id] - pos
        np.testing.assert_allclose(rot[:, 2], look / np.linalg.norm(look), atol=1e-9)


def test_camera_frame_id_and_no_camera_without_a_model(tmp_path: Path, messages: dict) -> None:
    assert "camera" not in {t.child_frame_id for t in messages["/tf"][0][2].transforms}
    path = tmp_path / "cam.mcap"
    with RunLogger(path, model=mujoco.MjModel.from_xml_string(STAND_IN_XML)) as log:
        assert log.frames[-1] == ("camera", "travel")
        log.write_camera(0.0, b"\x00\x00\x00\x01\x67", "h264")
    assert decoded(path)["/camera"][0][2].frame_id == "camera"
    no_cam = STAND_IN_XML.replace('<camera name="track"', '<camera name="other"')
    with RunLogger(tmp_path / "x.mcap", model=mujoco.MjModel.from_xml_string(no_cam)) as log:
        assert log.frames == FRAMES


# --------------------------------------------------------------------------- events


def hand_made(n: int = 100) -> Trajectory:
    """10 ms rows; stop contact at rows 10-19 (elevation) and 90-99 (pitch, to the end);
    front motor at +12 V on rows 30-39 and -12 V on 50-54; back command clipped on 60-69."""
    traj = Trajectory.empty(n)
    traj.t[:] = np.arange(n) * 0.01
    traj.contact[10:20, 0] = True
    traj.contact[90:, 1] = True
    traj.u[:] = 3.0
    traj.u[30:40, 0] = 12.0
    traj.u[50:55, 0] = -12.0
    traj.u_ctrl[:] = 3.0
    traj.u0[:] = 3.0
    traj.u_ctrl[60:70, 1] = 20.0
    traj.u0[60:70, 1] = 15.0
    return traj


def test_run_events_of_a_hand_made_run() -> None:
    sc = Scenario(
        "test",
        (
            FaultComponent.drift(1, (0.5,), onset=0.25, end=0.7),
            FaultComponent.stuck(0, 2.0, onset=0.6),
            FaultComponent.loe(0, 0.5, onset=5.0),
        ),
    )  # after the run: left out
    events = run_events(hand_made(), sc, u_max=12.0)
    times = [round(e[0], 9) for e in events]
    assert times == sorted(times)
    got = [(round(t, 9), level, text.split(" (")[0]) for t, level, text in events]
    assert got == [
        (0.10, "warning", "elevation at its stop"),
        (0.20, "info", "elevation off its stop"),
        (0.25, "warning", "fault on: back motor, drift"),
        (0.30, "warning", "front motor saturated"),
        (0.40, "info", "front motor out of saturation"),
        (0.50, "warning", "front motor saturated"),
        (0.55, "info", "front motor out of saturation"),
        (0.60, "warning", "fault on: front motor, stuck"),
        (0.60, "info", "back command changed by the command path"),
        (0.70, "info", "fault off: back motor, drift"),
        (0.70, "info", "back command passed unchanged again"),
        (0.90, "warning", "pitch at its stop"),  # still at the stop at the end: no end
    ]
    assert "after 0.100 s" in events[1][2]
    assert "stuck at 2 V" in events[7][2]
    # no scenario, no limit: only the trajectory's own episodes
    assert len(run_events(hand_made())) == 5


def test_run_events_lists_at_most_max_episodes() -> None:
    traj = hand_made(200)
    traj.u[:, 1] = np.where(np.arange(200) % 4 == 0, 12.0, 0.0)  # 50 one-row episodes
    events = [e for e in run_events(traj, None, 12.0, max_episodes=3) if "back motor" in e[2]]
    assert len(events) == 3 * 2 + 1
    assert "50 episodes in all (25.0 % of the run); only the first 3" in events[-1][2]
    assert episodes(np.array([1, 1, 0, 1, 0, 0, 1], dtype=bool)) == [(0, 2), (3, 4), (6, 7)]
    assert episodes(np.zeros(3, dtype=bool)) == []


def test_log_events_writes_them_at_their_times(tmp_path: Path) -> None:
    traj = hand_made()
    events = run_events(traj, None, 12.0)
    path = tmp_path / "events.mcap"
    with RunLogger(path) as log:
        log.write(traj, 0, traj.n)
        assert log.log_events(events) == len(events)
    logs = decoded(path)["/log"]
    assert [m[0] for m in logs] == [round(t * 1e9) for t, _, _ in events]
    assert [m.message for _, _, m in logs] == [text for _, _, text in events]
    assert [m.level for _, _, m in logs] == [3 if lv == "warning" else 2 for _, lv, _ in events]
    assert {m.name for _, _, m in logs} == {"heli-mj/events"}


# --------------------------------------------------------------------------- killed files


def test_read_summary_recovers_a_cut_file(tmp_path: Path, traj: Trajectory) -> None:
    whole = write_run(tmp_path / "whole.mcap", traj, blocks=250).read_bytes()
    total = read_summary(tmp_path / "whole.mcap")["message_count"]
    # the footer (29 bytes before the closing magic) says where the summary starts
    summary_start = int.from_bytes(whole[-37 + 9 : -37 + 17], "little")
    offsets = sorted(
        {*np.linspace(0, len(whole) - 1, 41).astype(int).tolist(), summary_start, len(whole) - 30}
    )
    cut = tmp_path / "cut.mcap"
    counts = {}
    for offset in offsets:
        cut.write_bytes(whole[:offset])
        s = read_summary(cut)  # never raises
        assert s["recovered"] and s["note"], offset
        counts[offset] = s["message_count"]
        assert s["message_count"] == sum(v[2] for v in s["topics"].values())
    seq = list(counts.values())
    assert seq == sorted(seq)  # a longer prefix never holds fewer messages
    assert 0 == seq[0] and max(seq) <= total
    # cut where the summary starts: every chunk is there
    assert counts[summary_start] == total
    cut.write_bytes(whole[: summary_start // 2])
    s = read_summary(cut)
    assert 0 < s["message_count"] < total
    assert s["note"] == (
        f"file was not closed; read {s['message_count']} messages up to "
        f"t = {s['end_ns'] / 1e9:.3f} s (the last complete chunk)"
    )
    with pytest.raises(ValueError, match="not an MCAP file"):
        (tmp_path / "junk.mcap").write_bytes(b"hello world")
        read_summary(tmp_path / "junk.mcap")


KILLED_WRITER = """
import os, signal, sys
sys.path.insert(0, {tests!r})
from test_mcap_log import synthetic_trajectory
from heli_mj.records.mcap import RunLogger, default_metadata
traj = synthetic_trajectory(1000)
log = RunLogger({path!r}, metadata=default_metadata(seed=1))
for start in range(0, 750, 250):
    log.write(traj, start, start + 250)
log.log(0.9, "info", "in the open chunk: lost")
os.kill(os.getpid(), signal.SIGKILL)
"""


def test_a_killed_writer_leaves_every_written_block(tmp_path: Path) -> None:
    path = tmp_path / "killed.mcap"
    code = KILLED_WRITER.format(tests=str(Path(__file__).resolve().parent), path=str(path))
    proc = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        timeout=120,
        env={**os.environ, "MUJOCO_GL": "egl"},
    )
    assert proc.returncode == -signal.SIGKILL, proc.stderr.decode()[-2000:]
    s = read_summary(path)
    assert s["recovered"]
    for topic in SCALAR_FIELDS:
        assert s["topics"][topic][2] == 750, topic
    assert s["topics"]["/tf"][2] == 75
    assert s["end_ns"] == round(749 * DT * 1e9)
    assert s["note"] == (
        "file was not closed; read "
        f"{s['message_count']} messages up to t = 0.749 s "
        "(the last complete chunk)"
    )
    assert s["metadata"]["heli-mj"]["heli_mj_version"]


# --------------------------------------------------------------------------- layout


def mcap_fields(path: Path) -> dict[str, set[str]]:
    """topic -> field paths of its schema (nested fields joined with '.')."""
    out = {}
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    for ch in summary.channels.values():
        schema = summary.schemas[ch.schema_id]
        pool = descriptor_pool.DescriptorPool()
        for fdp in descriptor_pb2.FileDescriptorSet.FromString(schema.data).file:
            pool.Add(fdp)
        out[ch.topic] = {f.name for f in pool.FindMessageTypeByName(schema.name).fields}
    return out


@pytest.mark.parametrize("with_fhat", [True, False])
def test_layout_matches_the_mcap_it_is_for(tmp_path: Path, with_fhat: bool) -> None:
    signals = dict(SIGNAL_SHAPES) if with_fhat else {"u_eq": (2,)}
    traj = synthetic_trajectory(300)
    traj = Trajectory(
        **{**traj.__dict__, "signals": {k: np.zeros((300, *s)) for k, s in signals.items()}}
    )
    path = write_run(
        tmp_path / "run.mcap",
        traj,
        model=mujoco.MjModel.from_xml_string(STAND_IN_XML),
        signal_shapes=signals,
    )
    with RunLogger(tmp_path / "cam.mcap") as log:
        log.write_camera(0.0, b"\x00\x00\x00\x01\x67", "h264")
    layout = run_layout(signals, camera=True)
    assert set(layout) == {"configById", "globalVariables", "userNodes", "playbackConfig", "layout"}
    ids = panel_ids(layout)
    assert len(ids) == len(set(ids)) and set(ids) == set(layout["configById"])
    assert {i.split("!")[0] for i in ids} <= PANEL_TYPES
    assert all("!" in i for i in ids)

    def check(node: object) -> None:
        if isinstance(node, str):
            return
        assert node["direction"] in ("row", "column")
        assert 0 <= node.get("splitPercentage", 50) <= 100
        check(node["first"])
        check(node["second"])

    check(layout["layout"])
    fields = mcap_fields(path)
    fields.update(mcap_fields(tmp_path / "cam.mcap"))
    paths = plot_paths(layout)
    assert paths
    for value in paths:
        topic, field = value.split(".", 1)
        assert field in fields[topic], value
    for cfg in layout["configById"].values():
        for p in cfg.get("paths", []):
            assert p["enabled"] is True and p["timestampMethod"] == "receiveTime"
    assert ("Plot!fault" in ids) == with_fhat
    assert {"/fault.f0_front", "/ftc/estimate.fhat_back"} <= set(paths) or not with_fhat
    assert {f"/heli/command.{k}_front" for k in ("u_ctrl", "u0", "applied")} <= set(paths)
    cfg3d = layout["configById"]["3D!rig"]
    assert cfg3d["followTf"] == "world" and cfg3d["topics"]["/scene"]["visible"]
    assert {"world"} | {f for pair in FRAMES for f in pair} >= {cfg3d["followTf"]}
    assert layout["configById"]["Image!camera"]["imageMode"]["imageTopic"] == "/camera"
    assert layout["configById"]["RosOut!log"]["topicToRender"] == "/log"
    for topic in ("/scene", "/camera", "/log", "/tf"):
        assert topic in fields
    assert "Image!camera" not in panel_ids(run_layout(signals, camera=False))


def test_write_and_attach_layout(tmp_path: Path, traj: Trajectory) -> None:
    layout = run_layout(SIGNAL_SHAPES)
    target = tmp_path / LAYOUT_FILE
    assert write_layout(target, layout) == target
    assert json.loads(target.read_text()) == layout
    assert [p.name for p in tmp_path.iterdir()] == [LAYOUT_FILE]  # no temporary left
    path = tmp_path / "run.mcap"
    with RunLogger(path) as log:
        log.attach_layout(layout)
        log.write(traj, 0, 10)
    with open(path, "rb") as f:
        (att,) = list(make_reader(f).iter_attachments())
    assert (att.name, att.media_type) == (LAYOUT_FILE, "application/json")
    assert json.loads(att.data) == layout
