"""Observer and controller gains of the FE/FTC stack, with provenance and JSON I/O.

A :class:`Gains` holds everything a controller needs: the state-feedback gain
``Kx`` of eq. (15), the NUIO matrices ``H``, ``L1`` and the derived ``M, N, G, L``
of eq. (11), the sliding matrix ``N1`` of eq. (13) and the constants of the
adaptive SMC (phi, varphi, epsilon, sigma, theta0). ``provenance`` says where they
came from (theorem, variant, parameters, solver, status, largest LMI eigenvalue at
the solution, solve time), so that a gains file is self-describing. A design made on
other parameters than Table 2 records them as ``provenance["design_params"]`` (a
:class:`~heli_mj_controllers.params.HeliParams` table); the controller then runs on that model
(:meth:`Gains.design_params`) and eq. (11) is checked against it.

The JSON keys are exactly the attribute names.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import ValidationError, ValidationInfo, field_validator

from heli_mj_controllers.model import DesignModel, design_model
from heli_mj_controllers.params import NOMINAL, HeliParams
from heli_mj_controllers.tomlfile import read_json
from heli_mj_controllers.validation import Finite, Model, NonNegative, Positive, one_line

MATRIX_KEYS = ("Kx", "H", "L1", "N1", "M", "N", "G", "L")
SCALAR_KEYS = ("phi", "varphi", "epsilon", "sigma", "theta0")
SHAPES = {
    "Kx": (2, 4),
    "H": (6, 4),
    "L1": (6, 4),
    "N1": (2, 4),
    "M": (6, 6),
    "N": (6, 6),
    "G": (6, 2),
    "L": (6, 4),
}


class GainsError(ValueError):
    """A gains file or object is malformed (missing key, wrong shape, non-finite)."""


def _matrix(rows: list[list[float]], info: ValidationInfo) -> list[list[float]]:
    assert info.field_name is not None  # a field validator always knows its field
    shape = SHAPES[info.field_name]
    if len(rows) != shape[0] or any(len(r) != shape[1] for r in rows):
        found = (len(rows), *sorted({len(r) for r in rows})) if rows else (0,)
        raise ValueError(f"expected shape {shape}, found {tuple(found)}")
    return rows


Matrix = list[list[Finite]]


class GainsFile(Model):
    """The JSON schema of a gains file: exactly these keys (provenance optional)."""

    Kx: Matrix
    H: Matrix
    L1: Matrix
    N1: Matrix
    M: Matrix
    N: Matrix
    G: Matrix
    L: Matrix
    phi: NonNegative
    varphi: NonNegative
    epsilon: NonNegative
    sigma: NonNegative
    theta0: Positive
    provenance: dict[str, Any] = {}

    @field_validator(*MATRIX_KEYS)
    @classmethod
    def _shape(cls, rows: list[list[float]], info: ValidationInfo) -> list[list[float]]:
        return _matrix(rows, info)


def observer_matrices(H: np.ndarray, L1: np.ndarray, model: DesignModel) -> dict[str, np.ndarray]:
    r"""M, N, G, L of eq. (11) from H and L1.

    .. math::
        \Xi = I_6 - H\bar C,\quad M = \Xi\bar A - L_1\bar C,\quad N = \Xi,
        \quad G = \Xi\bar B,\quad L = L_1 + M H.
    """
    Xi = np.eye(6) - H @ model.Cbar
    M = Xi @ model.Abar - L1 @ model.Cbar
    return {"M": M, "N": Xi, "G": Xi @ model.Bbar, "L": L1 + M @ H}


@dataclass
class Gains:
    """All gains of one FE/FTC design (see the module docstring)."""

    Kx: np.ndarray
    H: np.ndarray
    L1: np.ndarray
    N1: np.ndarray
    M: np.ndarray
    N: np.ndarray
    G: np.ndarray
    L: np.ndarray
    phi: float = 0.4
    varphi: float = 7.6
    epsilon: float = 0.1
    sigma: float = 0.01
    theta0: float = 0.001
    provenance: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        data = {
            key: np.asarray(getattr(self, key), dtype=np.float64).tolist()
            if _is_numeric(getattr(self, key))
            else getattr(self, key)
            for key in MATRIX_KEYS
        }
        data.update({key: getattr(self, key) for key in SCALAR_KEYS})
        data["provenance"] = self.provenance
        f = _validate(data, "gains")
        for key in MATRIX_KEYS:
            setattr(self, key, np.array(getattr(f, key), dtype=np.float64))
        for key in SCALAR_KEYS:
            setattr(self, key, float(getattr(f, key)))

    def design_params(self) -> HeliParams:
        """The model the gains were designed on: ``provenance["design_params"]``, else Table 2.

        Raises:
            GainsError: the recorded parameters are not a valid ``HeliParams`` table.
        """
        table = self.provenance.get("design_params")
        if table is None:
            return NOMINAL
        if not isinstance(table, dict):
            raise GainsError(
                "gains: provenance.design_params: expected a table of HeliParams "
                f"fields, found {type(table).__name__}"
            )
        try:
            return HeliParams(**table)
        except (TypeError, ValueError) as exc:
            raise GainsError(f"gains: provenance.design_params: {exc}") from None

    def check_consistency(self, model: DesignModel | None = None) -> None:
        """Raise :class:`GainsError` unless M, N, G, L follow from H, L1 by eq. (11) and
        N1 B = I2 (eq. 13), to 1e-3 of each matrix's largest entry (the printed gains are
        rounded to 4 decimals; their worst deviation is 3.3e-3 on entries of 400).
        ``model`` defaults to the one the gains were designed on (:meth:`design_params`)."""
        model = model or design_model(self.design_params())
        rebuilt = observer_matrices(self.H, self.L1, model)
        for key, value in rebuilt.items():
            mine = getattr(self, key)
            dev = float(np.abs(value - mine).max())
            tol = 1e-3 * max(1.0, float(np.abs(mine).max()))
            if dev > tol:
                raise GainsError(
                    f"gains: {key} does not follow from H and L1 by eq. (11) "
                    f"(largest deviation {dev:.3g} > {tol:.3g})"
                )
        dev = float(np.abs(self.N1 @ model.B - np.eye(2)).max())
        if dev > 1e-3:
            raise GainsError(f"gains: N1 B differs from I2 by {dev:.3g} (eq. 13 needs N1 B = I2)")

    @classmethod
    def from_design(
        cls,
        Kx: np.ndarray,
        H: np.ndarray,
        L1: np.ndarray,
        N1: np.ndarray,
        model: DesignModel | None = None,
        **kwargs: Any,
    ) -> Gains:
        """Gains whose M, N, G, L follow from H and L1 by eq. (11)."""
        model = model or design_model()
        obs = observer_matrices(H, L1, model)
        return cls(
            Kx=Kx, H=H, L1=L1, N1=N1, M=obs["M"], N=obs["N"], G=obs["G"], L=obs["L"], **kwargs
        )

    @property
    def K(self) -> np.ndarray:
        """The augmented feedback gain K = [Kx, Kf] with Kf = I2 (eq. 15)."""
        return np.hstack([self.Kx, np.eye(2)])

    @property
    def smc(self) -> dict[str, float]:
        return {key: getattr(self, key) for key in SCALAR_KEYS}

    def with_smc(self, **changes: float) -> Gains:
        """A copy with some SMC constants changed (provenance records the change)."""
        unknown = set(changes) - set(SCALAR_KEYS)
        if unknown:
            raise GainsError(
                f"gains: unknown SMC constant(s) {sorted(unknown)}; known: {list(SCALAR_KEYS)}"
            )
        data = self.to_dict()
        data.update(changes)
        data["provenance"] = {**self.provenance, "smc_overrides": dict(changes)}
        return Gains.from_dict(data)

    # -- JSON ---------------------------------------------------------------

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {key: getattr(self, key).tolist() for key in MATRIX_KEYS}
        out.update({key: getattr(self, key) for key in SCALAR_KEYS})
        out["provenance"] = _jsonable(self.provenance)
        return out

    @classmethod
    def from_dict(cls, data: Any, source: str = "gains") -> Gains:
        """Validate a gains file's content (:class:`GainsFile`) and eq. (11) consistency."""
        f = _validate(data, source)
        gains = cls(
            Kx=np.array(f.Kx),
            H=np.array(f.H),
            L1=np.array(f.L1),
            N1=np.array(f.N1),
            M=np.array(f.M),
            N=np.array(f.N),
            G=np.array(f.G),
            L=np.array(f.L),
            phi=f.phi,
            varphi=f.varphi,
            epsilon=f.epsilon,
            sigma=f.sigma,
            theta0=f.theta0,
            provenance=dict(f.provenance),
        )
        gains.check_consistency()
        return gains

    def save(self, path: str | Path) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(self.to_dict(), indent=2) + "\n")
        return path

    @classmethod
    def load(cls, path: str | Path) -> Gains:
        path = Path(path)
        data = read_json(path, "gains", GainsError)
        return cls.from_dict(data, f"gains: {path}")


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    return value


def _is_numeric(value: Any) -> bool:
    try:
        np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        return False
    return not isinstance(value, bool | str)


def _validate(data: Any, source: str) -> GainsFile:
    if not isinstance(data, dict):
        raise GainsError(f"{source}: expected a JSON object at the top level")
    try:
        return GainsFile.model_validate(data)
    except ValidationError as exc:
        raise GainsError(one_line(exc, source, GainsFile)) from None


#: Rigs with a shipped corrected design: ``paper`` (Table 2, ``--gains corrected``) and
#: ``quanser`` (its preset's nominal model, ``--gains corrected-quanser``).
CORRECTED_RIGS = ("paper", "quanser", "trento")


def corrected_gains(design: str = "integrated", rig: str = "paper") -> Gains:
    """The corrected design (``--gains corrected``), as shipped in ``controllers/data``.

    The files were written by :func:`heli_mj_controllers.synthesis.corrected_gains` (and its
    separated twin); ``tests/test_synthesis.py`` re-synthesises them and checks that
    they agree, and ``heli-mj synth --corrected`` re-synthesises on demand. Shipping
    them makes a first run instant and every run the same on every machine (an LMI
    solver's last digits depend on the platform). ``rig = "quanser"``: the same design
    on the quanser preset's nominal model (``heli-mj synth --rig quanser --corrected``),
    whose parameters the file records.
    """
    if design not in ("integrated", "separated", "nominal"):
        raise GainsError(f"no corrected gains for design {design!r}")
    if rig not in CORRECTED_RIGS:
        raise GainsError(
            f"no corrected gains for rig {rig!r}; expected one of {', '.join(CORRECTED_RIGS)}"
        )
    name = "integrated" if design == "integrated" else "separated"
    stem = f"corrected_{name}" + ("" if rig == "paper" else f"_{rig}")
    text = resources.files("heli_mj_controllers").joinpath(f"data/{stem}.json").read_text()
    return Gains.from_dict(json.loads(text), f"gains: {stem.replace('_', ' ')}")


def paper_gains() -> Gains:
    """The gains printed in Section 6 (Theorem 4), with L1 recovered and M repaired.

    See ``docs/paper-notes.md`` and ``provenance`` in the data file for how L1 and
    M were reconstructed from the printed H, M, G and L.
    """
    text = resources.files("heli_mj_controllers").joinpath("data/paper_gains.json").read_text()
    return Gains.from_dict(json.loads(text))
