"""Searches over a study file's box: falsification, failure boundaries, sensitivity.

A study (:mod:`heli_mj.jobs.study`) runs every point of its grid or its random draws;
the searches here choose their points instead, from the same study file:

- :func:`falsify` (``heli-mj falsify``): CMA-ES minimises the robustness of a
  requirement (``[requirements]``, STL) and names the counterexamples it finds.
- :func:`trace_boundary` (``heli-mj boundary``): bisection along rays from the nominal
  point traces where a design stops working in two variables, and the margin of each
  variable: the distance from nominal to the nearest failure.
- :func:`sensitivity` (``heli-mj sensitivity``): Sobol or Morris indices (SALib) rank the
  variables by how much they move a requirement's robustness.

Each runs its candidates on the study's executors and stores every run, with its
configuration, in a resumable search store (:mod:`heli_mj.jobs.falsify.engine`). Their
results share one frozen base (:mod:`heli_mj.jobs.falsify.result`) and their reports one
scaffold (:mod:`heli_mj.jobs.falsify.report`); the boundary's ray search is
:mod:`heli_mj.jobs.falsify.rays`.
"""

from heli_mj.jobs.falsify.falsify import FalsifyResult, falsify
from heli_mj.jobs.falsify.optimise import CMASearch, minimise
from heli_mj.jobs.falsify.space import SearchSpace

__all__ = ["CMASearch", "FalsifyResult", "SearchSpace", "falsify", "minimise"]
