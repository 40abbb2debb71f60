"""How the loop runs (``RunConfig.loop``, ``--loop``): ``auto`` (compiled when the
controller has a kernel), ``compiled`` or ``plain`` (``docs/architecture.md``, One loop).

Its own module, importing nothing, so that the settings can name the modes without
loading the loop.
"""

from __future__ import annotations

from typing import Literal, get_args

LoopMode = Literal["auto", "compiled", "plain"]
LOOPS: tuple[str, ...] = get_args(LoopMode)
