"""``heli-mj export-fmu``: the rig packed as an FMI 2.0 co-simulation FMU.

:func:`export_rig_fmu` checks the settings as a run checks them (a
:class:`~heli_mj.settings.RunConfig`, and the plant built once), then has ``pythonfmu``
pack :class:`heli_mj.export.rig_slave.HeliMjRig` with the settings (and a rig file) in
the FMU's resources. The FMU runs in the importing machine's Python, which needs
heli-mj installed (``needsExecutionTool``; ``pythonfmu``'s embedding library for
linux64 and win64 ships in the FMU). The file is written under a temporary name and
renamed: an ``.fmu`` is never left half written, and an existing one is replaced only
with ``replace=True``.
"""

from __future__ import annotations

import json
import os
import shutil
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path

from heli_mj.errors import InputError


class ExportError(ValueError, InputError):
    """Settings or an output path that make no rig FMU (one line)."""


try:
    from heli_mj.export.rig_slave import MODEL_IDENTIFIER, SETTINGS_FILE, build_plant
except ModuleNotFoundError as exc:  # pythonfmu is the fmi extra's
    if exc.name != "pythonfmu":
        raise
    raise ExportError("the rig as an FMU needs pythonfmu: pip install 'heli-mj[fmi]'") from None

#: the module an FMU's Python loads (``resources/<name>.py``): it names the slave class
SLAVE_MODULE = "heli_mj_rig"
SLAVE_SOURCE = (
    '"""heli-mj\'s rig as an FMI 2.0 co-simulation slave (written by heli-mj export-fmu)."""\n'
    "\n"
    f"from heli_mj.export.rig_slave import {MODEL_IDENTIFIER}\n"
    "\n"
    f'__all__ = ["{MODEL_IDENTIFIER}"]\n'
)


def export_rig_fmu(
    out: Path,
    *,
    rig: str = "paper",
    plant: str = "mujoco",
    dt_control: float = 1e-3,
    disturbance_scale: float = 1.0,
    x0: Sequence[float] = (0.0, 0.0, 0.0),
    replace: bool = False,
) -> Path:
    """Write the rig of these settings as an FMU to ``out`` and return ``out``.

    Args:
        out: the ``.fmu`` file to write (its folder is made).
        rig: a preset name or a rig file (``.toml``; it is copied into the FMU).
        plant: ``mujoco`` or ``analytic``.
        dt_control: the control period, s (every communication step is whole periods).
        disturbance_scale: the rig's disturbance scale (1: the paper's).
        x0: the initial elevation, pitch and travel, rad (parameters of the FMU).
        replace: replace an existing ``out``.

    Raises:
        ExportError: an output that is not a new ``.fmu`` file, a bad ``x0``.
        heli_mj.settings.ConfigError: settings that make no rig (an unknown rig, a
            period that is not whole plant steps).
    """
    out = Path(out)
    if out.suffix.lower() != ".fmu":
        raise ExportError(f"--out: expected a file name ending .fmu, got {str(out)!r}")
    if out.is_dir():
        raise ExportError(f"--out: {out} is a folder; name the .fmu file to write")
    if out.exists() and not replace:
        raise ExportError(f"--out: {out} exists; choose another name or pass --replace")
    x0 = [float(a) for a in x0]
    if len(x0) != 3 or not all(abs(a) < 1e3 for a in x0):
        raise ExportError(f"x0: expected three finite angles in rad, got {x0}")
    rig_file = None if rig in _presets() else Path(rig)
    build_plant(rig, plant, dt_control, disturbance_scale, None, "export-fmu")  # refuses bad ones
    settings = {
        "rig": rig if rig_file is None else rig_file.name,
        "plant": plant,
        "dt_control": float(dt_control),
        "disturbance_scale": float(disturbance_scale),
        "x0": x0,
    }
    out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="heli-mj-fmu-") as tmp:
        folder = Path(tmp)
        script = folder / "slave" / f"{SLAVE_MODULE}.py"
        script.parent.mkdir()
        script.write_text(SLAVE_SOURCE)
        files = [folder / SETTINGS_FILE]
        files[0].write_text(json.dumps(settings, indent=2) + "\n")
        if rig_file is not None:
            files.append(folder / rig_file.name)
            shutil.copyfile(rig_file, files[-1])
        partial = folder / f"{MODEL_IDENTIFIER}.fmu"
        _build(script, partial, files)
        fd, staged = tempfile.mkstemp(prefix=f".{out.name}.", suffix=".partial", dir=out.parent)
        os.close(fd)
        try:
            shutil.copyfile(partial, staged)
            os.replace(staged, out)
        except BaseException:
            Path(staged).unlink(missing_ok=True)
            raise
    return out


def _presets() -> tuple[str, ...]:
    from heli_mj.plants.presets import RIGS

    return RIGS


def _build(script: Path, dest: Path, files: list[Path]) -> None:
    """``pythonfmu``'s builder, without the import path and module it leaves behind.

    The builder imports the slave module by its name: a module of that name already
    loaded (an FMU of this kind running in this process registers one) is set aside
    for the build and put back after it.
    """
    from pythonfmu import FmuBuilder

    path, loaded = list(sys.path), sys.modules.pop(SLAVE_MODULE, None)
    try:
        # pythonfmu 0.7's library cannot instantiate a slave again in a process once one
        # was freed there (docs/controllers.md): the FMU says so to its importer
        FmuBuilder.build_FMU(
            script, dest=dest, project_files=files, canBeInstantiatedOnlyOncePerProcess=True
        )
    finally:
        sys.path[:] = path
        sys.modules.pop(SLAVE_MODULE, None)
        if loaded is not None:
            sys.modules[SLAVE_MODULE] = loaded
