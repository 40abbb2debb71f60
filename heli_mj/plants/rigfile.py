"""Rig files: a rig as a TOML file, ``--rig FILE`` (docs/rigs.md, "Rig files").

::

    # heli-mj rig file (docs/rigs.md)
    name = "my-lab-rig"                 # required, printable
    description = "what this rig is"    # optional
    base = "trento"                     # required: a preset name, or a path to another
                                        # rig file (relative to this file)
    [set]                               # optional: any `heli-mj run --list-settings` name
    K_f = 0.52                          # = value, in that name's unit
    elev_damping = 0.05
    [thrust_table]                      # optional: the motors' measured voltage-to-thrust map
    voltage_V = [-12.0, -4.0, 0.0, 4.0, 12.0]   # per motor, strictly increasing, 2 to 64
    thrust_N = [-3.1, -0.6, 0.0, 1.3, 5.6]      # the thrust there, N (or equivalent_V)

``heli-mj identify`` writes such files; every preset can be written as one and read back
equal (:func:`preset_text`). A ``[set]`` name is a plant parameter (``HeliParams``, of
those the base rig leaves free) or a MuJoCo option (``heli_mj.plants.rig.Mismatch``, which
becomes one of the rig's own effects). Bad input raises :class:`RigFileError`, one line
``file: where: what``.

``[thrust_table]`` replaces the rig's voltage-to-thrust map by a table
(:class:`heli_mj.actuation.thrust_map.ThrustTable`): linear between its points and
beyond them along its end segments. Its column is either ``thrust_N``, the measured
thrust of one motor in N, turned into the equivalent voltage ``q = F / K_f`` with the
rig's ``K_f`` (after ``[set]``), or ``equivalent_V``, ``q`` itself. A table in a file
replaces its base's; the C1 map's ``[set]`` names (``thrust_knee_V``,
``thrust_knee_reverse_V``, ``thrust_reverse_ratio``) cannot be set beside one.

A run on a rig file records the file's text and sha256 in ``config.json`` and writes the
rig, flattened onto its preset, beside it as ``rig.toml`` for the replay
(:func:`rig_record`, :func:`flattened_text`).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from pathlib import Path
from typing import Any

from pydantic import ValidationError, field_validator

from heli_mj.actuation.thrust_map import ThrustTable
from heli_mj.plants.presets import PRESETS, PresetError, RigPreset, register_rig_file_loader
from heli_mj_controllers.validation import Finite, Model, Name, one_line

HEADER = "# heli-mj rig file (docs/rigs.md)\n"
MAX_CHAIN = 8  # rig files based on rig files, at most this deep


class RigFileError(PresetError):
    """A rig file that cannot be read or does not describe a rig (one line)."""


C1_NAMES = ("thrust_knee_V", "thrust_knee_reverse_V", "thrust_reverse_ratio")
"""The ``[set]`` names that shape the C1 thrust map, which a table replaces."""


class ThrustTableModel(Model):
    """A rig file's ``[thrust_table]`` (module docstring): the voltages and one column."""

    voltage_V: list[Finite]
    thrust_N: list[Finite] | None = None
    equivalent_V: list[Finite] | None = None


class RigFileModel(Model):
    """The rig file's table (module docstring)."""

    name: Name
    description: str = ""
    base: Name
    set: dict[str, float] = {}
    thrust_table: ThrustTableModel | None = None

    @field_validator("set", mode="before")
    @classmethod
    def _numbers(cls, table: Any) -> Any:
        if isinstance(table, dict):
            for k, v in table.items():
                if isinstance(v, bool) or not isinstance(v, int | float):
                    raise ValueError(f"{k}: expected a number, got {v!r}")
                if not math.isfinite(v):
                    raise ValueError(f"{k}: expected a finite number, got {v!r}")
            return {k: float(v) for k, v in table.items()}
        return table

    @field_validator("description")
    @classmethod
    def _printable(cls, text: str) -> str:
        if not text.isprintable():
            raise ValueError("must be printable text on one line")
        return text


def is_rig_file(name: Any) -> bool:
    """``name`` names a rig file (a path ending in .toml), not a preset."""
    return isinstance(name, str | Path) and str(name).endswith(".toml")


def _names() -> tuple[set[str], set[str]]:
    from heli_mj.plants.rig import Mismatch
    from heli_mj_controllers.params import HeliParams

    return {f.name for f in dataclasses.fields(HeliParams)}, set(Mismatch.fields())


def read_model(path: str | Path) -> tuple[RigFileModel, str]:
    """The validated table of the rig file ``path`` and its text."""
    from heli_mj_controllers.tomlfile import read_toml

    data, text = read_toml(path, "rig", RigFileError)
    try:
        return RigFileModel.model_validate(data), text
    except ValidationError as exc:
        raise RigFileError(one_line(exc, str(path), RigFileModel)) from None


def _chain(path: Path, seen: tuple[Path, ...] = ()) -> tuple[str, dict[str, float], RigFileModel]:
    """(root preset, the merged [set] of the chain, this file's model whose
    ``thrust_table`` is the chain's: its own, or the nearest base's)."""
    resolved = path.resolve()
    if resolved in seen:
        raise RigFileError(f"{path}: base: the rig files are based on each other in a circle")
    if len(seen) >= MAX_CHAIN:
        raise RigFileError(f"{path}: base: more than {MAX_CHAIN} rig files based on each other")
    model, _ = read_model(path)
    params, options = _names()
    unknown = [k for k in model.set if k not in params and k not in options]
    if unknown:
        raise RigFileError(
            f"{path}: set.{unknown[0]}: unknown name; expected a plant parameter "
            "or a MuJoCo option of heli-mj run --list-settings"
        )
    if is_rig_file(model.base):
        base = Path(model.base)
        base = base if base.is_absolute() else path.parent / base
        root, merged, base_model = _chain(base, (*seen, resolved))
        if model.thrust_table is None and base_model.thrust_table is not None:
            model = model.model_copy(update={"thrust_table": base_model.thrust_table})
    elif model.base in PRESETS:
        root, merged = model.base, {}
    else:
        raise RigFileError(
            f"{path}: base: unknown rig {model.base!r}; expected one of "
            f"{', '.join(PRESETS)} or a rig file (.toml)"
        )
    table = model.thrust_table
    if table is not None:
        where = f"{path}: thrust_table"
        if (table.thrust_N is None) == (table.equivalent_V is None):
            raise RigFileError(
                f"{where}: expected one column beside voltage_V, thrust_N (N) or "
                "equivalent_V (V), not " + ("both" if table.thrust_N is not None else "neither")
            )
        clash = [k for k in C1_NAMES if k in {**merged, **model.set}]
        if clash:
            raise RigFileError(
                f"{path}: set.{clash[0]}: shapes the C1 thrust map, which the rig's "
                "[thrust_table] replaces; give one of the two"
            )
    return root, {**merged, **model.set}, model


def _table(model: RigFileModel, K_f: float, path: str | Path) -> ThrustTable | None:
    """The chain's thrust table, its column as equivalent voltage (``thrust_N / K_f``)."""
    t = model.thrust_table
    if t is None:
        return None
    q = t.equivalent_V if t.thrust_N is None else [f / K_f for f in t.thrust_N]
    try:
        return ThrustTable(tuple(t.voltage_V), tuple(q or ()))
    except ValueError as exc:
        raise RigFileError(f"{path}: thrust_table: {exc}") from None


def resolve(path: str | Path) -> tuple[str, dict[str, float], RigFileModel]:
    """``(preset name, every [set] value of the chain, this file's model)``."""
    return _chain(Path(path))


def load_preset(path: str | Path) -> RigPreset:
    """The rig of the file ``path`` as a :class:`RigPreset` (its ``name`` is the path, so
    that settings and records that name the rig name the file)."""
    root, values, model = resolve(path)
    base = PRESETS[root]
    params_names, _ = _names()
    overrides = {k: v for k, v in values.items() if k in params_names}
    effects = {
        **base.mismatch_defaults(),
        **{k: v for k, v in values.items() if k not in params_names},
    }
    try:
        params = base.plant_params(overrides)
    except ValueError as exc:
        raise RigFileError(f"{path}: set: {exc}") from None
    table = _table(model, params.K_f, path)
    if table is not None:  # the table replaces the base rig's map (its C1 shape)
        effects = {k: v for k, v in effects.items() if k not in C1_NAMES}
    if effects:
        from heli_mj.plants.rig import Mismatch

        try:
            Mismatch.from_dict(effects)
        except ValueError as exc:
            raise RigFileError(f"{path}: set: {exc}") from None
    return dataclasses.replace(
        base,
        name=str(path),
        params=params,
        effects=tuple(effects.items()),
        about=model.description or f"{model.name} (based on {root})",
        thrust_table=table or base.thrust_table,
    )


def _toml_value(v: float) -> str:
    return repr(float(v))


def _text(
    name: str,
    description: str,
    base: str,
    values: dict[str, float],
    table: ThrustTable | None = None,
) -> str:
    lines = [HEADER.rstrip("\n"), f"name = {json.dumps(name)}"]
    if description:
        lines.append(f"description = {json.dumps(description)}")
    lines.append(f"base = {json.dumps(base)}")
    if values:
        lines.append("")
        lines.append("[set]")
        lines += [f"{k} = {_toml_value(v)}" for k, v in values.items()]
    if table is not None:
        lines += ["", "[thrust_table]"]
        for key, column in (("voltage_V", table.voltage_V), ("equivalent_V", table.equivalent_V)):
            lines.append(f"{key} = [{', '.join(_toml_value(v) for v in column)}]")
    return "\n".join(lines) + "\n"


def preset_text(preset: RigPreset) -> str:
    """A preset as a rig file: based on itself, with every free plant parameter and every
    effect written out (reading it back gives the same rig)."""
    values = {k: v for k, v in preset.params.to_dict().items() if k in preset.free}
    values.update(preset.mismatch_defaults())
    root = preset.name if preset.name in PRESETS else None
    if root is None:
        raise RigFileError(f"{preset.name}: only a preset can be written as a rig file this way")
    return _text(preset.name, preset.about, root, values, preset.thrust_table)


def flattened_text(path: str | Path) -> str:
    """The rig file ``path`` with its chain of bases folded onto its preset (a thrust
    table written as ``equivalent_V``, so that the replay needs no ``K_f`` to read it)."""
    root, values, model = resolve(path)
    return _text(model.name, model.description, root, values, load_preset(path).thrust_table)


def rig_record(path: str | Path) -> dict[str, Any]:
    """What ``config.json`` records of a run's rig file: its path, text and sha256, and the
    flattened rig that the replay reads (``rig.toml``)."""
    from heli_mj_controllers.tomlfile import read_text

    text = read_text(path, "rig", RigFileError)
    return {
        "path": str(path),
        "sha256": hashlib.sha256(text.encode()).hexdigest(),
        "content": text,
        "flattened": flattened_text(path),
    }


register_rig_file_loader(load_preset)

__all__ = [
    "RigFileError",
    "RigFileModel",
    "ThrustTableModel",
    "flattened_text",
    "is_rig_file",
    "load_preset",
    "preset_text",
    "resolve",
    "rig_record",
]
