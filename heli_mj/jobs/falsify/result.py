"""What every search over a study's box returns: :class:`SearchResult`, the shared base.

:func:`~heli_mj.jobs.falsify.falsify`, :func:`~heli_mj.jobs.falsify.boundary.trace_boundary`
and :func:`~heli_mj.jobs.falsify.sensitivity.sensitivity` each return a frozen subclass
that adds what its method found; the fields here are the ones they share: where the
search is stored, over which box, per design, how many runs it made or found stored, and
the report it wrote. A result is frozen: the report is written from a finished result,
and the written one is a copy with :attr:`SearchResult.report` set
(:func:`dataclasses.replace`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Generic, Protocol, TypeVar


class SearchArm(Protocol):
    """One design's part of a search: it knows how many runs it spent."""

    @property
    def spent(self) -> int: ...


ArmT = TypeVar("ArmT", bound=SearchArm)


@dataclass(frozen=True, kw_only=True)
class SearchResult(Generic[ArmT]):
    """The fields that falsify, boundary and sensitivity results share."""

    out: Path  # the search folder
    study: str  # the study's name
    space: list[dict[str, Any]]  # the box (SearchSpace.describe())
    arms: list[ArmT]  # one per design, in study order
    ran: int  # runs made by this call
    reused: int  # runs found stored (an earlier or a sibling search)
    wall_s: float  # s, the search's wall-clock time
    executor: str  # what ran them (this process, a pool, Dask)
    interrupted: bool  # a stop request ended it (no report then)
    report: Path | None = None  # the Markdown report, once written

    @property
    def runs(self) -> int:
        """The runs of every design (ran or reused)."""
        return sum(a.spent for a in self.arms)

    def runs_text(self) -> str:
        """``"N run now, M already stored"``, as the reports write it."""
        return f"{self.ran} run now, {self.reused} already stored"
