r"""Confidence intervals from the Jacobian at the optimum, and the identifiability check.

With the residual vector :math:`r(z)` (``m`` samples, ``d`` parameters) and its Jacobian
:math:`J = \partial r / \partial z` at the optimum (forward differences, step
:data:`~heli_mj.identify.fit.DIFF_STEP` of the box), the residual variance is
:math:`s^2 = r^\top r / (m - d)` and the parameters' covariance
:math:`s^2 (J^\top J)^{-1}` (the Gauss-Newton approximation); the 95 % interval of each
is its value :math:`\pm 1.96\,\sigma`. The interval assumes independent residuals of one
variance: right for white measurement noise and quantisation, optimistic where the
model's own error dominates (correlated residuals); the report says which by comparing
the residual RMS with the noise floor.

A parameter is **not identifiable** from the data when its column of :math:`J` is
(numerically) zero, i.e. the outputs do not depend on it, or when the columns normalised
to unit length are nearly dependent (the smallest singular value below
:data:`SINGULAR_TOL` of the largest): then a combination of parameters leaves the outputs
unchanged; the parameters named are those with the largest share of that combination.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from heli_mj.identify.errors import NotIdentifiable

SINGULAR_TOL = 1e-6
#: A column whose norm is below this fraction of the largest one has no effect.
ZERO_COLUMN_TOL = 1e-9
Z95 = 1.959963984540054


@dataclass(frozen=True)
class Uncertainty:
    names: tuple[str, ...]
    std: np.ndarray
    """Standard deviation of each parameter, in its unit."""
    s2: float
    """Residual variance, rad^2."""
    condition: float
    """Condition number of the column-normalised Jacobian."""
    problem: str | None
    """None, or the line saying which parameter the data cannot fix."""

    def interval(self, values: dict[str, float]) -> dict[str, tuple[float, float]]:
        return {
            n: (values[n] - Z95 * s, values[n] + Z95 * s)
            for n, s in zip(self.names, self.std, strict=True)
        }


def jacobian(obj, z: np.ndarray, r0: np.ndarray, step: float) -> np.ndarray:
    """Forward differences of ``obj`` at ``z`` (all columns rolled out together); steps
    go inward at the upper bound of the box."""
    zs = []
    for i in range(z.shape[0]):
        zi = np.array(z, dtype=float)
        zi[i] += step if zi[i] + step <= 1.0 else -step
        zs.append(zi)
    rs = obj.residuals(zs)
    return np.column_stack([(r - r0) / (zs[i][i] - z[i]) for i, r in enumerate(rs)])


def identifiability(J: np.ndarray, names: Sequence[str]) -> tuple[float, str | None]:
    """``(condition number, problem line or None)`` of the Jacobian (module docstring)."""
    norms = np.linalg.norm(J, axis=0)
    top = float(norms.max()) if norms.size else 0.0
    for name, nrm in zip(names, norms, strict=True):
        if not nrm > ZERO_COLUMN_TOL * max(top, 1e-300) or top == 0.0:
            return math.inf, (
                f"{name} is not identifiable from the data: the simulated "
                "angles do not depend on it (a zero Jacobian column)"
            )
    Jn = J / norms
    _, sv, vt = np.linalg.svd(Jn, full_matrices=False)
    cond = float(sv[0] / sv[-1]) if sv[-1] > 0 else math.inf
    if not sv[-1] > SINGULAR_TOL * sv[0]:
        share = np.abs(vt[-1])
        order = np.argsort(share)[::-1]
        involved = [names[i] for i in order if share[i] > 0.2 * share[order[0]]]
        return cond, (
            f"{involved[0]} is not identifiable from the data: it trades off "
            f"against {', '.join(involved[1:]) or 'the others'} (the Jacobian is "
            f"near singular, condition number {cond:.3g})"
        )
    return cond, None


def uncertainty(
    J: np.ndarray, r: np.ndarray, names: Sequence[str], widths: np.ndarray
) -> Uncertainty:
    """Standard deviations in the parameters' units from ``J`` (in the scaled box)."""
    m, d = J.shape
    s2 = float(r @ r) / max(m - d, 1)
    cond, problem = identifiability(J, names)
    try:
        cov = s2 * np.linalg.pinv(J.T @ J)
        std = np.sqrt(np.clip(np.diag(cov), 0.0, None)) * widths
    except np.linalg.LinAlgError:
        std = np.full(d, np.inf)
    if problem is not None:
        std = np.full(d, np.inf)
    return Uncertainty(tuple(names), std, s2, cond, problem)


def require_identifiable(J: np.ndarray, names: Sequence[str], sources: Sequence[str]) -> None:
    """:class:`NotIdentifiable` (one line naming the parameter and the data) if one is not."""
    _, problem = identifiability(J, names)
    if problem is not None:
        raise NotIdentifiable(
            f"{', '.join(sources)}: {problem}; drop it from --fit or record "
            "an experiment that excites it"
        )
