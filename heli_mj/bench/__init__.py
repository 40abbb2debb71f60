"""``heli-mj bench``: the speed and memory targets of every room, measured in one run.

The bench is the top floor: it times the loops, the MCAP writer, studies, video, the
environments (:mod:`heli_mj.bench.env_speed`), the controllers from other toolchains and
identification, so it imports them all and nothing imports it but the command line.
:mod:`heli_mj.bench.measure` holds the rows and :func:`run_bench`.
"""

from heli_mj.bench.measure import run_bench

__all__ = ["run_bench"]
