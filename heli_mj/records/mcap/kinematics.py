"""Kinematics of the rig for the MCAP log's ``/tf`` frames and ``/scene`` primitives.

The frames :data:`FRAMES` (``world -> base -> travel -> arm -> heli``, moved by the
travel, elevation and pitch joints, plus :data:`CAMERA_FRAME` with a model that has the
video's camera) and the shapes fixed to them come either from a MuJoCo model
(:class:`ModelKinematics`, poses as ``mj_kinematics`` computes them) or, without one,
from :data:`DEFAULT_GEOMETRY` (:class:`RigGeometry`, the arm length ``L_a`` of
:mod:`heli_mj_controllers.params`). Both give, per row of joint angles, each frame's
``(translation, quaternion w-x-y-z)`` in its parent.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from heli_mj_controllers.params import NOMINAL

from .quaternions import (
    axis_angle,
    left_matrix,
    quat_conj,
    quat_mul,
    quat_rotate,
    right_matrix,
    rot_matrix,
)

if TYPE_CHECKING:
    import mujoco

__all__ = [
    "CAMERA",
    "CAMERA_FRAME",
    "DEFAULT_GEOMETRY",
    "FRAMES",
    "ModelKinematics",
    "Primitive",
    "RigGeometry",
]

# (frame, parent frame) of the /tf chain; the joints that move them are travel,
# elevation and pitch.
FRAMES: tuple[tuple[str, str], ...] = (
    ("base", "world"),
    ("travel", "base"),
    ("arm", "travel"),
    ("heli", "arm"),
)
CAMERA = "track"
"""The MuJoCo camera the video is rendered from (it rides on the travel body)."""
CAMERA_FRAME = ("camera", "travel")
"""``(frame, parent)`` of the camera in ``/tf`` (only with a model that has :data:`CAMERA`)."""
# MuJoCo camera frame -> optical frame (x right, y down, z forward): half turn about x
_OPTICAL = np.array([0.0, 1.0, 0.0, 0.0])


def _vec3(a: np.ndarray) -> tuple[float, float, float]:
    return (float(a[0]), float(a[1]), float(a[2]))


def _vec4(a: np.ndarray) -> tuple[float, float, float, float]:
    return (float(a[0]), float(a[1]), float(a[2]), float(a[3]))


@dataclass(frozen=True)
class Primitive:
    """A shape fixed to one of the :data:`FRAMES` (for ``/scene``).

    Attributes:
        frame: Frame the shape is attached to.
        kind: ``"cube"``, ``"cylinder"`` (axis along local z) or ``"sphere"``.
        position: Centre in the frame, m.
        quat: Orientation in the frame, ``(w, x, y, z)``.
        size: Full extents along local x, y, z, m.
        rgba: Colour, components in [0, 1].
    """

    frame: str
    kind: str
    position: tuple[float, float, float]
    quat: tuple[float, float, float, float]
    size: tuple[float, float, float]
    rgba: tuple[float, float, float, float]


@dataclass(frozen=True)
class RigGeometry:
    """Default kinematics of the rig when no MuJoCo model is given.

    The travel axis is vertical through the top of a post of height ``post_height``;
    ``travel`` turns the ``travel`` frame about +z, ``elevation`` turns the ``arm``
    frame about -y (positive elevation raises the helicopter end, which lies along +x),
    and the ``heli`` frame sits at ``(arm_length, 0, 0)`` in ``arm`` and turns about +x
    by ``pitch`` (positive pitch raises the front motor, at +y, at ``motor_offset``).

    Attributes:
        post_height: Height of the travel/elevation pivot above the base, m.
        arm_length: Pivot to pitch axis, m (``L_a`` of Table 2).
        motor_offset: Pitch axis to each motor, m (``L_h`` of Table 2).
        counterweight_length: Pivot to the counterweight, m.
    """

    post_height: float = 0.45
    arm_length: float = NOMINAL.L_a
    motor_offset: float = NOMINAL.L_h
    counterweight_length: float = 0.45

    @property
    def frames(self) -> tuple[tuple[str, str], ...]:
        """``(frame, parent)`` of each transform (no camera: there is no model)."""
        return FRAMES

    def transforms(
        self, travel: np.ndarray, elevation: np.ndarray, pitch: np.ndarray
    ) -> list[tuple[np.ndarray, np.ndarray]]:
        """Per-row ``(translation (n, 3), quaternion (n, 4) w-x-y-z)`` for each of :data:`FRAMES`."""
        n = len(travel)
        zero = np.zeros((n, 3))
        ident = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
        post = np.tile([0.0, 0.0, self.post_height], (n, 1))
        arm = np.tile([self.arm_length, 0.0, 0.0], (n, 1))
        return [
            (zero, ident),
            (post, axis_angle(np.array([0.0, 0.0, 1.0]), travel)),
            (zero.copy(), axis_angle(np.array([0.0, -1.0, 0.0]), elevation)),
            (arm, axis_angle(np.array([1.0, 0.0, 0.0]), pitch)),
        ]

    def primitives(self) -> list[Primitive]:
        """Post, arm, counterweight, helicopter body and the two rotors."""
        ident = (1.0, 0.0, 0.0, 0.0)
        grey, dark, blue = (0.6, 0.6, 0.6, 1.0), (0.25, 0.25, 0.25, 1.0), (0.2, 0.4, 0.8, 1.0)
        length = self.arm_length + self.counterweight_length
        centre = 0.5 * (self.arm_length - self.counterweight_length)
        rotor = (0.2, 0.2, 0.01)
        return [
            Primitive("base", "cube", (0.0, 0.0, 0.01), ident, (0.3, 0.3, 0.02), dark),
            Primitive(
                "base",
                "cylinder",
                (0.0, 0.0, 0.5 * self.post_height),
                ident,
                (0.04, 0.04, self.post_height),
                grey,
            ),
            Primitive("arm", "cube", (centre, 0.0, 0.0), ident, (length, 0.025, 0.025), grey),
            Primitive(
                "arm",
                "sphere",
                (-self.counterweight_length, 0.0, 0.0),
                ident,
                (0.1, 0.1, 0.1),
                dark,
            ),
            Primitive(
                "heli", "cube", (0.0, 0.0, 0.0), ident, (0.06, 2.0 * self.motor_offset, 0.04), blue
            ),
            Primitive(
                "heli",
                "cylinder",
                (0.0, self.motor_offset, 0.04),
                ident,
                rotor,
                (0.9, 0.3, 0.2, 0.8),
            ),
            Primitive(
                "heli",
                "cylinder",
                (0.0, -self.motor_offset, 0.04),
                ident,
                rotor,
                (0.3, 0.8, 0.3, 0.8),
            ),
        ]


DEFAULT_GEOMETRY = RigGeometry()


@dataclass(frozen=True)
class _Chain:
    """The pose of a frame body in its parent frame's body: ``pre * hinge(q) * post``.

    ``pre`` and ``post`` are constant ``(position, quaternion w-x-y-z)`` poses and
    ``hinge`` is ``(joint name, anchor in its body, axis, qpos0)`` or ``None``. A hinge
    turns its body by ``q - qpos0`` about the axis through the anchor, as MuJoCo's
    ``mj_kinematics`` does.
    """

    pre: tuple[np.ndarray, np.ndarray]
    hinge: tuple[str, np.ndarray, np.ndarray, float] | None
    post: tuple[np.ndarray, np.ndarray]

    @functools.cached_property
    def _constants(self) -> tuple[np.ndarray, ...]:
        (p0, q0), (p1, q1) = self.pre, self.post
        if self.hinge is None:
            return (p0 + quat_rotate(q0, p1), quat_mul(q0, q1))
        _, anchor, axis, _ = self.hinge
        return (
            np.cross(axis, anchor),
            np.cross(axis, np.cross(axis, anchor)),
            rot_matrix(q0).T,
            left_matrix(q0).T,
            right_matrix(q1).T,
        )

    def evaluate(self, q: Mapping[str, np.ndarray], n: int) -> tuple[np.ndarray, np.ndarray]:
        """``(translation (n, 3), quaternion (n, 4))`` for the joint angles ``q``."""
        if self.hinge is None:
            p, r = self._constants
            return np.tile(p, (n, 1)), np.tile(r, (n, 1))
        name, _, axis, zero = self.hinge
        (p0, _), (p1, q1) = self.pre, self.post
        a1, a2, rot0, left0, right1 = self._constants
        half = 0.5 * (np.asarray(q[name], dtype=float) - zero)
        c, s = np.cos(half), np.sin(half)
        # hinge pose: rotation qh about the axis through the anchor
        qh = np.empty((n, 4))
        qh[:, 0] = c
        qh[:, 1:] = np.outer(s, axis)
        ph = np.outer(-2.0 * c * s, a1) - np.outer(2.0 * s * s, a2)  # anchor - R anchor
        pos = p0 + ph @ rot0
        quat = qh @ left0
        if np.any(p1 != 0.0):
            pos = pos + quat_rotate(quat, np.broadcast_to(p1, (n, 3)))
        if np.any(q1 != np.array([1.0, 0.0, 0.0, 0.0])):
            quat = quat @ right1
        return pos, quat


class ModelKinematics:
    """Frame transforms and primitives read from a MuJoCo model of the rig.

    The ``travel``, ``arm`` and ``heli`` frames are the bodies of the hinge joints
    named ``travel``, ``elevation`` and ``pitch``; ``base`` is the body named ``base``
    if there is one, else the parent of the outermost of those bodies. A missing
    ``travel`` joint makes ``travel`` coincide with ``base``. Poses are computed with
    ``mj_kinematics`` on a private ``MjData``, so nothing about a running simulation
    is touched.

    If the model has the video's camera (:data:`CAMERA`, ``"track"``), a frame
    ``camera`` with parent ``travel`` is added: the camera's pose as MuJoCo computes it
    for rendering (``mj_camlight``, which also applies a ``targetbody`` mode), turned
    into the optical frame that ``foxglove.CompressedVideo`` expects (+x right, +y down,
    +z along the view; MuJoCo's camera looks along -z with +y up, so a half turn about x).
    """

    def __init__(self, model: mujoco.MjModel) -> None:
        import mujoco

        self._mj = mujoco
        self.model = model
        self.data = mujoco.MjData(model)

        def joint(name: str) -> int:
            return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)

        j_travel, j_elev, j_pitch = joint("travel"), joint("elevation"), joint("pitch")
        if j_elev < 0 or j_pitch < 0:
            raise ValueError("model has no 'elevation' and 'pitch' joints; cannot build /tf")
        self.qadr = {
            name: (int(model.jnt_qposadr[j]) if j >= 0 else -1)
            for name, j in (("travel", j_travel), ("elevation", j_elev), ("pitch", j_pitch))
        }
        arm = int(model.jnt_bodyid[j_elev])
        heli = int(model.jnt_bodyid[j_pitch])
        travel = int(model.jnt_bodyid[j_travel]) if j_travel >= 0 else -1
        base = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "base")
        if base < 0:
            base = int(model.body_parentid[travel if travel >= 0 else arm])
        if travel < 0:
            travel = base
        self.bodies = {"world": 0, "base": base, "travel": travel, "arm": arm, "heli": heli}
        self.camera = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, CAMERA)
        self.frames: tuple[tuple[str, str], ...] = (
            FRAMES + (CAMERA_FRAME,) if self.camera >= 0 else FRAMES
        )
        # Vectorised kinematics where the model allows it (see _chain); None: per row.
        chains = [self._chain(self.bodies[parent], self.bodies[child]) for child, parent in FRAMES]
        whole = [c for c in chains if c is not None]
        self._chains: list[_Chain] | None = whole if len(whole) == len(chains) else None
        self._camera_pose = self._constant_camera() if self.camera >= 0 else None

    def _chain(self, top: int, bottom: int) -> _Chain | None:
        """The pose of body ``bottom`` in body ``top`` as fixed part, hinge, fixed part.

        ``None`` where that form does not fit: ``top`` is not an ancestor, a body on the
        way has a joint other than one hinge, or more than one of the named joints lies
        on the way. A hinge that is not one of the named joints stays at ``qpos0`` (as
        in :meth:`_poses`), so it does not move.
        """
        mj, m = self._mj, self.model
        named = {adr: name for name, adr in self.qadr.items() if adr >= 0}
        steps: list[
            tuple[np.ndarray, np.ndarray, tuple[str, np.ndarray, np.ndarray, float] | None]
        ] = []
        b = bottom
        while b != top:
            if b == 0:
                return None
            hinge = None
            count = int(m.body_jntnum[b])
            if count > 1:
                return None
            if count == 1:
                j = int(m.body_jntadr[b])
                if int(m.jnt_type[j]) != int(mj.mjtJoint.mjJNT_HINGE):
                    return None
                adr = int(m.jnt_qposadr[j])
                if adr in named:
                    hinge = (
                        named[adr],
                        np.array(m.jnt_pos[j]),
                        np.array(m.jnt_axis[j]),
                        float(m.qpos0[adr]),
                    )
            steps.append((np.array(m.body_pos[b]), np.array(m.body_quat[b]), hinge))
            b = int(m.body_parentid[b])
        steps.reverse()
        if sum(h is not None for _, _, h in steps) > 1:
            return None
        # fold the fixed steps around the hinge into two constant poses
        pre = (np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]))
        post = (np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]))
        hinge = None
        for pos, quat, h in steps:
            target = pre if hinge is None else post
            p, q = target
            p = p + quat_rotate(q, pos)
            q = quat_mul(q, quat)
            if hinge is None:
                pre = (p, q)
            else:
                post = (p, q)
            if h is not None:
                hinge = h
        return _Chain(pre, hinge, post)

    def _constant_camera(self) -> tuple[np.ndarray, np.ndarray] | None:
        """The camera's pose in the travel frame if it does not depend on the joints.

        A fixed camera on the travel body is constant, and so is the rig's ``track``
        camera, which targets a point fixed on the travel body. Checked numerically at a
        few joint angles against MuJoCo's own camera pose (``mj_camlight``).
        """
        rng = np.random.default_rng(0)
        samples = rng.uniform(-1.0, 1.0, size=(6, 3))
        samples[0] = 0.0
        pos, quat = self._camera_per_row(*samples.T)
        quat = quat * np.sign(quat[:, :1] + (quat[:, :1] == 0))  # q and -q are one rotation
        if np.ptp(pos, axis=0).max() > 1e-9 or np.ptp(quat, axis=0).max() > 1e-9:
            return None
        return pos[0], quat[0]

    def _poses(self, qpos_rows: list[dict[str, float]]) -> np.ndarray:
        """World poses ``(rows, 6, 7)`` (pos, quat w-x-y-z) of the frame bodies and the
        camera (NaN without one)."""
        mj, m, d = self._mj, self.model, self.data
        ids = [self.bodies[name] for name in ("world", "base", "travel", "arm", "heli")]
        out = np.full((len(qpos_rows), len(ids) + 1, 7), np.nan)
        quat = np.empty(4)
        for i, q in enumerate(qpos_rows):
            d.qpos[:] = m.qpos0
            for name, value in q.items():
                if self.qadr[name] >= 0:
                    d.qpos[self.qadr[name]] = value
            mj.mj_kinematics(m, d)
            out[i, :-1, :3] = d.xpos[ids]
            out[i, :-1, 3:] = d.xquat[ids]
            if self.camera >= 0:
                mj.mj_comPos(m, d)  # subtree centres, for the tracking camera modes
                mj.mj_camlight(m, d)
                mj.mju_mat2Quat(quat, d.cam_xmat[self.camera])
                out[i, -1, :3] = d.cam_xpos[self.camera]
                out[i, -1, 3:] = quat
        return out

    def _camera_per_row(
        self, travel: np.ndarray, elevation: np.ndarray, pitch: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """The camera's optical-frame pose in ``travel`` per row, from MuJoCo itself."""
        poses = self.transforms_per_row(travel, elevation, pitch)
        return poses[self.frames.index(CAMERA_FRAME)]

    def transforms(
        self, travel: np.ndarray, elevation: np.ndarray, pitch: np.ndarray
    ) -> list[tuple[np.ndarray, np.ndarray]]:
        """Per-row ``(translation, quaternion)`` of each of :attr:`frames` in its parent.

        Vectorised over the rows where the model allows it, else with
        :meth:`transforms_per_row`; the two agree to rounding (tests/test_mcap_log.py).
        """
        if self._chains is None:
            return self.transforms_per_row(travel, elevation, pitch)
        n = len(travel)
        q = {"travel": travel, "elevation": elevation, "pitch": pitch}
        out = [chain.evaluate(q, n) for chain in self._chains]
        if self.camera >= 0:
            if self._camera_pose is not None:
                pos, quat = self._camera_pose
                out.append((np.tile(pos, (n, 1)), np.tile(quat, (n, 1))))
            else:
                out.append(self._camera_per_row(travel, elevation, pitch))
        return out

    def transforms_per_row(
        self, travel: np.ndarray, elevation: np.ndarray, pitch: np.ndarray
    ) -> list[tuple[np.ndarray, np.ndarray]]:
        """:meth:`transforms` with ``mj_kinematics`` for every row (any model)."""
        rows = [
            {"travel": a, "elevation": b, "pitch": c}
            for a, b, c in zip(
                np.asarray(travel).tolist(),
                np.asarray(elevation).tolist(),
                np.asarray(pitch).tolist(),
                strict=True,
            )
        ]
        poses = self._poses(rows)
        index = {"world": 0, "base": 1, "travel": 2, "arm": 3, "heli": 4, "camera": 5}
        out = []
        for child, parent in self.frames:
            pp, pq = poses[:, index[parent], :3], poses[:, index[parent], 3:]
            cp, cq = poses[:, index[child], :3], poses[:, index[child], 3:]
            if child == "camera":
                cq = quat_mul(cq, _OPTICAL)
            inv = quat_conj(pq)
            out.append((quat_rotate(inv, cp - pp), quat_mul(inv, cq)))
        return out

    def primitives(self) -> list[Primitive]:
        """Visible geoms (groups 0-2, not planes/heightfields) as primitives of the frames."""
        mj, m, d = self._mj, self.model, self.data
        d.qpos[:] = m.qpos0
        mj.mj_kinematics(m, d)
        frame_of_body = {b: f for f, b in self.bodies.items() if f != "world"}
        out: list[Primitive] = []
        for g in range(m.ngeom):
            if int(m.geom_group[g]) > 2:
                continue
            body = int(m.geom_bodyid[g])
            while body not in frame_of_body and body != 0:
                body = int(m.body_parentid[body])
            if body == 0:
                continue  # world geoms (floor, lights' targets) are not part of the rig
            gtype = int(m.geom_type[g])
            size = np.asarray(m.geom_size[g], dtype=float)
            gpos, gquat = np.asarray(d.geom_xpos[g]), np.empty(4)
            mj.mju_mat2Quat(gquat, d.geom_xmat[g])
            if gtype == mj.mjtGeom.mjGEOM_BOX:
                kind, extent = "cube", 2.0 * size
            elif gtype == mj.mjtGeom.mjGEOM_SPHERE:
                kind, extent = "sphere", np.full(3, 2.0 * size[0])
            elif gtype == mj.mjtGeom.mjGEOM_ELLIPSOID:
                kind, extent = "sphere", 2.0 * size
            elif gtype in (mj.mjtGeom.mjGEOM_CYLINDER, mj.mjtGeom.mjGEOM_CAPSULE):
                length = 2.0 * size[1] + (
                    2.0 * size[0] if gtype == mj.mjtGeom.mjGEOM_CAPSULE else 0.0
                )
                kind, extent = "cylinder", np.array([2.0 * size[0], 2.0 * size[0], length])
            elif gtype == mj.mjtGeom.mjGEOM_MESH:
                aabb = np.asarray(m.geom_aabb[g], dtype=float)  # centre (3), half sizes (3)
                gpos = gpos + d.geom_xmat[g].reshape(3, 3) @ aabb[:3]
                kind, extent = "cube", 2.0 * aabb[3:]
            else:
                continue
            rgba = m.geom_rgba[g]
            mat = int(m.geom_matid[g])
            if mat >= 0:
                rgba = m.mat_rgba[mat]
            if rgba[3] <= 0.0:
                continue
            frame = frame_of_body[body]
            fpos, fquat = d.xpos[self.bodies[frame]], d.xquat[self.bodies[frame]]
            inv = quat_conj(np.asarray(fquat))
            pos = quat_rotate(inv, gpos - fpos)
            quat = quat_mul(inv, gquat)
            out.append(Primitive(frame, kind, _vec3(pos), _vec4(quat), _vec3(extent), _vec4(rgba)))
        return out
