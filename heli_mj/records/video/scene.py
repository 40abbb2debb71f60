"""The scene of a video and what a frame shows of the run: poses, cheap settings, sky.

:func:`scene_model` puts the run's rig into ``assets/scene.xml``; :func:`frame_rows` and
:func:`frame_qpos` say which recorded row and which pose each frame shows;
:func:`fast_scene`, :func:`cheap_floor` and :class:`Backdrop` turn off or replace what a
software renderer pays most for.
"""

from __future__ import annotations

import mujoco
import numpy as np

from heli_mj.records.trajectory import Trajectory

__all__ = [
    "Backdrop",
    "cheap_floor",
    "fast_scene",
    "frame_qpos",
    "frame_rows",
    "qpos_addresses",
    "scene_model",
]


def scene_model(rig: mujoco.MjSpec | str) -> mujoco.MjModel:
    """The rig of a run inside ``assets/scene.xml``: floor, light and visual settings.

    A run's model is the bare rig (``build_spec(params, mismatch)``, no floor or light);
    its video should show it in the scene. The scene's ``<include>`` of the rig is
    resolved to *this* rig, so a mismatch that moves visible parts (the counterweight)
    shows in the video.

    Args:
        rig: The run's ``MjSpec`` or its MJCF text (``spec.to_xml()``, which the run
            job also attaches to its MCAP log).

    Returns:
        The compiled scene, for :func:`render_video`. Simulate with the spec's own
        model: the MJCF round trip rounds the solved numbers (to about 1e-7).
    """
    from heli_mj.plants.rig import MODEL_XML, SCENE_XML

    xml = rig.to_xml() if isinstance(rig, mujoco.MjSpec) else str(rig)
    scene = SCENE_XML.read_text()
    if f'file="{MODEL_XML.name}"' not in scene:
        raise ValueError(f"{SCENE_XML.name} does not include {MODEL_XML.name}")
    return mujoco.MjSpec.from_string(scene, include={MODEL_XML.name: xml.encode()}).compile()


def frame_rows(traj: Trajectory, fps: float) -> tuple[np.ndarray, np.ndarray]:
    """Frame times (from ``t[0]``, step ``1/fps``) and the nearest trajectory rows.

    The trajectory covers ``n * dt`` seconds (row ``k`` holds over
    ``[t[k], t[k+1])``), so it gets ``round(fps * n * dt)`` frames.
    """
    n = traj.n
    if n == 0:
        return np.zeros(0), np.zeros(0, dtype=int)
    dt = traj.dt if n > 1 else 1.0 / fps
    frames = max(1, int(round(fps * n * dt)))
    times = traj.t[0] + np.arange(frames) / fps
    idx = np.clip(np.searchsorted(traj.t, times), 1, n - 1) if n > 1 else np.zeros(frames, int)
    if n > 1:
        left = idx - 1
        idx = np.where(np.abs(traj.t[left] - times) <= np.abs(traj.t[idx] - times), left, idx)
    return times, idx.astype(int)


def qpos_addresses(model: mujoco.MjModel) -> dict[str, int]:
    out = {}
    for name in ("travel", "elevation", "pitch"):
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        if jid < 0 and name != "travel":
            raise ValueError(f"model has no joint named {name!r}")
        out[name] = int(model.jnt_qposadr[jid]) if jid >= 0 else -1
    return out


def frame_qpos(model: mujoco.MjModel, traj: Trajectory, rows: np.ndarray) -> np.ndarray:
    """``qpos`` of every frame (``qpos0`` with the recorded travel, elevation and pitch)."""
    qadr = qpos_addresses(model)
    qpos = np.repeat(model.qpos0[None, :], len(rows), axis=0)
    x = traj.x[rows]
    if qadr["travel"] >= 0:
        travel = x[:, 4]
        qpos[:, qadr["travel"]] = np.where(np.isfinite(travel), travel, model.qpos0[qadr["travel"]])
    qpos[:, qadr["elevation"]] = np.nan_to_num(x[:, 0])
    qpos[:, qadr["pitch"]] = np.nan_to_num(x[:, 1])
    return qpos


def fast_scene(renderer: mujoco.Renderer) -> None:
    """Turn off what a software renderer pays most for and a rig video does not need."""
    flags = renderer.scene.flags
    for flag in ("mjRND_SHADOW", "mjRND_REFLECTION", "mjRND_SKYBOX", "mjRND_FOG", "mjRND_HAZE"):
        if hasattr(mujoco.mjtRndFlag, flag):
            flags[getattr(mujoco.mjtRndFlag, flag)] = 0


def cheap_floor(model: mujoco.MjModel, half_size: float | None) -> None:
    """Draw infinite world planes as finite squares (most of the fill-rate cost).

    A plane's third size is the grid it is drawn with (its texture is separate): the
    scene's 5 cm grid is 3600 quads over a 3 m square, a quarter of the frame's render
    time, for a lighting that directional lights (the scene's) make uniform anyway.
    The square is drawn as 2 x 2 quads (the same pixels to within one or two a frame).
    """
    if half_size is None:
        return
    for g in range(model.ngeom):
        if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE and model.geom_bodyid[g] == 0:
            size = model.geom_size[g]
            if size[0] <= 0 or size[0] > half_size:
                size[0] = half_size
            if size[1] <= 0 or size[1] > half_size:
                size[1] = half_size
            size[2] = max(size[0], size[1])


class Backdrop:
    """A sky gradient painted where nothing was drawn (exact black).

    A skybox costs a software renderer a full-screen textured pass; the rig's lit
    materials never come out as pure black (ambient light), so the empty background
    can be found and filled afterwards for a fraction of that cost.
    """

    def __init__(
        self,
        width: int,
        height: int,
        top: tuple[int, int, int] = (78, 118, 158),
        bottom: tuple[int, int, int] = (18, 28, 40),
    ) -> None:
        ramp = np.linspace(0.0, 1.0, height)[:, None]
        column = (1.0 - ramp) * np.array(top) + ramp * np.array(bottom)
        image = np.repeat(column[:, None, :], width, axis=1).astype(np.uint8)
        self.rows = image.reshape(height, width * 3)
        self.scratch = np.empty_like(self.rows)

    def paint(self, rgb: np.ndarray) -> None:
        """Fill the pure-black pixels of ``rgb`` (H, W, 3) in place."""
        empty = (rgb[..., 0] | rgb[..., 1] | rgb[..., 2]) == 0
        # Byte mask 0xFF at empty pixels; rgb |= sky & mask (empty pixels are 0). Three
        # times faster than np.copyto(..., where=) or boolean indexing.
        mask = np.repeat(empty, 3, axis=1).view(np.uint8)
        np.negative(mask, out=mask)
        np.bitwise_and(self.rows, mask, out=self.scratch)
        flat = rgb.reshape(self.rows.shape)
        np.bitwise_or(flat, self.scratch, out=flat)
