"""The topic table of the MCAP log: topic names, the flat scalar messages and their columns.

The scalar topics (``/heli/state``, ``/heli/reference``, ``/heli/command``,
``/ftc/estimate``, ``/fault`` and the controller's ``/controller``) are flat protobuf
messages (:class:`~heli_mj.records.protobuf_rows.FlatMessage`) whose fields are listed
here once, with their units; :func:`scalar_columns` fills them from a trajectory in the
same field order. The units also go into each channel's metadata
(:func:`channel_metadata`), where :func:`channel_units` reads them back. The package
docstring (:mod:`heli_mj.records.mcap`) describes every field.
"""

from __future__ import annotations

import contextlib
import json
from collections.abc import Mapping

import numpy as np

from ..protobuf_rows import Field, FlatMessage
from ..trajectory import Trajectory

__all__ = [
    "SCALAR_FIELDS",
    "SCALAR_SPECS",
    "TOPICS",
    "TOPIC_CAMERA",
    "TOPIC_COMMAND",
    "TOPIC_CONTROLLER",
    "TOPIC_ESTIMATE",
    "TOPIC_FAULT",
    "TOPIC_LOG",
    "TOPIC_REFERENCE",
    "TOPIC_SCENE",
    "TOPIC_STATE",
    "TOPIC_TF",
    "channel_metadata",
    "channel_units",
    "controller_message",
    "scalar_columns",
]

TOPIC_STATE = "/heli/state"
TOPIC_REFERENCE = "/heli/reference"
TOPIC_COMMAND = "/heli/command"
TOPIC_ESTIMATE = "/ftc/estimate"
TOPIC_FAULT = "/fault"
TOPIC_CONTROLLER = "/controller"
TOPIC_TF = "/tf"
TOPIC_SCENE = "/scene"
TOPIC_CAMERA = "/camera"
TOPIC_LOG = "/log"
TOPICS = (
    TOPIC_STATE,
    TOPIC_REFERENCE,
    TOPIC_COMMAND,
    TOPIC_ESTIMATE,
    TOPIC_FAULT,
    TOPIC_CONTROLLER,
    TOPIC_TF,
    TOPIC_SCENE,
    TOPIC_CAMERA,
    TOPIC_LOG,
)


_UNIT_SUFFIX = (
    ("_rate_rad_s", "rad/s"),
    ("_rate_deg_s", "deg/s"),
    ("_rad", "rad"),
    ("_deg", "deg"),
)


def _angle_field(name: str) -> Field:
    unit = next((u for suffix, u in _UNIT_SUFFIX if name.endswith(suffix)), "")
    return Field(name, unit=unit)


def _joint_fields(prefix: str) -> tuple[str, ...]:
    """Field names matching :func:`_joint_columns`."""
    out = []
    for unit in ("rad", "deg"):
        out += [f"{prefix}elevation_{unit}", f"{prefix}pitch_{unit}"]
        out += [f"{prefix}elevation_rate_{unit}_s", f"{prefix}pitch_rate_{unit}_s"]
    return tuple(out)


_T = Field("t", unit="s")
_STATE_ANGLES = (
    "elevation_rad",
    "pitch_rad",
    "travel_rad",
    "elevation_rate_rad_s",
    "pitch_rate_rad_s",
    "travel_rate_rad_s",
    "elevation_deg",
    "pitch_deg",
    "travel_deg",
    "elevation_rate_deg_s",
    "pitch_rate_deg_s",
    "travel_rate_deg_s",
)
_SIDES = ("front", "back")

_STATE = FlatMessage(
    "heli_mj.State",
    (
        _T,
        *map(_angle_field, _STATE_ANGLES),
        Field("stop_elevation", "bool"),
        Field("stop_pitch", "bool"),
    ),
)
_REFERENCE = FlatMessage("heli_mj.Reference", (_T, *map(_angle_field, _STATE_ANGLES)))
_COMMAND = FlatMessage(
    "heli_mj.Command",
    (
        _T,
        *(
            Field(f"{kind}_{side}", unit="V")
            for kind in ("u_ctrl", "u0", "ctrl", "applied")
            for side in _SIDES
        ),
        *(Field(f"force_{side}", unit="N") for side in _SIDES),
        *(Field(f"saturated_{side}", "bool") for side in _SIDES),
    ),
)
_ESTIMATE = FlatMessage(
    "heli_mj.Estimate",
    (
        _T,
        *map(_angle_field, _joint_fields("xhat_") + _joint_fields("y_")),
        Field("fhat_front", unit="V"),
        Field("fhat_back", unit="V"),
        Field("s_1"),
        Field("s_2"),
        Field("eta_hat"),
    ),
)
_FAULT = FlatMessage(
    "heli_mj.Fault",
    (_T, *(Field(f"{kind}_{side}", unit="V") for kind in ("fa", "f0") for side in _SIDES)),
)

_FIXED_TOPICS: tuple[tuple[str, FlatMessage], ...] = (
    (TOPIC_STATE, _STATE),
    (TOPIC_REFERENCE, _REFERENCE),
    (TOPIC_COMMAND, _COMMAND),
    (TOPIC_ESTIMATE, _ESTIMATE),
    (TOPIC_FAULT, _FAULT),
)

# topic -> its message (and field names, in field-number order; ``t`` is field 1);
# /controller depends on the controller (:func:`controller_message`)
SCALAR_SPECS: dict[str, FlatMessage] = dict(_FIXED_TOPICS)
SCALAR_FIELDS: dict[str, tuple[str, ...]] = {topic: spec.names for topic, spec in _FIXED_TOPICS}

# units of the built-in designs' signals (heli_mj_controllers.designs.SIGNAL_SHAPES), used
# only where a controller declares a signal of that name and shape
_SIGNAL_UNITS: dict[str, tuple[tuple[int, ...], tuple[str, ...]]] = {
    "xhat": ((4,), ("rad", "rad", "rad/s", "rad/s")),
    "fhat": ((2,), ("V", "V")),
}


def controller_message(signal_shapes: Mapping[str, tuple[int, ...]]) -> FlatMessage | None:
    """The ``/controller`` message for a controller's declared signals (``None`` if none).

    A scalar signal ``name`` gives the field ``name``, a vector ``name_0, name_1, ...``,
    a matrix ``name_i_j`` (row-major), in declaration order after ``t``.

    Raises:
        ValueError: For a name that is not an identifier or two signals that flatten
            to the same field name (or to ``t``).
    """
    fields = [_T]
    for name, shape in signal_shapes.items():
        shape = tuple(int(s) for s in shape)
        known = _SIGNAL_UNITS.get(name)
        units = known[1] if known is not None and known[0] == shape else None
        if not shape:
            fields.append(Field(name, unit=""))
            continue
        for k, index in enumerate(np.ndindex(*shape)):
            fields.append(
                Field(name + "".join(f"_{i}" for i in index), unit=units[k] if units else "")
            )
    if len(fields) == 1:
        return None
    return FlatMessage("heli_mj.Controller", tuple(fields))


def _joint_columns(x: np.ndarray) -> np.ndarray:
    """[angles rad, rates rad/s, angles deg, rates deg/s] from rows of [e, p, e', p']."""
    x = np.asarray(x, dtype=float)[:, :4]
    return np.column_stack([x, np.rad2deg(x)])


def _angle_columns(x: np.ndarray) -> np.ndarray:
    """The :data:`_STATE_ANGLES` columns from rows of ``[e, p, e', p', lambda, lambda']``."""
    x = np.asarray(x, dtype=float)
    angles = x[:, [0, 1, 4, 2, 3, 5]]
    return np.column_stack([angles, np.rad2deg(angles)])


def channel_metadata(units: Mapping[str, str]) -> dict[str, str]:
    """A channel's metadata that carries its units: ``{"units": "<JSON field -> unit>"}``."""
    return {"units": json.dumps(dict(units))} if units else {}


def channel_units(metadata: Mapping[str, str]) -> dict[str, str]:
    """The units in a channel's metadata (:func:`channel_metadata`); ``{}`` if it has none."""
    with contextlib.suppress(ValueError, TypeError):
        units = json.loads(metadata.get("units", "{}"))
        if isinstance(units, dict):
            return {str(k): str(v) for k, v in units.items()}
    return {}


def scalar_columns(
    traj: Trajectory,
    sl: slice,
    t: np.ndarray,
    k_f: float,
    signals: Mapping[str, tuple[int, ...]] | None,
) -> dict[str, tuple[np.ndarray, np.ndarray | None]]:
    """Per scalar topic the ``(doubles, bools)`` columns of rows ``sl``, in field order.

    Args:
        traj: The run's trajectory.
        sl: Its rows to encode.
        t: ``traj.t[sl]``, s.
        k_f: Thrust constant, N/V, for ``force_*`` where ``traj`` has no
            ``actuator_force``.
        signals: The controller's declared signals for ``/controller`` (none: no topic).

    Returns:
        ``{topic: (doubles (n, fields), bools (n, fields) or None)}`` for the topics of
        :data:`SCALAR_SPECS` and, with signals, ``/controller``
        (:func:`controller_message`).
    """
    n = len(t)
    x = np.asarray(traj.x[sl], dtype=float)
    u_ctrl = np.asarray(traj.u_ctrl[sl], dtype=float)
    u0 = np.asarray(traj.u0[sl], dtype=float)
    v = np.asarray(traj.v[sl], dtype=float)
    u = np.asarray(traj.u[sl], dtype=float)
    force = traj.extra.get("actuator_force")
    force = np.asarray(force[sl], dtype=float).reshape(n, 2) if force is not None else k_f * u
    with np.errstate(invalid="ignore"):
        saturated = np.abs(v - u) > 1e-12

    def signal(name: str, shape: tuple[int, ...]) -> np.ndarray:
        value = traj.signals.get(name)
        size = int(np.prod(shape)) if shape else 1
        if value is None:
            return np.full((n, size), np.nan)
        return np.asarray(value[sl], dtype=float).reshape(n, size)

    out: dict[str, tuple[np.ndarray, np.ndarray | None]] = {
        TOPIC_STATE: (
            np.column_stack([t, _angle_columns(x)]),
            np.asarray(traj.contact[sl], dtype=bool).reshape(n, 2),
        ),
        TOPIC_REFERENCE: (np.column_stack([t, _angle_columns(traj.r[sl])]), None),
        TOPIC_COMMAND: (np.column_stack([t, u_ctrl, u0, v, u, force]), saturated),
        TOPIC_ESTIMATE: (
            np.column_stack(
                [
                    t,
                    _joint_columns(signal("xhat", (4,))),
                    _joint_columns(traj.y[sl]),
                    signal("fhat", (2,)),
                    signal("s", (2,)),
                    signal("eta_hat", ()),
                ]
            ),
            None,
        ),
        TOPIC_FAULT: (np.column_stack([t, v - u0, u - u0]), None),
    }
    if signals:
        out[TOPIC_CONTROLLER] = (
            np.column_stack([t, *(signal(k, s) for k, s in signals.items())]),
            None,
        )
    return out
