"""The parameters to fit, named by their ``--set`` names, with bounds and a scaling.

A name is a field of :class:`~heli_mj_controllers.params.HeliParams` (a plant parameter) or
of :class:`~heli_mj.plants.rig.Mismatch` (a MuJoCo rig option), exactly what
``heli-mj run --set NAME=VALUE`` takes (``heli-mj run --list-settings``), so any effect that
gains a ``--set`` name becomes identifiable. The start value is the base preset's (with the
fixed ``--set`` values given); the bounds are the caller's, else a factor 3 either side of a
nonzero start (for a start of 0: up to a hundredth of the field's range), always inside the
bounds the validation layer declares on the field.

The fit works in scaled coordinates ``z = (value - lo) / (hi - lo)`` in [0, 1]: every
parameter moves on the same scale whatever its unit, and the box is the unit cube for
CMA-ES and ``least_squares`` alike.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from heli_mj.identify.errors import IdentifyError

PLANT, MISMATCH = "plant_params", "mismatch"
#: Default bounds: a factor this far either side of a nonzero start.
DEFAULT_FACTOR = 3.0


def _classes() -> dict[str, Any]:
    from heli_mj.plants.rig import Mismatch
    from heli_mj_controllers.params import HeliParams

    return {PLANT: HeliParams, MISMATCH: Mismatch}


def kind_of(name: str) -> str:
    """``plant_params`` or ``mismatch`` for a ``--set`` name; :class:`IdentifyError` if neither."""
    classes = _classes()
    for kind, cls in classes.items():
        if name in {f.name for f in dataclasses.fields(cls)}:
            return kind
    names = {k: [f.name for f in dataclasses.fields(c)] for k, c in classes.items()}
    raise IdentifyError(
        f"--fit {name}: unknown name; plant parameters: "
        f"{', '.join(names[PLANT])}; MuJoCo mismatch options: "
        f"{', '.join(names[MISMATCH])} (heli-mj run --list-settings)"
    )


def field_bounds(name: str) -> tuple[float, float, bool, bool]:
    """``(lo, hi, lo_open, hi_open)`` the validation layer declares on the field."""
    cls = _classes()[kind_of(name)]
    info = cls.__pydantic_fields__[name]
    lo, hi, lo_open, hi_open = -math.inf, math.inf, False, False
    for meta in info.metadata:
        if getattr(meta, "gt", None) is not None:
            lo, lo_open = float(meta.gt), True
        if getattr(meta, "ge", None) is not None:
            lo = float(meta.ge)
        if getattr(meta, "lt", None) is not None:
            hi, hi_open = float(meta.lt), True
        if getattr(meta, "le", None) is not None:
            hi = float(meta.le)
    return lo, hi, lo_open, hi_open


def field_unit(name: str) -> str:
    cls = _classes()[kind_of(name)]
    extra = getattr(cls.__pydantic_fields__[name], "json_schema_extra", None)
    return extra.get("unit", "") if isinstance(extra, dict) else ""


@dataclass(frozen=True)
class Parameter:
    """One fitted parameter: its ``--set`` name, where it goes, start, bounds and unit."""

    name: str
    kind: str
    start: float
    lo: float
    hi: float
    unit: str

    def value(self, z: float) -> float:
        return self.lo + (self.hi - self.lo) * float(z)

    def scaled(self, value: float) -> float:
        return (float(value) - self.lo) / (self.hi - self.lo)


@dataclass(frozen=True)
class ParameterSet:
    """The fitted parameters in order, and the fixed ``--set`` values of the base."""

    parameters: tuple[Parameter, ...]
    fixed: dict[str, dict[str, float]]
    """``{"plant_params": {...}, "mismatch": {...}}``: values held, not fitted."""

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.parameters)

    def values(self, z: np.ndarray) -> dict[str, float]:
        return {p.name: p.value(zi) for p, zi in zip(self.parameters, z, strict=True)}

    def scaled(self, values: dict[str, float]) -> np.ndarray:
        return np.array([p.scaled(values[p.name]) for p in self.parameters])

    def start(self) -> np.ndarray:
        return self.scaled({p.name: p.start for p in self.parameters})

    def settings(self, values: dict[str, float]) -> dict[str, dict[str, float]]:
        """``plant_params`` and ``mismatch`` tables of a run with these fitted values."""
        out = {PLANT: dict(self.fixed.get(PLANT, {})), MISMATCH: dict(self.fixed.get(MISMATCH, {}))}
        for p in self.parameters:
            out[p.kind][p.name] = float(values[p.name])
        return out

    def widths(self) -> np.ndarray:
        return np.array([p.hi - p.lo for p in self.parameters])


def parse_names(text: str) -> list[str]:
    names = [n.strip() for n in text.split(",") if n.strip()]
    if not names:
        raise IdentifyError("--fit: expected NAME[,NAME...], got an empty list")
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise IdentifyError(f"--fit {', '.join(dup)}: given twice")
    return names


def parse_bounds(items: list[str]) -> dict[str, tuple[float, float]]:
    """``NAME=LO:HI`` items as ``{name: (lo, hi)}``."""
    out: dict[str, tuple[float, float]] = {}
    for item in items:
        name, sep, text = item.partition("=")
        lo_text, colon, hi_text = text.partition(":")
        try:
            lo, hi = float(lo_text), float(hi_text)
        except ValueError:
            lo = hi = math.nan
        if not sep or not colon or not (math.isfinite(lo) and math.isfinite(hi)):
            raise IdentifyError(f"--bounds expects NAME=LO:HI with finite numbers, got {item!r}")
        if not lo < hi:
            raise IdentifyError(f"--bounds {name}: expected LO < HI, got {item!r}")
        if name in out:
            raise IdentifyError(f"--bounds {name}: given twice")
        out[name] = (lo, hi)
    return out


def build(
    names: list[str],
    bounds: dict[str, tuple[float, float]],
    *,
    rig: str,
    fixed: dict[str, dict[str, float]],
    plant: str,
) -> ParameterSet:
    """The :class:`ParameterSet` of ``names`` on rig preset ``rig`` (module docstring)."""
    from heli_mj.plants.presets import get_preset
    from heli_mj.plants.rig import Mismatch

    preset = get_preset(rig)
    extra = sorted(set(bounds) - set(names))
    if extra:
        raise IdentifyError(f"--bounds {', '.join(extra)}: not a fitted parameter (--fit)")
    if fixed.get(MISMATCH) and plant != "mujoco":
        raise IdentifyError(
            f"--set {', '.join(fixed[MISMATCH])}: a MuJoCo mismatch option; "
            "the analytic plant has none (--plant mujoco)"
        )
    try:
        base_params = preset.plant_params(dict(fixed.get(PLANT, {})))
        base_mismatch = Mismatch.from_dict(fixed.get(MISMATCH, {}))
    except ValueError as exc:  # a bad fixed value, or a field the preset derives
        raise IdentifyError(f"--set: {' '.join(str(exc).split())}") from None
    out = []
    for name in names:
        kind = kind_of(name)
        if kind == MISMATCH and plant != "mujoco":
            raise IdentifyError(
                f"--fit {name}: a MuJoCo mismatch option; the analytic plant "
                "has none (fit it with --plant mujoco)"
            )
        if kind == PLANT and name in preset.fixed:
            raise IdentifyError(
                f"--fit {name}: the {rig} rig's value follows from its masses; "
                f"it takes {', '.join(preset.free)}"
            )
        if name in fixed.get(kind, {}):
            raise IdentifyError(f"--fit {name}: also given as a fixed --set value")
        start = float(getattr(base_params if kind == PLANT else base_mismatch, name))
        flo, fhi, lo_open, hi_open = field_bounds(name)
        if name in bounds:
            lo, hi = bounds[name]
        elif start != 0.0:
            lo, hi = sorted((start / DEFAULT_FACTOR, start * DEFAULT_FACTOR))
        else:
            lo, hi = flo, flo + (min(fhi, 1e6) - flo) / 100.0
        # open field bounds: stay a hair inside, the plant refuses the bound itself
        eps = 1e-9 * max(1.0, abs(flo), abs(fhi) if math.isfinite(fhi) else 1.0)
        lo = max(lo, flo + (eps if lo_open else 0.0))
        hi = min(hi, fhi - (eps if hi_open else 0.0))
        if name in bounds and (bounds[name][0] < lo or bounds[name][1] > hi):
            raise IdentifyError(
                f"--bounds {name}: {bounds[name][0]:g}:{bounds[name][1]:g} "
                f"leaves the field's range "
                f"{'(' if lo_open else '['}{flo:g}, {fhi:g}{')' if hi_open else ']'}"
            )
        if not lo < hi:
            raise IdentifyError(f"--fit {name}: no room between its bounds {lo:g} and {hi:g}")
        start = min(max(start, lo), hi)
        out.append(Parameter(name, kind, start, lo, hi, field_unit(name)))
    return ParameterSet(
        tuple(out), {PLANT: dict(fixed.get(PLANT, {})), MISMATCH: dict(fixed.get(MISMATCH, {}))}
    )
