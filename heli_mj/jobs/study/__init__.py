"""Studies: many closed-loop runs over varied plant parameters, mismatch, noise and faults.

A study file (TOML, ``docs/studies.md``) names the plant, the designs, gain
sources and fault cases to compare, and the varied quantities, each a grid
(``values`` or ``start/stop/num``) or a random distribution (uniform, normal,
log-uniform). :func:`load_study` validates it into a :class:`Study` (one clear
line per mistake, :class:`StudyError`); :meth:`Study.runs` expands it into
every (sample x case x gain source x design) as a :class:`RunSpec` with a
resolved :class:`~heli_mj.jobs.experiment.RunConfig` and a ``run_id`` hashed from it.

:func:`run_study` executes the runs that are not yet stored, in-process
(``jobs=1``), on a local process pool or on Dask, and writes
each finished batch to ``DIR/study.sqlite`` in one transaction from the parent
process only. A killed study (Ctrl-C, SIGTERM, ``kill -9``) loses at most the
batches in flight; rerunning it skips every stored ``run_id`` and never stores
one twice (primary key). The study table holds the file text and a hash of its
semantic content; resuming with a different hash is refused.

Results do not depend on the executor, the number of workers or the batch
size: every run is a pure function of its RunConfig (its noise seed is derived
from the study seed and the sample's draw index, never from a worker or the
clock), and the gains are resolved once in the parent and shipped to workers.
"""

from heli_mj.jobs.study.columns import TIMING_FIELDS
from heli_mj.jobs.study.errors import StudyError
from heli_mj.jobs.study.expansion import RunSpec, run_id
from heli_mj.jobs.study.runner import StudyResult, bench_study, benchmark_study, run_study
from heli_mj.jobs.study.store import Store
from heli_mj.jobs.study.study import Study, load_study
from heli_mj.jobs.study.variables import Variable, variable_names

__all__ = [
    "RunSpec",
    "Store",
    "Study",
    "StudyError",
    "StudyResult",
    "TIMING_FIELDS",
    "Variable",
    "bench_study",
    "benchmark_study",
    "load_study",
    "run_id",
    "run_study",
    "variable_names",
]
