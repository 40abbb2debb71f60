"""Numbers as the paper's report and its claims table print them (``heli-mj paper``)."""

from __future__ import annotations

import math
from typing import Any

from heli_mj_controllers import synthesis


def fmt_value(v: Any, nd: int = 3) -> str:
    """``nd`` significant digits of a float (``"n/a"`` for None and NaN), ``"yes"`` /
    ``"no"`` for a bool, ``str`` of anything else."""
    if v is None:
        return "n/a"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        if math.isnan(v):
            return "n/a"
        return f"{v:.{nd}g}"
    return str(v)


def eigs_text(values: list[list[float]]) -> str:
    def one(re: float, im: float) -> str:
        re = 0.0 if abs(re) < 1e-12 else re
        return f"{re:.3g}" + (f"{im:+.3g}j" if abs(im) > 1e-9 else "")

    return ", ".join(one(re, im) for re, im in values)


def table_cell(text: str) -> str:
    """Text for one markdown table cell: no pipes, line breaks as <br>."""
    return text.replace("|", "/").replace("\n", "<br>")


def noise_text(values: list[float]) -> str:
    if not all(math.isfinite(v) for v in values):
        return "unbounded (the loop is unstable)"
    return ", ".join(f"{v:.3g}" for v in values)


def lmi_text(entry: dict[str, Any]) -> str:
    if entry["feasible"]:
        return f"feasible, gamma {entry['gamma']:.4g}, largest LMI eigenvalue {entry['lmi_max_eig']:.2e}"
    return f"{solve_verdict(entry)}: " + entry["reason"].replace("|", "/")


def solve_verdict(entry: dict[str, Any]) -> str:
    """'feasible', or the failed solve's verdict ('infeasible', 'solver failed', 'not verified')."""
    return "feasible" if entry["feasible"] else entry.get("verdict") or synthesis.INFEASIBLE
