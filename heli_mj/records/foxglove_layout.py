"""A Foxglove layout for a run's MCAP file (:mod:`heli_mj.records.mcap`).

:func:`run_layout` returns the layout as the JSON object that Foxglove's layout menu
writes with "Export..." and reads with "Import from file...". That object is the app's
``LayoutData``: ``configById`` (panel id -> config), ``layout`` (a react-mosaic tree
whose leaves are panel ids and whose inner nodes are ``{direction, first, second,
splitPercentage}``), ``globalVariables``, ``userNodes`` and ``playbackConfig``. A panel
id is ``"<type>!<name>"``. Panel configs are merged shallowly with the panel's defaults,
so every plot path carries its own ``enabled`` and ``timestampMethod``.

The panels:

* Plot "Angles": elevation and pitch (deg) with their references;
* Plot "Travel": travel (deg) with its reference;
* Plot "Commands": per motor the controller's output ``u_ctrl``, the command ``u0``
  after the command path and the applied input ``u``;
* Plot "Fault vs estimate": per motor the composite fault ``f0`` and its estimate
  ``fhat`` (only for a controller that declares ``fhat``);
* 3D "Rig": display frame ``world``, ``/tf`` frames and the ``/scene`` primitives;
* Image "Camera": the video on ``/camera`` (when the run has one);
* Log "Events": ``/log``.

Plots use ``receiveTime``, which is the MCAP log time (the simulation time). Foxglove
does not load a layout from an MCAP file by itself, and nothing documented makes it do
so. So the run writes this file beside its MCAP (:func:`write_layout`) and also attaches
it to the MCAP (:meth:`~heli_mj.records.mcap.RunLogger.attach_layout`), so that the
file describes itself.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from .files import atomic_write

__all__ = ["LAYOUT_FILE", "PANEL_TYPES", "panel_ids", "plot_paths", "run_layout", "write_layout"]

LAYOUT_FILE = "foxglove-layout.json"
"""The layout's file name beside a run's MCAP (and its attachment name)."""

PANEL_TYPES = frozenset(
    {
        "3D",
        "Image",
        "Plot",
        "RawMessages",
        "RosOut",
        "StateTransitions",
        "Indicator",
        "Gauge",
        "Table",
        "Tab",
        "SourceInfo",
        "GlobalVariableSliderPanel",
        "NodePlayground",
    }
)
"""Panel type ids of the Foxglove app (the part of a panel id before ``!``)."""

_MOTOR_COLOURS = {
    "front": ("#1f77b4", "#6baed6", "#08306b"),
    "back": ("#d62728", "#fc9272", "#67000d"),
}


def _path(value: str, label: str, color: str | None = None, **extra: Any) -> dict[str, Any]:
    out: dict[str, Any] = {
        "value": value,
        "enabled": True,
        "timestampMethod": "receiveTime",
        "label": label,
    }
    if color is not None:
        out["color"] = color
    out.update(extra)
    return out


def _plot(title: str, paths: Sequence[dict[str, Any]], y_label: str) -> dict[str, Any]:
    return {
        "paths": list(paths),
        "showLegend": True,
        "legendDisplay": "floating",
        "showPlotValuesInLegend": False,
        "showXAxisLabels": True,
        "showYAxisLabels": True,
        "isSynced": True,
        "xAxisVal": "timestamp",
        "yAxisLabel": y_label,
        "foxglovePanelTitle": title,
    }


def _stack(ids: Sequence[str], direction: str = "column") -> Any:
    """A mosaic tree giving each of ``ids`` an equal share along ``direction``."""
    if len(ids) == 1:
        return ids[0]
    return {
        "direction": direction,
        "first": ids[0],
        "second": _stack(ids[1:], direction),
        "splitPercentage": round(100.0 / len(ids), 2),
    }


def run_layout(
    signals: Mapping[str, Any] | None = None, *, camera: bool = True, travel: bool = True
) -> dict[str, Any]:
    """The layout of a run (module docstring) as Foxglove's exported-layout JSON object.

    Args:
        signals: The controller's declared signals (``name -> shape``); the fault plot
            is added when it has ``fhat``. ``None``: no fault plot.
        camera: Whether the run has video on ``/camera`` (adds the Image panel).
        travel: Whether to plot travel (the analytic model has no travel axis).

    Returns:
        ``{"configById", "globalVariables", "userNodes", "playbackConfig", "layout"}``.
    """
    configs: dict[str, dict[str, Any]] = {}
    state, ref = "/heli/state", "/heli/reference"
    configs["Plot!angles"] = _plot(
        "Angles",
        [
            _path(f"{state}.elevation_deg", "elevation", "#1f77b4"),
            _path(f"{ref}.elevation_deg", "elevation reference", "#1f77b4", lineSize=1),
            _path(f"{state}.pitch_deg", "pitch", "#ff7f0e"),
            _path(f"{ref}.pitch_deg", "pitch reference", "#ff7f0e", lineSize=1),
        ],
        "deg",
    )
    plots = ["Plot!angles"]
    if travel:
        configs["Plot!travel"] = _plot(
            "Travel",
            [
                _path(f"{state}.travel_deg", "travel", "#2ca02c"),
                _path(f"{ref}.travel_deg", "travel reference", "#2ca02c", lineSize=1),
            ],
            "deg",
        )
        plots.append("Plot!travel")
    command_paths = []
    for side, (c_ctrl, c_u0, c_u) in _MOTOR_COLOURS.items():
        command_paths += [
            _path(f"/heli/command.u_ctrl_{side}", f"{side} controller output", c_ctrl),
            _path(f"/heli/command.u0_{side}", f"{side} command (after command path)", c_u0),
            _path(f"/heli/command.applied_{side}", f"{side} applied", c_u),
        ]
    configs["Plot!commands"] = _plot("Commands", command_paths, "V")
    plots.append("Plot!commands")
    if signals is not None and "fhat" in signals:
        fault_paths = []
        for side, (c_f0, c_fhat, _) in _MOTOR_COLOURS.items():
            fault_paths += [
                _path(f"/fault.f0_{side}", f"{side} fault f0", c_f0),
                _path(f"/ftc/estimate.fhat_{side}", f"{side} estimate fhat", c_fhat),
            ]
        configs["Plot!fault"] = _plot("Fault vs estimate", fault_paths, "V")
        plots.append("Plot!fault")
    configs["3D!rig"] = {
        "followTf": "world",
        "followMode": "follow-pose",
        "scene": {
            "transforms": {"showLabel": True, "editable": False},
            "backgroundColor": "#1e1e24",
        },
        "topics": {"/scene": {"visible": True}, "/tf": {"visible": True}},
        "layers": {
            "grid": {
                "layerId": "foxglove.Grid",
                "instanceId": "grid",
                "visible": True,
                "frameId": "world",
                "size": 4,
                "divisions": 16,
            }
        },
        "cameraState": {
            "distance": 3.0,
            "perspective": True,
            "phi": 60,
            "thetaOffset": 45,
            "target": [0, 0, 0],
            "targetOffset": [0, 0, 0.6],
            "targetOrientation": [0, 0, 0, 1],
            "fovy": 45,
            "near": 0.01,
            "far": 500,
        },
        "foxglovePanelTitle": "Rig",
    }
    views = ["3D!rig"]
    if camera:
        configs["Image!camera"] = {
            "imageMode": {"imageTopic": "/camera"},
            "foxglovePanelTitle": "Camera",
        }
        views.append("Image!camera")
    configs["RosOut!log"] = {
        "topicToRender": "/log",
        "minLogLevel": 1,
        "searchTerms": [],
        "foxglovePanelTitle": "Events",
    }
    right = {
        "direction": "column",
        "first": _stack(views, "row"),
        "second": "RosOut!log",
        "splitPercentage": 70,
    }
    return {
        "configById": configs,
        "globalVariables": {},
        "userNodes": {},
        "playbackConfig": {"speed": 1},
        "layout": {
            "direction": "row",
            "first": _stack(plots),
            "second": right,
            "splitPercentage": 50,
        },
    }


def panel_ids(layout: Mapping[str, Any]) -> list[str]:
    """Every panel id in the layout's mosaic (and in its tab panels' layouts)."""

    def leaves(node: Any) -> list[str]:
        if node is None:
            return []
        if isinstance(node, str):
            return [node]
        return leaves(node["first"]) + leaves(node["second"])

    ids = leaves(layout.get("layout"))
    for key, cfg in layout.get("configById", {}).items():
        if key.split("!", 1)[0] == "Tab":
            for tab in cfg.get("tabs", []):
                ids += leaves(tab.get("layout"))
    return ids


def plot_paths(layout: Mapping[str, Any]) -> list[str]:
    """The message paths of every Plot panel (``"/topic.field"``)."""
    return [
        p["value"]
        for key, cfg in layout.get("configById", {}).items()
        if key.split("!", 1)[0] == "Plot"
        for p in cfg.get("paths", [])
    ]


def write_layout(path: str | Path, layout: Mapping[str, Any]) -> Path:
    """Write ``layout`` as JSON to ``path`` atomically (temporary name, then rename)."""
    return atomic_write(path, json.dumps(layout, indent=2) + "\n")
