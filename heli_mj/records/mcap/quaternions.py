"""Quaternion algebra in ``(w, x, y, z)`` order (MuJoCo's), vectorised over leading axes.

The kinematics of the ``/tf`` frames (:mod:`heli_mj.records.mcap.kinematics`) composes
poses with these; pure functions of numpy arrays.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "axis_angle",
    "left_matrix",
    "quat_conj",
    "quat_mul",
    "quat_rotate",
    "right_matrix",
    "rot_matrix",
]


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of quaternions ``(..., 4)`` in ``(w, x, y, z)`` order."""
    a, b = np.broadcast_arrays(np.asarray(a, dtype=float), np.asarray(b, dtype=float))
    aw, ax, ay, az = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bw, bx, by, bz = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    out = np.empty(a.shape)
    out[..., 0] = aw * bw - ax * bx - ay * by - az * bz
    out[..., 1] = aw * bx + ax * bw + ay * bz - az * by
    out[..., 2] = aw * by - ax * bz + ay * bw + az * bx
    out[..., 3] = aw * bz + ax * by - ay * bx + az * bw
    return out


def left_matrix(q: np.ndarray) -> np.ndarray:
    """``L`` with ``q * p == L @ p`` for quaternions (w, x, y, z)."""
    w, x, y, z = q
    return np.array([[w, -x, -y, -z], [x, w, -z, y], [y, z, w, -x], [z, -y, x, w]])


def right_matrix(q: np.ndarray) -> np.ndarray:
    """``R`` with ``p * q == R @ p`` for quaternions (w, x, y, z)."""
    w, x, y, z = q
    return np.array([[w, -x, -y, -z], [x, w, z, -y], [y, -z, w, x], [z, y, -x, w]])


def rot_matrix(q: np.ndarray) -> np.ndarray:
    """3x3 rotation matrix of a unit quaternion (w, x, y, z)."""
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def quat_conj(q: np.ndarray) -> np.ndarray:
    """Conjugate (the inverse of a unit quaternion) ``(..., 4)`` (w, x, y, z)."""
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def quat_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vectors ``(..., 3)`` by unit quaternions ``(..., 4)`` (w, x, y, z)."""
    vq = np.concatenate([np.zeros((*v.shape[:-1], 1)), v], axis=-1)
    return quat_mul(quat_mul(q, vq), quat_conj(q))[..., 1:]


def axis_angle(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Quaternions ``(n, 4)`` (w, x, y, z) rotating by ``angle`` (n,) about unit ``axis``."""
    half = 0.5 * np.asarray(angle, dtype=float)
    return np.column_stack([np.cos(half), np.outer(np.sin(half), axis)])
