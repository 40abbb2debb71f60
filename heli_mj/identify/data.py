"""Recorded experiments and steady-state points: loading and validation.

An :class:`ExperimentData` is what the fit replays: uniformly sampled time, the two motor
voltages and the measured angles, in s, V and rad. It comes from

* a CSV file (``docs/identify.md``): a header row naming the columns ``t``, ``v_front``,
  ``v_back``, ``elevation``, ``pitch`` and optionally ``travel``, in any order; the unit
  of each column is the suffix of its name (``t_s``, ``t_ms``, ``v_front_V``,
  ``elevation_deg``, ``pitch_rad``...) or is declared by a comment line
  ``# units: time=s, voltage=V, angle=deg`` or by the caller (``time_unit``,
  ``angle_unit``); a unit declared nowhere, or twice differently, is refused;
* a heli-mj run folder or its MCAP log (``run.mcap``, or ``run.mcap.partial`` of a killed
  run, read up to its last whole chunk by
  :func:`heli_mj.records.mcap.read_messages`): the applied voltages of
  ``/heli/command`` and the angles of ``/heli/state``.

:class:`SteadyPoints` are steady-state (total voltage, elevation) pairs for the static
thrust map, as in the CTU file: columns ``vs_V`` and ``eps_ss_rad`` (or ``_deg``), or
``v_s`` and ``elevation`` with a ``# units:`` line.

Every problem is one :class:`~heli_mj.identify.errors.IdentifyError` line naming the file:
NaN, time not increasing or not uniform, too few samples, missing columns, unknown units.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from heli_mj.identify.errors import IdentifyError
from heli_mj_controllers.tomlfile import read_text

#: Fewer samples than this, or a shorter span, cannot fix a dynamic parameter.
MIN_SAMPLES = 50
MIN_SPAN_S = 0.5
#: Relative spread of the sample steps accepted as uniform sampling (clock jitter).
UNIFORM_TOL = 0.01
MAX_BYTES = 512 * 1024 * 1024

TIME_UNITS = {"s": 1.0, "ms": 1e-3}
ANGLE_UNITS = {"rad": 1.0, "deg": math.pi / 180.0}
VOLTAGE_UNITS = {"V": 1.0, "mV": 1e-3}
KINDS = {"time": TIME_UNITS, "voltage": VOLTAGE_UNITS, "angle": ANGLE_UNITS}
#: The quantity kind of each column of an experiment.
EXPERIMENT_COLUMNS = {
    "t": "time",
    "v_front": "voltage",
    "v_back": "voltage",
    "elevation": "angle",
    "pitch": "angle",
    "travel": "angle",
}
REQUIRED = ("t", "v_front", "v_back", "elevation", "pitch")
ANGLES = ("elevation", "pitch", "travel")


@dataclass(frozen=True)
class ExperimentData:
    """One recorded experiment, SI units (see the module docstring)."""

    source: str
    """The file it came from (named in every message about it)."""
    t: np.ndarray
    """Time, s, (n,), uniformly sampled, from the first sample."""
    v: np.ndarray
    """Motor voltages [front, back], V, (n, 2): held over each sample period."""
    angles: np.ndarray
    """Measured [elevation, pitch, travel], rad, (n, 3); travel NaN when not measured."""

    @property
    def n(self) -> int:
        return int(self.t.shape[0])

    @property
    def dt(self) -> float:
        return float((self.t[-1] - self.t[0]) / (self.n - 1))

    @property
    def has_travel(self) -> bool:
        return bool(np.isfinite(self.angles[:, 2]).all())

    @property
    def dofs(self) -> tuple[int, ...]:
        """Indices of the measured angles (0 elevation, 1 pitch, 2 travel)."""
        return (0, 1, 2) if self.has_travel else (0, 1)

    def debiased(self, encoder_counts: tuple[int, int, int]) -> ExperimentData:
        """Angles read by ``floor`` encoders moved by half a count (their mean error)."""
        shift = np.array([math.pi / c if c > 0 else 0.0 for c in encoder_counts])
        return ExperimentData(self.source, self.t, self.v, self.angles + shift)


@dataclass(frozen=True)
class SteadyPoints:
    """Steady-state points: total voltage ``v_s`` (V) and elevation ``eps`` (rad)."""

    source: str
    v_s: np.ndarray
    eps: np.ndarray


# -- tables ------------------------------------------------------------------------------


def _table(path: Path, what: str) -> tuple[list[str], np.ndarray, dict[str, str]]:
    """Header names, the (n, k) numbers and the ``# units:`` declarations of a CSV file."""
    text = read_text(path, what, IdentifyError, max_bytes=MAX_BYTES)
    declared: dict[str, str] = {}
    header: list[str] | None = None
    rows: list[list[float]] = []
    for lineno, line in enumerate(text.splitlines(), start=1):
        s = line.strip()
        if not s:
            continue
        if s.startswith("#"):
            body = s.lstrip("#").strip()
            if body.lower().startswith("units:"):
                for item in body[6:].replace(";", ",").split(","):
                    if not item.strip():
                        continue
                    kind, sep, unit = item.partition("=")
                    kind, unit = kind.strip(), unit.strip()
                    if not sep or kind not in KINDS:
                        raise IdentifyError(
                            f"{path}: line {lineno}: '# units:' expects "
                            f"{', '.join(k + '=UNIT' for k in KINDS)}, got "
                            f"{item.strip()!r}"
                        )
                    if unit not in KINDS[kind]:
                        raise IdentifyError(
                            f"{path}: line {lineno}: unknown {kind} unit "
                            f"{unit!r} (known: {', '.join(KINDS[kind])})"
                        )
                    declared[kind] = unit
            continue
        cells = [c.strip() for c in s.split(",")]
        if header is None:
            header = cells
            continue
        if len(cells) != len(header):
            raise IdentifyError(
                f"{path}: line {lineno}: {len(cells)} values, the header has {len(header)} columns"
            )
        try:
            row = [float(c) for c in cells]
        except ValueError:
            bad = next(c for c in cells if not _is_float(c))
            raise IdentifyError(f"{path}: line {lineno}: {bad!r} is not a number") from None
        for name, value in zip(header, row, strict=True):
            if not math.isfinite(value):
                raise IdentifyError(
                    f"{path}: line {lineno}: {name} is {value} (not a finite number)"
                )
        rows.append(row)
    if header is None:
        raise IdentifyError(f"{path}: no header row naming the columns (docs/identify.md)")
    return header, np.array(rows, dtype=np.float64).reshape(-1, len(header)), declared


def _is_float(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _columns(
    path: Path,
    header: list[str],
    names: dict[str, str],
    declared: dict[str, str],
    given: dict[str, str | None],
) -> dict[str, tuple[int, float]]:
    """Column index and SI factor of each known name found in ``header``."""
    out: dict[str, tuple[int, float]] = {}
    for i, raw in enumerate(header):
        base, unit = raw, None
        for name, kind in names.items():
            for u in KINDS[kind]:
                if raw == f"{name}_{u}":
                    base, unit = name, u
        if base not in names:
            continue
        if base in out:
            raise IdentifyError(f"{path}: column {base} given twice")
        kind = names[base]
        if unit is not None:
            for where, other in (
                ("'# units:' line", declared.get(kind)),
                ("options", given.get(kind)),
            ):
                if other is not None and other != unit:
                    raise IdentifyError(
                        f"{path}: column {raw} says {kind} in {unit}, the {where} {other}"
                    )
        if unit is None:
            unit = declared.get(kind) or given.get(kind)
            if declared.get(kind) and given.get(kind) and declared[kind] != given[kind]:
                raise IdentifyError(
                    f"{path}: the file declares {kind}={declared[kind]}, the "
                    f"options {kind}={given[kind]}"
                )
            if unit is None:
                raise IdentifyError(
                    f"{path}: the unit of column {raw!r} is not declared (name "
                    f"it {raw}_<unit>, add '# units: {kind}=...' or give the "
                    f"{kind} unit as an option; {kind} units: "
                    f"{', '.join(KINDS[kind])})"
                )
        out[base] = (i, KINDS[kind][unit])
    return out


def load_csv(
    path: str | Path, *, time_unit: str | None = None, angle_unit: str | None = None
) -> ExperimentData:
    """An experiment from a CSV file (module docstring)."""
    path = Path(path)
    for kind, unit in (("time", time_unit), ("angle", angle_unit)):
        if unit is not None and unit not in KINDS[kind]:
            raise IdentifyError(
                f"{path}: unknown {kind} unit {unit!r} (known: {', '.join(KINDS[kind])})"
            )
    header, table, declared = _table(path, "experiment")
    cols = _columns(
        path,
        header,
        EXPERIMENT_COLUMNS,
        declared,
        {"time": time_unit, "angle": angle_unit, "voltage": None},
    )
    missing = [c for c in REQUIRED if c not in cols]
    if missing:
        raise IdentifyError(
            f"{path}: missing column{'s' if len(missing) > 1 else ''} "
            f"{', '.join(missing)} (the header has {', '.join(header)}; "
            f"needed: {', '.join(REQUIRED)}, optionally travel)"
        )

    def col(name: str) -> np.ndarray:
        i, factor = cols[name]
        return table[:, i] * factor

    n = table.shape[0]
    travel = col("travel") if "travel" in cols else np.full(n, np.nan)
    angles = np.column_stack([col("elevation"), col("pitch"), travel])
    return checked(
        ExperimentData(
            str(path), col("t"), np.column_stack([col("v_front"), col("v_back")]), angles
        )
    )


def checked(exp: ExperimentData) -> ExperimentData:
    """``exp`` with time from 0, or :class:`IdentifyError` naming what is wrong with it."""
    src, t = exp.source, exp.t
    if t.shape[0] < MIN_SAMPLES:
        raise IdentifyError(f"{src}: too short: {t.shape[0]} samples (at least {MIN_SAMPLES})")
    finite = np.isfinite(exp.v).all(axis=1) & np.isfinite(exp.angles[:, :2]).all(axis=1)
    finite &= np.isfinite(t)
    if not finite.all():
        k = int(np.argmin(finite))
        raise IdentifyError(f"{src}: sample {k + 1} (t = {t[k]:g} s) has a NaN or infinite value")
    steps = np.diff(t)
    if not (steps > 0).all():
        k = int(np.argmin(steps > 0))
        raise IdentifyError(
            f"{src}: time is not increasing at sample {k + 2} (t = {t[k]:g} then {t[k + 1]:g} s)"
        )
    span = float(t[-1] - t[0])
    if span < MIN_SPAN_S:
        raise IdentifyError(f"{src}: too short: {span:g} s (at least {MIN_SPAN_S:g} s)")
    dt = span / (t.shape[0] - 1)
    if np.abs(steps - dt).max() > UNIFORM_TOL * dt:
        raise IdentifyError(
            f"{src}: time is not uniformly sampled (steps from "
            f"{steps.min():.6g} to {steps.max():.6g} s); resample it at one rate"
        )
    if np.abs(exp.angles[:, :2]).max() > math.pi:
        raise IdentifyError(
            f"{src}: an elevation or pitch beyond 180 deg: are the angles in "
            "degrees? (declare the unit)"
        )
    return ExperimentData(src, t - t[0], exp.v, exp.angles)


# -- heli-mj run folders and MCAP logs ----------------------------------------------------


def load_mcap(path: str | Path) -> ExperimentData:
    """An experiment from a heli-mj MCAP log (or the run folder that holds it)."""
    from heli_mj.records.mcap import TOPIC_COMMAND, TOPIC_STATE, read_messages

    path = Path(path)
    if path.is_dir():
        found = [p for p in (path / "run.mcap", path / "run.mcap.partial") if p.is_file()]
        if not found:
            raise IdentifyError(f"{path}: no run.mcap or run.mcap.partial in this run folder")
        path = found[0]
    fields = {
        TOPIC_STATE: ("elevation_rad", "pitch_rad", "travel_rad"),
        TOPIC_COMMAND: ("applied_front", "applied_back"),
    }
    rows: dict[str, dict[int, list[float]]] = {topic: {} for topic in fields}
    try:
        messages, _closed = read_messages(path, fields)
    except (ValueError, OSError) as exc:
        raise IdentifyError(
            f"{path}: cannot read it as a heli-mj MCAP log ({' '.join(str(exc).split())[:160]})"
        ) from None
    try:
        for topic, ns, msg in messages:
            rows[topic][ns] = [float(getattr(msg, k)) for k in fields[topic]]
    except AttributeError as exc:
        raise IdentifyError(
            f"{path}: its {topic} messages lack a field ({exc}): not a heli-mj run log?"
        ) from None
    stamps = sorted(set(rows[TOPIC_STATE]) & set(rows[TOPIC_COMMAND]))
    if not stamps:
        raise IdentifyError(
            f"{path}: no /heli/state and /heli/command messages (not a heli-mj run log?)"
        )
    t = np.array(stamps, dtype=np.float64) * 1e-9
    angles = np.array([rows[TOPIC_STATE][s] for s in stamps])
    v = np.array([rows[TOPIC_COMMAND][s] for s in stamps])
    return checked(ExperimentData(str(path), t, v, angles))


def load_experiment(
    path: str | Path, *, time_unit: str | None = None, angle_unit: str | None = None
) -> ExperimentData:
    """A CSV file, an MCAP log or a run folder (by what the path is)."""
    path = Path(path)
    if path.is_dir() or path.suffix in (".mcap", ".partial"):
        if not path.exists():
            raise IdentifyError(f"{path}: no such file or folder")
        return load_mcap(path)
    return load_csv(path, time_unit=time_unit, angle_unit=angle_unit)


# -- steady-state points -------------------------------------------------------------------


STEADY_COLUMNS = {"vs": "voltage", "v_s": "voltage", "eps_ss": "angle", "elevation": "angle"}


def load_steady(path: str | Path, *, angle_unit: str | None = None) -> SteadyPoints:
    """Steady-state (total voltage, elevation) points (module docstring)."""
    path = Path(path)
    header, table, declared = _table(path, "steady-state")
    cols = _columns(
        path, header, STEADY_COLUMNS, declared, {"angle": angle_unit, "voltage": "V", "time": None}
    )
    v = next((cols[k] for k in ("vs", "v_s") if k in cols), None)
    e = next((cols[k] for k in ("eps_ss", "elevation") if k in cols), None)
    if v is None or e is None:
        raise IdentifyError(
            f"{path}: missing column {'vs_V' if v is None else 'eps_ss_rad'} "
            f"(the header has {', '.join(header)}; needed: the total voltage "
            "vs_V and the steady elevation eps_ss_rad or eps_ss_deg)"
        )
    v_s, eps = table[:, v[0]] * v[1], table[:, e[0]] * e[1]
    if v_s.shape[0] < 4:
        raise IdentifyError(
            f"{path}: too short: {v_s.shape[0]} points (at least 4: two per side of the map)"
        )
    if np.abs(eps).max() >= math.pi / 2:
        raise IdentifyError(
            f"{path}: a steady elevation beyond 90 deg: are the angles in "
            "degrees? (declare the unit)"
        )
    return SteadyPoints(str(path), v_s, eps)
