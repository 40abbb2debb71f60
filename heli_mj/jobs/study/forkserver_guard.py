"""Imported once, by the process pool's forkserver only: it dies with the study process.

The forkserver imports the modules of ``set_forkserver_preload`` when it starts; this
one's import sets the parent-death signal of that process
(:func:`heli_mj.processes.die_with_parent`), so that ``kill -9`` of a study
leaves no forkserver behind (and its workers, which do the same, follow it).
"""

from heli_mj.processes import die_with_parent

die_with_parent()
