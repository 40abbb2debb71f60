"""The rig as an FMI 2.0 co-simulation slave: heli-mj's plant behind ``pythonfmu``.

:class:`HeliMjRig` is what an ``.fmu`` of ``heli-mj export-fmu`` runs in the host's
Python (``pythonfmu``'s embedding library calls it). Its plant is built as ``heli-mj
run`` builds it (:func:`heli_mj.resolved.make_plant` of a
:class:`~heli_mj.settings.RunConfig`), so the FMU's rig is exactly heli-mj's, and it
advances with the plant's own period function (:meth:`Plant.step`), whole control
periods at a time with the input held (zero-order hold).

Variables (units in ``modelDescription.xml``):

- parameters (fixed: set before initialisation): ``rig`` (a preset name, or a rig file:
  a relative path is read from the FMU's resources, where ``export-fmu`` puts the rig
  file it was given), ``plant`` (``mujoco`` or ``analytic``), ``dt_control`` (s),
  ``disturbance_scale`` (1: the paper's disturbance), ``elevation_0``, ``pitch_0``,
  ``travel_0`` (rad, the initial angles; the rates start at 0);
- inputs ``v_front``, ``v_back`` (V): the motor voltages after the controller; the
  plant saturates them itself, as in every heli-mj run;
- outputs ``elevation``, ``pitch``, ``travel`` (rad), ``elevation_rate``,
  ``pitch_rate``, ``travel_rate`` (rad/s): the true state; ``v_front_applied``,
  ``v_back_applied`` (V): the voltages the plant applied in the last period (after its
  saturation); ``elevation_measured``, ``pitch_measured``, ``travel_measured`` (rad):
  the angles as the rig's encoders read them (the preset's or rig file's counts per
  revolution, :func:`heli_mj.sensing.chain.quantise`; the exact angle where a rig has
  none, as the paper's).

``do_step(t, h)`` refuses (``fmi2Discard`` with an error in the FMU's log) a step that
is not a whole number of control periods, a communication point that is not the
slave's own time (the slave cannot roll back), and any step after the rig diverged.
The rest of the measurement chain (noise, filter, rate estimation, delay) is the
importing model's.

The build-time settings come from ``heli_mj_rig.json`` in the FMU's resources
(:data:`SETTINGS_FILE`, written by :mod:`heli_mj.export.rig_fmu`).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any
from xml.etree.ElementTree import Element, SubElement

import numpy as np

# pythonfmu ships no type information (no py.typed): its names are Any to mypy
from pythonfmu import (
    DefaultExperiment,
    Fmi2Causality,
    Fmi2Slave,
    Fmi2Variability,
    Real,
    String,
)
from pythonfmu.enums import Fmi2Status

#: the build-time settings in the FMU's resources folder
SETTINGS_FILE = "heli_mj_rig.json"
#: the FMI model identifier (the name of the FMU's binary and of this class)
MODEL_IDENTIFIER = "HeliMjRig"
#: the settings of a slave built without a settings file (the paper's rig on MuJoCo)
DEFAULT_SETTINGS: dict[str, Any] = {
    "rig": "paper",
    "plant": "mujoco",
    "dt_control": 1e-3,
    "disturbance_scale": 1.0,
    "x0": [0.0, 0.0, 0.0],
}
#: the six outputs of the state, in the plant's order ``[eps, p, eps', p', lambda, lambda']``
STATE_OUTPUTS: tuple[tuple[str, str, str], ...] = (
    ("elevation", "rad", "elevation angle eps of the arm"),
    ("pitch", "rad", "pitch angle p of the motor bar"),
    ("elevation_rate", "rad/s", "elevation rate eps'"),
    ("pitch_rate", "rad/s", "pitch rate p'"),
    ("travel", "rad", "travel angle lambda about the vertical axis"),
    ("travel_rate", "rad/s", "travel rate lambda'"),
)
#: the units of modelDescription.xml in SI base units
UNITS: dict[str, dict[str, str]] = {
    "rad": {"rad": "1"},
    "rad/s": {"rad": "1", "s": "-1"},
    "s": {"s": "1"},
    "V": {"kg": "1", "m": "2", "s": "-3", "A": "-1"},
}
#: a step is whole periods when h / dt_control is within this of an integer
WHOLE_PERIODS_TOL = 1e-9


def whole_periods(step: float, period: float) -> int | None:
    """The number of control periods ``period`` in a communication step ``step``, or
    None where ``step`` is not a positive whole number of them."""
    if not (math.isfinite(step) and step > 0.0):
        return None
    n = step / period
    whole = round(n)
    if whole < 1 or abs(n - whole) > WHOLE_PERIODS_TOL * max(1.0, n):
        return None
    return int(whole)


def read_settings(resources: str | None) -> dict[str, Any]:
    """The build-time settings of the FMU whose resources folder is ``resources``."""
    settings = dict(DEFAULT_SETTINGS)
    if resources:
        path = Path(resources) / SETTINGS_FILE
        if path.is_file():
            settings.update(json.loads(path.read_text()))
    return settings


class HeliMjRig(Fmi2Slave):
    """heli-mj's rig as an FMI 2.0 co-simulation slave (see the module docstring)."""

    author = "heli-mj"
    description = (
        "heli-mj's 3-DOF helicopter rig (Quanser 3-DOF Hover/Helicopter; Lan et al.) as a "
        "co-simulation slave: motor voltages in, angles and rates out"
    )

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.modelName = MODEL_IDENTIFIER
        settings = read_settings(self.resources)
        self.rig = str(settings["rig"])
        self.plant = str(settings["plant"])
        self.dt_control = float(settings["dt_control"])
        self.disturbance_scale = float(settings["disturbance_scale"])
        self.elevation_0, self.pitch_0, self.travel_0 = (float(a) for a in settings["x0"])
        self.default_experiment = DefaultExperiment(start_time=0.0, step_size=self.dt_control)
        self.v_front = 0.0
        self.v_back = 0.0
        self._x = np.zeros(6)
        self._x[[0, 1, 4]] = (self.elevation_0, self.pitch_0, self.travel_0)
        self._applied = np.zeros(2)
        self._counts: tuple[int, int, int] = (0, 0, 0)
        self._plant: Any = None
        self._periods = 0
        self._failed = False
        self._units: dict[str, str] = {}

        for name, desc in (
            (
                "rig",
                "rig preset (paper, quanser, trento) or rig file (.toml; relative: "
                "in the FMU's resources)",
            ),
            ("plant", "the plant: mujoco (the MuJoCo rig) or analytic (the paper's model)"),
        ):
            self._register(
                String(
                    name,
                    causality=Fmi2Causality.parameter,
                    variability=Fmi2Variability.fixed,
                    description=desc,
                )
            )
        for name, unit, desc in (
            (
                "dt_control",
                "s",
                "control period: every communication step is a whole number of them",
            ),
            ("disturbance_scale", "", "scale of the rig's disturbance (1: the paper's)"),
            ("elevation_0", "rad", "initial elevation"),
            ("pitch_0", "rad", "initial pitch"),
            ("travel_0", "rad", "initial travel"),
        ):
            self._register(
                Real(
                    name,
                    causality=Fmi2Causality.parameter,
                    variability=Fmi2Variability.fixed,
                    description=desc,
                ),
                unit,
            )
        for name, desc in (
            ("v_front", "front motor voltage (saturated by the rig)"),
            ("v_back", "back motor voltage (saturated by the rig)"),
        ):
            self._register(Real(name, causality=Fmi2Causality.input, description=desc), "V")
        for i, (name, unit, desc) in enumerate(STATE_OUTPUTS):
            self._register(
                Real(
                    name,
                    causality=Fmi2Causality.output,
                    description=desc,
                    getter=self._state_getter(i),
                ),
                unit,
            )
        for i, name in enumerate(("v_front_applied", "v_back_applied")):
            self._register(
                Real(
                    name,
                    causality=Fmi2Causality.output,
                    description="voltage the rig applied in the last period (saturated)",
                    getter=self._applied_getter(i),
                ),
                "V",
            )

        for i, (name, desc) in enumerate(
            (
                ("elevation_measured", "elevation as the rig's encoder reads it"),
                ("pitch_measured", "pitch as the rig's encoder reads it"),
                ("travel_measured", "travel as the rig's encoder reads it"),
            )
        ):
            self._register(
                Real(
                    name,
                    causality=Fmi2Causality.output,
                    description=desc,
                    getter=self._measured_getter(i),
                ),
                "rad",
            )

    # -- variables -----------------------------------------------------------------

    def _register(self, var: Any, unit: str = "") -> None:
        self.register_variable(var)
        if unit:
            self._units[var.name] = unit

    def _state_getter(self, i: int) -> Any:
        return lambda: float(self._x[i])

    def _applied_getter(self, i: int) -> Any:
        return lambda: float(self._applied[i])

    def _measured_getter(self, i: int) -> Any:
        from heli_mj.sensing.chain import ANGLE_CHANNELS, quantise

        j = ANGLE_CHANNELS[i]
        return lambda: float(quantise(float(self._x[j]), float(self._counts[i])))

    def to_xml(self, model_options: dict[str, str] | None = None) -> Element:
        """pythonfmu's model description with each variable's unit and their definitions."""
        root: Element = super().to_xml(model_options or {})
        for var in root.iter("ScalarVariable"):
            unit = self._units.get(var.get("name", ""))
            real = var.find("Real")
            if unit and real is not None:
                real.set("unit", unit)
        definitions = Element("UnitDefinitions")
        for name in sorted(set(self._units.values())):
            SubElement(SubElement(definitions, "Unit", name=name), "BaseUnit", UNITS[name])
        root.insert(1, definitions)  # after CoSimulation, as the FMI 2.0 schema orders them
        return root

    # -- the FMI calls -------------------------------------------------------------

    def exit_initialization_mode(self) -> None:
        """Build the plant of the parameters as set, and put it at the initial angles."""
        from heli_mj.plants.presets import get_preset

        try:
            self._plant = build_plant(
                self.rig, self.plant, self.dt_control, self.disturbance_scale, self.resources
            )
            self._counts = get_preset(rig_path(self.rig, self.resources)).encoder_counts
        except Exception as exc:
            self._fail(f"the rig cannot be built: {exc}")
            raise
        x0 = np.array([self.elevation_0, self.pitch_0, 0.0, 0.0, self.travel_0, 0.0])
        self._plant.reset(x0)
        self._x = self._plant.state()
        self._applied = np.zeros(2)
        self._periods = 0

    def do_step(self, current_time: float, step_size: float) -> bool:
        if self._plant is None or self._failed:
            return self._fail("do_step: the rig is not initialised or has failed")
        n = whole_periods(step_size, self.dt_control)
        if n is None:
            return self._fail(
                f"do_step: a step of {step_size!r} s is not a whole number of control "
                f"periods of {self.dt_control!r} s"
            )
        t_own = self._periods * self.dt_control
        if abs(current_time - t_own) > WHOLE_PERIODS_TOL * max(1.0, abs(t_own)):
            return self._fail(
                f"do_step: communication point {current_time!r} s is not the rig's time "
                f"{t_own!r} s (the rig cannot roll back or skip)"
            )
        v = np.array([self.v_front, self.v_back], dtype=np.float64)
        plant = self._plant
        for _ in range(n):
            plant.step(self._periods * self.dt_control, v)
            self._periods += 1
        self._x = plant.state()
        self._applied = plant.applied()
        reason = plant.diverged()
        if reason is not None:
            self._failed = True
            return self._fail(
                f"the rig diverged by t = {self._periods * self.dt_control:g} s: {reason}"
            )
        return True

    def _fail(self, message: str) -> bool:
        self.log(message, Fmi2Status.error)
        return False


def rig_path(rig: str, resources: str | None) -> str:
    """``rig`` as heli-mj reads it: a relative ``.toml`` file is in ``resources``."""
    if rig.lower().endswith(".toml") and resources and not Path(rig).is_absolute():
        return str(Path(resources) / rig)
    return rig


def build_plant(
    rig: str,
    plant: str,
    dt_control: float,
    disturbance_scale: float,
    resources: str | None,
    source: str = "rig FMU",
) -> Any:
    """heli-mj's plant of these settings, as ``heli-mj run`` builds it.

    A rig that names a relative ``.toml`` file is read from ``resources`` (the FMU's,
    :func:`rig_path`).
    Raises :class:`heli_mj.settings.ConfigError` (one line naming ``source``) for
    settings that do not make a rig.
    """
    from heli_mj.resolved import make_plant
    from heli_mj.settings import RunConfig

    cfg = RunConfig.make(
        source,
        rig=rig_path(rig, resources),
        plant=plant,
        dt_control=dt_control,
        disturbance_scale=disturbance_scale,
        duration=max(1.0, dt_control),
    )
    return make_plant(cfg, cfg.plant_heli_params())
