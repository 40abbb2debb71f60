"""Tests for heli_mj.records.video: replayed offscreen rendering into H.264 mp4 (and /camera frames)."""

from __future__ import annotations

import os

# MuJoCo picks its GL back end when first imported: headless unless the user chose.
os.environ.setdefault("MUJOCO_GL", "egl")

import io  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

import av  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from PIL import Image  # noqa: E402

from heli_mj.records import video  # noqa: E402
from heli_mj.records.trajectory import Trajectory  # noqa: E402
from heli_mj.records.video import RenderError, VideoInfo, ensure_gl, render_video  # noqa: E402
from heli_mj.records.video import encoder as video_encoder  # noqa: E402
from heli_mj.records.video import gl as video_gl  # noqa: E402
from heli_mj.records.video import overlay as video_overlay  # noqa: E402
from heli_mj.records.video import scene as video_scene  # noqa: E402
from heli_mj.records.video import workers as video_workers  # noqa: E402

FPS = 30
W, H = 640, 480

# A stand-in for the rig with the same joint names and a "track" camera.
STAND_IN_XML = """
<mujoco>
  <visual><global offwidth="320" offheight="240"/></visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1=".2 .3 .4" rgb2=".1 .2 .3"
      width="64" height="64"/>
    <material name="grid" texture="grid" texrepeat="4 4"/>
  </asset>
  <worldbody>
    <light pos="0 0 3" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="0 0 0.05" material="grid"/>
    <camera name="side" pos="0 -2.5 0.8" xyaxes="1 0 0 0 0.2 1"/>
    <body name="base">
      <geom type="cylinder" fromto="0 0 0 0 0 0.5" size="0.03" rgba="0.7 0.7 0.7 1"/>
      <body name="yoke" pos="0 0 0.5">
        <joint name="travel" axis="0 0 1"/>
        <geom type="box" size="0.03 0.03 0.03" rgba="0.2 0.2 0.2 1"/>
        <camera name="track" pos="-0.5 -1.8 0.5" mode="targetbody" target="heli"/>
        <body name="arm">
          <joint name="elevation" axis="0 -1 0"/>
          <geom type="capsule" fromto="-0.4 0 0 0.66 0 0" size="0.015" rgba="0.9 0.9 0.9 1"/>
          <body name="heli" pos="0.66 0 0">
            <joint name="pitch" axis="1 0 0"/>
            <geom type="box" size="0.03 0.18 0.02" rgba="1 0.5 0.1 1"/>
            <geom type="cylinder" pos="0 0.18 0.04" size="0.1 0.005" rgba="0.1 0.1 0.1 1"/>
            <geom type="cylinder" pos="0 -0.18 0.04" size="0.1 0.005" rgba="0.1 0.1 0.1 1"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


@pytest.fixture(scope="module")
def gl() -> None:
    """Skip (with the one-line fix) where no offscreen OpenGL context can be made."""
    try:
        ensure_gl()
    except RenderError as err:
        pytest.skip(str(err))


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_string(STAND_IN_XML)


def swinging(seconds: float, dt: float = 0.001, *, fault_at: float = 1.0) -> Trajectory:
    """Elevation, pitch and travel sweeping through large angles; a back-motor fault."""
    n = int(round(seconds / dt))
    traj = Trajectory.empty(n, Ts=dt)
    t = traj.t
    traj.x[:] = np.column_stack(
        [
            0.5 * np.sin(2.0 * t),
            0.5 * np.sin(3.0 * t),
            np.zeros(n),
            np.zeros(n),
            0.8 * t,
            np.full(n, 0.8),
        ]
    )
    traj.u0[:] = np.column_stack([6.0 + 8.0 * np.sin(t), 5.0 + np.zeros(n)])
    fa = np.zeros((n, 2))
    fa[t >= fault_at, 1] = -2.5
    traj.v[:] = traj.u0 + fa
    traj.u[:] = np.clip(traj.v, -12.0, 12.0)
    return traj


def nal_types(unit: bytes) -> list[int]:
    """NAL unit types of an Annex B access unit, in order (scanning for start codes)."""
    out, i = [], 0
    while (j := unit.find(b"\x00\x00\x01", i)) >= 0:
        out.append(unit[j + 3] & 0x1F)
        i = j + 3
    return out


def decode(path: Path) -> tuple[list[np.ndarray], av.video.stream.VideoStream]:
    with av.open(str(path)) as container:
        stream = container.streams.video[0]
        frames = [f.to_ndarray(format="rgb24") for f in container.decode(stream)]
        return frames, stream


def test_short_video_frames_size_and_content(
    gl: None, model: mujoco.MjModel, tmp_path: Path
) -> None:
    traj = swinging(2.0)
    info = render_video(model, traj, tmp_path / "out" / "run.mp4", fps=FPS)
    assert isinstance(info, VideoInfo)
    assert info.frames == 60 and info.seconds == pytest.approx(2.0)
    assert info.path.exists() and info.wall_s > 0
    frames, stream = decode(info.path)
    assert stream.codec_context.name == "h264"
    assert stream.codec_context.pix_fmt == "yuv420p"
    assert len(frames) == FPS * 2  # exact: round(fps * n * dt) frames
    assert frames[0].shape == (H, W, 3)
    for frame in frames[::15]:
        assert frame.std() > 15.0  # not blank
    # The rig moves: compare the part of the picture below the overlay.
    a, b = frames[0][120:].astype(float), frames[20][120:].astype(float)
    assert np.abs(a - b).mean() > 2.0
    # Still frames of one pose are (almost) identical there.
    still = traj.truncate(300)
    still.x[:] = still.x[0]
    info = render_video(model, still, tmp_path / "still.mp4", fps=FPS, overlay=False)
    frames, _ = decode(info.path)
    assert len(frames) == 9
    assert np.abs(frames[1].astype(float) - frames[8].astype(float)).mean() < 1.0


def test_frame_count_follows_duration() -> None:
    for n, dt, fps, expected in (
        (2000, 0.001, 30, 60),
        (1234, 0.001, 30, 37),
        (500, 0.002, 25, 25),
        (1, 0.001, 30, 1),
    ):
        traj = Trajectory.empty(n)
        traj.t[:] = np.arange(n) * dt
        times, rows = video_scene.frame_rows(traj, fps)
        assert len(times) == len(rows) == expected
        np.testing.assert_allclose(times, np.arange(expected) / fps)
        # nearest row to each frame time
        assert np.all(np.abs(traj.t[rows] - times) <= dt / 2 + 1e-12)


def test_replay_leaves_model_alone(gl: None, model: mujoco.MjModel, tmp_path: Path) -> None:
    before = (
        model.vis.global_.offwidth,
        model.vis.quality.offsamples,
        model.geom_size.copy(),
        model.qpos0.copy(),
    )
    render_video(model, swinging(0.2), tmp_path / "a.mp4")
    assert (model.vis.global_.offwidth, model.vis.quality.offsamples) == before[:2]
    np.testing.assert_array_equal(model.geom_size, before[2])
    np.testing.assert_array_equal(model.qpos0, before[3])


def test_on_frame_h264_access_units(gl: None, model: mujoco.MjModel, tmp_path: Path) -> None:
    got: list[tuple[float, bytes]] = []
    info = render_video(
        model, swinging(2.0), tmp_path / "b.mp4", on_frame=lambda t, d: got.append((t, d))
    )
    assert len(got) == info.frames == 60
    np.testing.assert_allclose([t for t, _ in got], np.arange(60) / FPS, atol=1e-9)
    types = [nal_types(d) for _, d in got]
    assert all(d.startswith(b"\x00\x00\x00\x01") or d.startswith(b"\x00\x00\x01") for _, d in got)
    assert types[0] == [7, 8, 5]  # exactly SPS, PPS, IDR slice: no SEI in front
    assert types[30] == [7, 8, 5]  # a keyframe every second, with its SPS/PPS
    assert 5 not in types[1] and 1 in types[1] and 7 not in types[1]
    assert all(6 not in t for t in types)  # no SEI
    # The Annex B stream alone decodes to the same number of frames.
    with av.open(io.BytesIO(b"".join(d for _, d in got)), format="h264") as c:
        assert sum(1 for _ in c.decode(video=0)) == 60


def test_on_frame_jpeg(gl: None, model: mujoco.MjModel, tmp_path: Path) -> None:
    got: list[tuple[float, bytes]] = []
    render_video(
        model,
        swinging(0.5),
        tmp_path / "c.mp4",
        frame_format="jpeg",
        on_frame=lambda t, d: got.append((t, d)),
    )
    assert len(got) == 15
    img = Image.open(io.BytesIO(got[3][1]))
    assert img.format == "JPEG" and img.size == (W, H)
    assert got[3][0] == pytest.approx(3 / FPS)


def test_real_rig(gl: None, tmp_path: Path) -> None:
    rig = pytest.importorskip("heli_mj.plants.rig")
    model = rig.build_model(scene=True)
    info = render_video(model, swinging(1.0), tmp_path / "rig.mp4", camera="track")
    frames, _ = decode(info.path)
    assert len(frames) == 30 and frames[0].shape == (H, W, 3)
    assert frames[0].std() > 15.0
    assert np.abs(frames[0][120:].astype(float) - frames[29][120:].astype(float)).mean() > 1.0


def test_bad_arguments(model: mujoco.MjModel, tmp_path: Path) -> None:
    traj = swinging(0.1)
    with pytest.raises(ValueError, match="even"):
        render_video(model, traj, tmp_path / "x.mp4", width=641)
    with pytest.raises(ValueError, match="frame_format"):
        render_video(model, traj, tmp_path / "x.mp4", frame_format="gif")
    with pytest.raises(ValueError, match="camera"):
        render_video(model, traj, tmp_path / "x.mp4", camera="nope")
    empty = mujoco.MjModel.from_xml_string("<mujoco><worldbody/></mujoco>")
    with pytest.raises(ValueError, match="elevation"):
        render_video(empty, traj, tmp_path / "x.mp4")


def test_ensure_gl_error_is_one_line(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    def broken(*args: object, **kwargs: object) -> None:
        raise mujoco.FatalError("gladLoadGL error\nsecond line of a long story")

    monkeypatch.setattr(mujoco, "Renderer", broken)
    monkeypatch.setattr(video_gl, "_loaded_backend", lambda: None)
    monkeypatch.setenv("MUJOCO_GL", "egl")
    with pytest.raises(RenderError) as err:
        ensure_gl()
    message = str(err.value)
    assert "\n" not in message
    assert message.startswith("no EGL display available (MUJOCO_GL=egl)")
    assert "libegl1" in message and "MUJOCO_GL=osmesa" in message
    assert isinstance(err.value, RuntimeError)
    monkeypatch.setenv("MUJOCO_GL", "osmesa")
    with pytest.raises(RenderError, match="libosmesa6"):
        ensure_gl()
    # MuJoCo imported before MUJOCO_GL was set: say so, not "install EGL".
    monkeypatch.setattr(video_gl, "_loaded_backend", lambda: "glfw")
    monkeypatch.setenv("MUJOCO_GL", "egl")
    with pytest.raises(RenderError, match="before the first 'import mujoco'") as err:
        ensure_gl()
    assert "\n" not in str(err.value)
    # render_video reports the same way before writing anything.
    model = mujoco.MjModel.from_xml_string(STAND_IN_XML)
    with pytest.raises(RenderError):
        render_video(model, swinging(0.1), tmp_path / "never.mp4")
    assert not (tmp_path / "never.mp4").exists()


def test_callback_error_propagates(gl: None, model: mujoco.MjModel, tmp_path: Path) -> None:
    calls = []

    def fail(t: float, data: bytes) -> None:
        calls.append(t)
        if len(calls) == 3:
            raise OSError("disk full")

    with pytest.raises(OSError, match="disk full"):
        render_video(model, swinging(2.0), tmp_path / "d.mp4", frame_format="jpeg", on_frame=fail)
    assert len(calls) == 3


def test_workers_make_the_same_video(gl: None, model: mujoco.MjModel, tmp_path: Path) -> None:
    """Frame k shows row k whichever process drew it: 1 and 2 workers, same pixels, same bytes."""
    traj = swinging(2.0)
    units: dict[int, list[bytes]] = {1: [], 2: []}
    videos = {}
    for workers in (1, 2):
        info = render_video(
            model,
            traj,
            tmp_path / f"w{workers}.mp4",
            workers=workers,
            on_frame=lambda t, d, w=workers: units[w].append(d),
        )
        assert info.workers == workers and info.frames == 60 and not info.interrupted
        videos[workers], _ = decode(info.path)
    assert len(videos[1]) == len(videos[2]) == 60
    for a, b in zip(videos[1], videos[2], strict=True):
        np.testing.assert_array_equal(a, b)
    assert units[1] == units[2]  # the encoder is deterministic too
    # and the frames are in time order: consecutive frames differ little, distant ones more
    step = np.abs(videos[2][30].astype(float) - videos[2][31].astype(float)).mean()
    jump = np.abs(videos[2][30].astype(float) - videos[2][50].astype(float)).mean()
    assert step < jump


def test_auto_workers(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(video_workers, "available_cores", lambda: 2)
    assert video_workers.auto_workers(600) == 1  # two cores: render here, encode in a thread
    monkeypatch.setattr(video_workers, "available_cores", lambda: 4)
    assert video_workers.auto_workers(60) == 1  # too short to pay for a process
    assert video_workers.auto_workers(200) == 2
    assert video_workers.auto_workers(600) == 3  # a core left for the encoder
    monkeypatch.setattr(video_workers, "available_cores", lambda: 16)
    assert video_workers.auto_workers(6000) == 4


@pytest.mark.parametrize("workers", [1, 2])
def test_stop_requested_leaves_no_file(
    gl: None, model: mujoco.MjModel, tmp_path: Path, workers: int
) -> None:
    import multiprocessing

    path = tmp_path / "stopped.mp4"
    path.write_bytes(b"the previous, complete video")
    polls = []

    def stop() -> bool:
        polls.append(1)
        return len(polls) > 10

    got: list[float] = []
    info = render_video(
        model,
        swinging(8.0),
        path,
        workers=workers,
        stop_requested=stop,
        frame_format="jpeg",
        on_frame=lambda t, d: got.append(t),
    )
    assert info.interrupted and info.frames == 10 and info.seconds == pytest.approx(10 / FPS)
    assert path.read_bytes() == b"the previous, complete video"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["stopped.mp4"]  # no partial file
    assert len(got) <= 10
    assert not multiprocessing.active_children()  # the workers are gone


def test_failed_render_leaves_no_file(gl: None, model: mujoco.MjModel, tmp_path: Path) -> None:
    def fail(t: float, data: bytes) -> None:
        raise OSError("disk full")

    with pytest.raises(OSError, match="disk full"):
        render_video(model, swinging(1.0), tmp_path / "e.mp4", on_frame=fail)
    assert list(tmp_path.iterdir()) == []


WORKER_PARENT = """
import os, sys, time
os.environ.setdefault("MUJOCO_GL", "egl")
import multiprocessing
sys.path.insert(0, {tests!r})
from test_video import STAND_IN_XML, swinging
import mujoco
from heli_mj.records.video import render_video

def on_frame(t, data):
    if t == 0.0:
        print(" ".join(str(p.pid) for p in multiprocessing.active_children()), flush=True)
        time.sleep(60)

if __name__ == "__main__":
    model = mujoco.MjModel.from_xml_string(STAND_IN_XML)
    render_video(model, swinging(20.0), sys.argv[1], workers=2, on_frame=on_frame,
                 frame_format="jpeg")
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="parent-death signal: Linux")
def test_workers_die_with_their_parent(gl: None, tmp_path: Path) -> None:
    """kill -9 of the rendering process takes its render workers down (no orphans)."""
    import signal
    import subprocess
    import time

    script = tmp_path / "parent.py"
    script.write_text(WORKER_PARENT.format(tests=str(Path(__file__).parent)))
    proc = subprocess.Popen(
        [sys.executable, str(script), str(tmp_path / "v.mp4")], stdout=subprocess.PIPE, text=True
    )
    try:
        assert proc.stdout is not None
        pids = [int(p) for p in proc.stdout.readline().split()]
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    assert len(pids) == 2

    def alive(pid: int) -> bool:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return False
        return not Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0] == "Z"

    deadline = time.monotonic() + 10.0
    while any(alive(p) for p in pids) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not any(alive(p) for p in pids)
    assert not (tmp_path / "v.mp4").exists()


def test_overlay_shows_command_fault_and_applied_input() -> None:
    text = video_overlay.Overlay(W, H, 12.0)
    lines = text.lines(
        10.0,
        np.array([-9.0, 3.2]),
        np.array([0.0, 12.0]),
        np.array([0.0, 13.5]),
        np.array([9.0, -1.25]),
    )
    rows = ["".join(piece for piece, _ in line) for line in lines]
    assert rows[0].startswith("t =  10.00 s") and "fault active" in rows[0]
    assert rows[1].split() == ["command", "fault", "applied"]
    assert rows[2].split() == ["front", "-9.00", "+9.00", "+0.00", "V"]
    assert rows[3].split() == ["back", "+3.20", "-1.25", "+12.00", "V", "SAT"]
    calm = text.lines(
        1.0, np.array([2.0, 2.0]), np.array([2.0, 2.0]), np.array([2.0, 2.0]), np.zeros(2)
    )
    assert "no fault" in "".join(p for p, _ in calm[0])
    assert not any("SAT" in p for line in calm for p, _ in line)
    # drawn: the box is darker than the picture, the text brighter
    rgb = np.full((H, W, 3), 120, np.uint8)
    text.draw(rgb, lines)
    box = rgb[: len(lines) * (text.size + 5), :300]
    assert box.min() < 60 and box.max() > 200
    assert (rgb[H // 2 :] == 120).all()


def test_scene_model_wraps_the_runs_rig() -> None:
    rig = pytest.importorskip("heli_mj.plants.rig")
    spec = rig.build_spec(mismatch=rig.Mismatch(counterweight_offset=0.05))
    scene = video.scene_model(spec)
    bare = spec.compile()
    assert scene.nlight >= 1 and bare.nlight == 0
    floor = scene.geom("floor")
    assert floor.type[0] == mujoco.mjtGeom.mjGEOM_PLANE
    scene.camera("track")
    # the run's own geometry (the shifted counterweight), not the nominal rig's
    cw = scene.body("counterweight").pos
    np.testing.assert_allclose(cw, bare.body("counterweight").pos, atol=1e-6)
    assert abs(cw[0] - rig.build_model(scene=True).body("counterweight").pos[0]) > 0.04
    # MJCF text (what the run job attaches to its MCAP) works the same
    again = video.scene_model(spec.to_xml())
    np.testing.assert_allclose(again.body_pos, scene.body_pos, atol=1e-6)


def test_a_full_disk_after_the_last_frame_ends_the_render(
    gl: None, model: mujoco.MjModel, tmp_path: Path, monkeypatch
) -> None:
    """Issue 22, item 2: the encoder's thread failing after it took the end marker (the
    mp4 closed on a full disk) waited for a second marker while the caller waited for it:
    ``run`` hung in its video phase. Now the error reaches the caller and no file stays."""
    import errno
    import threading

    class FullOnClose:
        def __init__(self, container) -> None:
            self._c, self._failed = container, False

        def __getattr__(self, name):
            return getattr(self._c, name)

        def close(self) -> None:
            if not self._failed:
                self._failed = True
                raise OSError(errno.ENOSPC, "No space left on device")
            self._c.close()

    real_init = video_encoder.Encoder.__init__

    def init(self, *a, **kw) -> None:
        real_init(self, *a, **kw)
        self.container = FullOnClose(self.container)

    monkeypatch.setattr(video_encoder.Encoder, "__init__", init)
    raised: list[BaseException] = []

    def render() -> None:
        try:
            render_video(model, swinging(0.3), tmp_path / "full.mp4", workers=1)
        except BaseException as exc:  # noqa: BLE001 - handed to the test
            raised.append(exc)

    t = threading.Thread(target=render, daemon=True)
    t.start()
    t.join(60.0)
    assert not t.is_alive(), "render_video hung after the encoder failed"
    assert len(raised) == 1 and isinstance(raised[0], OSError), raised
    assert raised[0].errno == errno.ENOSPC
    assert list(tmp_path.iterdir()) == []
