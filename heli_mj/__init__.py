"""heli-mj: simulation loops, MuJoCo rig, logging, rendering and CLI around ``controllers``."""

import os as _os

# Headless rendering: choose EGL before anything imports MuJoCo, unless the user chose.
_os.environ.setdefault("MUJOCO_GL", "egl")

__version__ = "0.3.0"  # the same as pyproject.toml (tests/test_install.py)
