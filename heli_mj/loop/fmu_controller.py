"""A controller exported as an FMU (FMI 2.0 or 3.0 co-simulation), stepped at its period.

``--controller path/to/controller.fmu`` (and ``controllers = ["ctl.fmu"]`` in a study
file) runs a co-simulation FMU as a controller of the public interface
(:mod:`heli_mj.loop.controller`) through `fmpy <https://github.com/CATIA-Systems/FMPy>`_
(the ``fmi`` extra). Each control period heli-mj sets the FMU's inputs to the
measurement ``y`` and the reference ``r``, calls ``doStep(t, Ts)`` and reads the two
motor voltages from its outputs.

Variables are matched by name (``docs/controllers.md``, "FMU controllers"):

==================  =======================================  =====================
heli-mj signal      default FMU variable (causality)          unit
==================  =======================================  =====================
``y[0..5]``         ``elevation``, ``pitch``, ``elevation_rate``, rad, rad/s
                    ``pitch_rate``, ``travel``, ``travel_rate``
                    (input)
``r[0..5]``         the same names with ``_ref`` (input)       rad, rad/s
command             ``u_front``, ``u_back`` (output)           V
==================  =======================================  =====================

An FMU needs to declare only the inputs it uses; both outputs are required. A sidecar
TOML file beside the FMU (``controller.toml`` for ``controller.fmu``) renames any of
them and sets parameters::

    [inputs]            # heli-mj signal = FMU variable
    elevation = "y_eps"
    [outputs]
    u_front = "V_f"
    [parameters]        # FMU parameter = value, set before initialisation
    K_eps = 40.0

Parameters can also be set per run (``RunConfig.controller_params``, ``--controller-param
NAME=VALUE``), which override the sidecar's. Everything that can be wrong with an FMU
is one line naming it (:class:`~heli_mj.loop.controller.ControllerError`): not a zip or
no ``modelDescription.xml``, model exchange only, no binary for this platform, a
missing or mistyped variable, an unknown parameter, a status other than OK from
``doStep``/``setReal``. :func:`fmu_identity` is what ``config.json`` records: the FMI
version, the model name, its GUID (FMI 2) or instantiation token (FMI 3) and the
sha256 of the file.
"""

from __future__ import annotations

import hashlib
import math
import shutil
import tempfile
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from heli_mj.loop.controller import ControllerError

#: The measured output ``y`` as FMU inputs, in ``y``'s order (rad, rad/s).
Y_NAMES = ("elevation", "pitch", "elevation_rate", "pitch_rate", "travel", "travel_rate")
#: The reference ``r`` as FMU inputs, in ``r``'s order.
R_NAMES = tuple(f"{n}_ref" for n in Y_NAMES)
#: The command, front then back motor (V).
U_NAMES = ("u_front", "u_back")
SIDECAR_TABLES = ("inputs", "outputs", "parameters")


@dataclass(frozen=True)
class FmuMapping:
    """How heli-mj's signals are named in one FMU (defaults, then the sidecar's renames)."""

    inputs: dict[str, str] = field(default_factory=lambda: {n: n for n in (*Y_NAMES, *R_NAMES)})
    outputs: dict[str, str] = field(default_factory=lambda: {n: n for n in U_NAMES})
    parameters: dict[str, float] = field(default_factory=dict)


def sidecar_path(fmu: Path) -> Path:
    """The sidecar TOML of ``fmu`` (``ctl.fmu`` -> ``ctl.toml``)."""
    return fmu.with_suffix(".toml")


def read_mapping(fmu: Path, spec: str) -> FmuMapping:
    """The default mapping with the sidecar's changes, if there is a sidecar."""
    mapping = FmuMapping()
    side = sidecar_path(fmu)
    if not side.exists():
        return mapping
    from heli_mj_controllers.tomlfile import read_toml

    try:
        data, _ = read_toml(side, "FMU sidecar", ControllerError)
    except ControllerError as exc:
        raise ControllerError(f"controller {spec}: {exc}") from None
    unknown = sorted(set(data) - set(SIDECAR_TABLES))
    if unknown:
        raise ControllerError(
            f"controller {spec}: {side.name}: unknown table "
            f"{unknown[0]!r}; expected {', '.join(SIDECAR_TABLES)}"
        )
    for table, names in (("inputs", (*Y_NAMES, *R_NAMES)), ("outputs", U_NAMES)):
        entries = data.get(table, {})
        if not isinstance(entries, dict):
            raise ControllerError(f"controller {spec}: {side.name}: [{table}] must be a table")
        for key, value in entries.items():
            if key not in names:
                raise ControllerError(
                    f"controller {spec}: {side.name}: [{table}] {key}: not a "
                    f"heli-mj signal; expected one of {', '.join(names)}"
                )
            if not isinstance(value, str) or not value:
                raise ControllerError(
                    f"controller {spec}: {side.name}: [{table}] {key}: "
                    f"expected an FMU variable name, got {value!r}"
                )
            getattr(mapping, table)[key] = value
    params = data.get("parameters", {})
    if not isinstance(params, dict):
        raise ControllerError(f"controller {spec}: {side.name}: [parameters] must be a table")
    for key, value in params.items():
        mapping.parameters[key] = _number(spec, f"{side.name}: [parameters] {key}", value)
    return mapping


def _number(spec: str, where: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ControllerError(
            f"controller {spec}: {where}: expected a finite number, got {value!r}"
        )
    return float(value)


def _fmpy() -> Any:
    try:
        import fmpy
    except ImportError:
        raise ControllerError("FMU controllers need fmpy: pip install 'heli-mj[fmi]'") from None
    return fmpy


def _description(path: Path, spec: str) -> Any:
    fmpy = _fmpy()
    if not zipfile.is_zipfile(path):
        raise ControllerError(f"controller {spec}: {path.name} is not an FMU (not a zip file)")
    try:
        return fmpy.read_model_description(str(path), validate=False)
    except Exception as exc:  # noqa: BLE001 - a broken FMU is one line
        raise ControllerError(
            f"controller {spec}: {path.name}: cannot read its "
            f"modelDescription.xml: {' '.join(str(exc).split())[:200]}"
        ) from None


def fmu_identity(path: Path, spec: str | None = None) -> dict[str, Any]:
    """What ``config.json`` records of an FMU: FMI version, model, GUID/token, sha256."""
    md = _description(path, spec or str(path))
    token = getattr(md, "instantiationToken", None) or getattr(md, "guid", None)
    return {
        "spec": spec or str(path),
        "file": path.name,
        "kind": "fmu",
        "fmi_version": md.fmiVersion,
        "model_name": md.modelName,
        "guid" if md.fmiVersion.startswith("2") else "instantiation_token": token,
        "sha256": hashlib.sha256(path.read_bytes()).hexdigest(),
    }


class FmuController:
    """An FMI 2.0/3.0 co-simulation FMU as a controller (module docstring).

    Args:
        path: the ``.fmu`` file.
        Ts: the control period, s (the FMU's communication step).
        parameters: FMU parameters set before initialisation, overriding the sidecar's.
        spec: how messages name the controller (default: the path).
    """

    def __init__(
        self,
        path: str | Path,
        Ts: float,
        parameters: Mapping[str, float] | None = None,
        spec: str | None = None,
    ) -> None:
        self.path = Path(path)
        self.spec = spec or str(path)
        self.name = self.spec
        self.Ts = float(Ts)
        if not self.path.is_file():
            raise ControllerError(f"controller {self.spec}: no such file: {self.path}")
        self.md = md = _description(self.path, self.spec)
        version = str(md.fmiVersion)
        if not (version.startswith("2.") or version.startswith("3.")):
            raise ControllerError(
                f"controller {self.spec}: FMI {version} is not supported "
                "(FMI 2.0 or 3.0 co-simulation)"
            )
        if md.coSimulation is None:
            raise ControllerError(
                f"controller {self.spec}: the FMU has no co-simulation "
                "interface (model exchange only): export it for "
                "co-simulation"
            )
        fmpy = _fmpy()
        platforms = fmpy.supported_platforms(str(self.path))
        platform = fmpy.platform  # supported_platforms names FMI 3 folders the FMI 2 way
        if platform not in platforms:
            raise ControllerError(
                f"controller {self.spec}: the FMU has no binary for this "
                f"platform ({platform}); it has {', '.join(platforms) or 'none'}"
            )
        self.version = 3 if version.startswith("3.") else 2
        mapping = read_mapping(self.path, self.spec)
        params = {
            **mapping.parameters,
            **{k: _number(self.spec, f"parameter {k}", v) for k, v in (parameters or {}).items()},
        }
        variables = {v.name: v for v in md.modelVariables}
        real = ("Real",) if self.version == 2 else ("Float64",)

        def find(name: str, causalities: tuple[str, ...], what: str) -> Any:
            var = variables.get(name)
            if var is None:
                raise ControllerError(
                    f"controller {self.spec}: the FMU has no variable {name!r} ({what})"
                )
            if var.type not in real:
                raise ControllerError(
                    f"controller {self.spec}: variable {name!r} ({what}) is "
                    f"{var.type}, expected {real[0]}"
                )
            if var.causality not in causalities:
                raise ControllerError(
                    f"controller {self.spec}: variable {name!r} ({what}) has "
                    f"causality {var.causality}, expected "
                    f"{' or '.join(causalities)}"
                )
            return var

        self._u_vr = [find(mapping.outputs[n], ("output",), n).valueReference for n in U_NAMES]
        by_fmu_name = {
            fmu_name: i
            for i, fmu_name in enumerate([mapping.inputs[n] for n in (*Y_NAMES, *R_NAMES)])
        }
        used = []
        for var in md.modelVariables:
            if var.causality != "input":
                continue
            if var.name not in by_fmu_name:
                raise ControllerError(
                    f"controller {self.spec}: FMU input {var.name!r} is not "
                    f"a heli-mj signal; map it in {sidecar_path(self.path).name} "
                    "([inputs])"
                )
            find(var.name, ("input",), "input")
            used.append((by_fmu_name[var.name], var.valueReference))
        for signal, name in mapping.inputs.items():
            if name != signal and name not in variables:
                raise ControllerError(
                    f"controller {self.spec}: {sidecar_path(self.path).name} "
                    f"maps {signal} to {name!r}, which the FMU does not have"
                )
        self._in_index = np.array([i for i, _ in used], dtype=np.intp)
        self._in_vr = [vr for _, vr in used]
        self._params = []
        for key, value in params.items():
            var = find(key, ("parameter",), "parameter")
            self._params.append((var.valueReference, value))
        self._buf = np.zeros(12)
        self._fmu: Any = None
        self._unzipped: str | None = None

    # -- the FMU's life ---------------------------------------------------------------

    def _call(self, what: str, fn: Any, *args: Any, **kwargs: Any) -> Any:
        try:
            return fn(*args, **kwargs)
        except Exception as exc:  # noqa: BLE001 - fmpy raises FMICallException and others
            raise ControllerError(
                f"controller {self.spec}: {what} failed: "
                f"{' '.join(str(exc).split())[:200] or type(exc).__name__}"
            ) from None

    def _free(self) -> None:
        if self._fmu is not None:
            fmu, self._fmu = self._fmu, None
            try:
                fmu.terminate()
            except Exception:  # noqa: BLE001, S110 - tearing down a failed instance
                pass
            try:
                fmu.freeInstance()
            except Exception:  # noqa: BLE001, S110
                pass
        if self._unzipped is not None:
            shutil.rmtree(self._unzipped, ignore_errors=True)
            self._unzipped = None

    def reset(self) -> None:
        """A fresh instance, parameters set, initialised at t = 0."""
        self._free()
        fmpy = _fmpy()
        self._unzipped = tempfile.mkdtemp(prefix="heli-mj-fmu-")
        fmpy.extract(str(self.path), self._unzipped)
        ident = self.md.coSimulation.modelIdentifier
        if self.version == 2:
            from fmpy.fmi2 import FMU2Slave

            fmu = FMU2Slave(
                guid=self.md.guid,
                unzipDirectory=self._unzipped,
                modelIdentifier=ident,
                instanceName="heli_mj",
            )
            self._call("instantiate", fmu.instantiate)
            self._fmu = fmu
            self._call("setupExperiment", fmu.setupExperiment, startTime=0.0)
            self._set = fmu.setReal
            self._get = fmu.getReal
        else:
            from fmpy.fmi3 import FMU3Slave

            fmu = FMU3Slave(
                guid=self.md.instantiationToken,
                unzipDirectory=self._unzipped,
                modelIdentifier=ident,
                instanceName="heli_mj",
            )
            self._call("instantiate", fmu.instantiate)
            self._fmu = fmu
            self._set = fmu.setFloat64
            self._get = fmu.getFloat64
        for vr, value in self._params:
            self._call(f"setting parameter {vr}", self._set, [vr], [value])
        if self.version == 2:
            self._call("enterInitializationMode", fmu.enterInitializationMode)
        else:
            self._call("enterInitializationMode", fmu.enterInitializationMode, startTime=0.0)
        self._call("exitInitializationMode", fmu.exitInitializationMode)

    def step(self, t: float, y: np.ndarray, r: np.ndarray) -> np.ndarray:
        if self._fmu is None:
            raise ControllerError(f"controller {self.spec}: step() before reset()")
        buf = self._buf
        buf[:6] = y
        buf[6:] = r
        if self._in_vr:
            self._call(
                f"setting inputs at t = {t:.4f} s",
                self._set,
                self._in_vr,
                buf[self._in_index].tolist(),
            )
        self._call(
            f"doStep at t = {t:.4f} s",
            self._fmu.doStep,
            currentCommunicationPoint=float(t),
            communicationStepSize=self.Ts,
        )
        return np.asarray(
            self._call(f"reading outputs at t = {t:.4f} s", self._get, self._u_vr), dtype=np.float64
        )

    def close(self) -> None:
        """Terminate and free the instance (also at garbage collection)."""
        self._free()

    def __del__(self) -> None:
        try:
            self._free()
        except Exception:  # noqa: BLE001, S110 - interpreter shutdown
            pass
