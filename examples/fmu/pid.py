"""The law of the example FMU and lockstep clients (pid_law.h), in Python.

``heli-mj run --controller examples/fmu/pid.py:make`` runs it as a Python controller;
the tests run the FMUs built from ``pid_law.h`` (``build.py``) and the lockstep clients
(``examples/lockstep/``) against it to 1e-12. Gains in V/rad, V s/rad, V/(rad s), V.
"""

from __future__ import annotations

import numpy as np

DEFAULTS = {"K_eps": 40.0, "K_p": 10.0, "K_deps": 15.0, "K_dp": 2.0, "K_i": 20.0, "u_trim": 0.0}


class PID:
    """PD on elevation and pitch, integral of the elevation error (pid_law.h)."""

    def __init__(self, Ts: float, **gains: float) -> None:
        self.Ts = Ts
        self.g = {**DEFAULTS, **gains}
        self.z = 0.0

    def reset(self) -> None:
        self.z = 0.0

    def step(self, t: float, y: np.ndarray, r: np.ndarray) -> np.ndarray:
        g = self.g
        e_eps, e_p = y[0] - r[0], y[1] - r[1]
        e_deps, e_dp = y[2] - r[2], y[3] - r[3]
        common = g["u_trim"] - g["K_eps"] * e_eps - g["K_deps"] * e_deps - g["K_i"] * self.z
        diff = -g["K_p"] * e_p - g["K_dp"] * e_dp
        self.z = self.z + self.Ts * e_eps
        return np.array([common + diff, common - diff])


def make(params, Ts):
    return PID(Ts)
