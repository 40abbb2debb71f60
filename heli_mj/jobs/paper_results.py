"""What ``heli-mj paper`` computes, as one typed object passed from the computation
(:mod:`heli_mj.jobs.paper`) to the rendering (:mod:`heli_mj.jobs.paper_report`).

The records inside are the JSON-shaped dictionaries ``results.json`` stores (keys with
their units, as :mod:`heli_mj.records.metrics` writes them); :meth:`PaperResults.to_json`
gives that file's content.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from heli_mj.jobs.claim_stats import INTERVAL, PRACTICAL_ABS, PRACTICAL_REL, SAT_LIMIT_FRACTION
from heli_mj.jobs.claims import Claim
from heli_mj.jobs.seed_samples import SEED_VARIATION
from heli_mj.records.trajectory import Trajectory
from heli_mj_controllers.designs import DesignName

#: (gain source, design) of every run of the report, in its order; the paper prints no
#: separated gains.
RUNS: tuple[tuple[str, DesignName], ...] = (
    ("paper", "nominal"),
    ("paper", "integrated"),
    ("corrected", "nominal"),
    ("corrected", "separated"),
    ("corrected", "integrated"),
)


@dataclass(frozen=True)
class PaperRun:
    """One run at the report's seed: its case, gain source, design, metrics and trajectory."""

    case: str
    source: str
    design: str
    metrics: dict[str, Any]
    traj: Trajectory


@dataclass(frozen=True)
class PaperResults:
    """Every number of the report (units in the keys of the records).

    ``duration`` (s) and ``seed`` are the job's settings; ``seconds`` the wall time of the
    computation, the only field that differs between two runs of the same settings.
    """

    duration: float
    seed: int
    seeds: list[int]
    runs: list[PaperRun]
    lmi: dict[str, Any]
    printed_consistency: dict[str, float]
    design_reports: dict[str, dict[str, Any]]
    corrected_errors: dict[str, str]
    corrected_provenance: dict[str, dict[str, Any]]
    claims: list[Claim]
    #: ``"source/case/design"`` -> the per-seed samples (:func:`seed_samples.sample`)
    seed_samples: dict[str, list[dict[str, Any]]]
    seed_stats: dict[str, dict[str, dict[str, float]]]
    gamma_floor: list[dict[str, Any]]
    corrected_design: dict[str, dict[str, Any]]
    boundary_linear: list[dict[str, Any]]
    boundary_runs: list[dict[str, Any]]
    literal_filter_hz: float
    literal_runs: list[dict[str, Any]]
    literal_linear: list[dict[str, Any]]
    seconds: float

    @property
    def literal_tau_s(self) -> float:
        """Time constant of the printed filter read literally, s."""
        return 1.0 / (2.0 * math.pi * self.literal_filter_hz)

    def metric(self, case: str, source: str, design: str) -> dict[str, Any] | None:
        """The metrics of the run of (case, source, design) at the report's seed."""
        for r in self.runs:
            if (r.case, r.source, r.design) == (case, source, design):
                return r.metrics
        return None

    def to_json(self) -> dict[str, Any]:
        """The content of ``results.json``, key for key in its order."""
        return {
            "runs": [r.metrics for r in self.runs],
            "lmi": self.lmi,
            "printed_consistency": self.printed_consistency,
            "design_reports": self.design_reports,
            "corrected_errors": self.corrected_errors,
            "corrected_provenance": self.corrected_provenance,
            "seeds": self.seeds,
            "seed_variation": SEED_VARIATION,
            "practical_threshold": {"relative": PRACTICAL_REL, "absolute": PRACTICAL_ABS},
            "saturation_threshold": SAT_LIMIT_FRACTION,
            "interval": INTERVAL,
            "claims": [c.to_dict() for c in self.claims],
            "seed_samples": self.seed_samples,
            "seed_stats": self.seed_stats,
            "gamma_floor": self.gamma_floor,
            "corrected_design": self.corrected_design,
            "boundary_layer": {"linear": self.boundary_linear, "runs": self.boundary_runs},
            "literal_filter": {
                "filter_hz": self.literal_filter_hz,
                "tau_s": self.literal_tau_s,
                "runs": self.literal_runs,
                "linear": self.literal_linear,
            },
            "seconds": self.seconds,
        }
