"""Bring your own controller: load ``MODULE:FACTORY`` or ``path/to/file.py:FACTORY``.

Two kinds of controller come from other toolchains and need no factory: an FMU
(``path/to/controller.fmu``, :mod:`heli_mj.loop.fmu_controller`) and a controller in
another process (``tcp://HOST:PORT``, :mod:`heli_mj.loop.lockstep`); :func:`external_kind`
tells them apart, and :func:`load_controller` and :func:`source_info` take all three.

The factory is called as ``FACTORY(params, Ts)`` with the design model's parameters
(:class:`heli_mj_controllers.params.HeliParams`, the nominal Table 2 unless a preset says
otherwise) and the control period in seconds, and returns a controller of the public
interface (:mod:`heli_mj.loop.controller`, ``docs/controllers.md``). A factory that
declares a parameter named ``rig`` (or a third positional parameter) also gets the rig's
description, a :class:`heli_mj.loop.rig_info.RigInfo` (trim voltage, arm moment, travel
inertia, damping, encoders, ...): ``FACTORY(params, Ts, rig=rig)``. The signature is read
once, when the controller is loaded (:func:`wants_rig`).

Every way this can fail is one line naming the controller (:class:`ControllerError`):
a file or module that does not exist or does not import, a missing factory, a factory
that raises or returns something that is not a controller. :func:`source_info`
records where the controller came from and the sha256 of its file, so a run's
``config.json`` says exactly which code ran.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import inspect
import sys
from pathlib import Path
from typing import Any

from heli_mj.errors import one_line
from heli_mj.loop.controller import (
    Controller,
    ControllerError,
    check_controller,
    user_code_error,
)
from heli_mj.loop.usercode import USER_CODE


def external_kind(spec: str) -> str | None:
    """``"fmu"`` for ``*.fmu``, ``"lockstep"`` for ``tcp://...``, None for Python."""
    if spec.startswith("tcp://"):
        return "lockstep"
    if spec.lower().endswith(".fmu"):
        return "fmu"
    return None


def check_spec(spec: str) -> None:
    """Raise :class:`ControllerError` (one line) unless ``spec`` is well formed."""
    kind = external_kind(spec)
    if kind == "lockstep":
        from heli_mj.loop.lockstep import parse_address

        parse_address(spec)
    elif kind is None:
        split_spec(spec)


def split_spec(spec: str) -> tuple[str, str]:
    """``("path/file.py" or "package.module", "factory")``."""
    target, sep, factory = spec.rpartition(":")
    if not sep or not target or not factory.isidentifier():
        raise ControllerError(
            f"controller {spec!r}: expected MODULE:FACTORY or path/to/file.py:FACTORY"
        )
    return target, factory


def is_path(target: str) -> bool:
    return target.endswith(".py") or "/" in target or "\\" in target


def _module_name(path: Path) -> str:
    digest = hashlib.sha256(str(path).encode()).hexdigest()[:12]
    return f"heli_mj_user_{path.stem}_{digest}"


def load_module(spec: str, base: Path | None = None) -> tuple[Any, Path | None]:
    """The module of ``spec`` (imported once per process) and its file."""
    target, _ = split_spec(spec)
    if is_path(target):
        path = Path(target)
        if not path.is_absolute() and base is not None:
            path = base / path
        path = path.resolve()
        if not path.is_file():
            raise ControllerError(f"controller {spec}: no such file: {target}")
        name = _module_name(path)
        module = sys.modules.get(name)
        if module is None:
            loader_spec = importlib.util.spec_from_file_location(name, path)
            if loader_spec is None or loader_spec.loader is None:
                raise ControllerError(f"controller {spec}: cannot load {target} as Python")
            module = importlib.util.module_from_spec(loader_spec)
            sys.modules[name] = module
            try:
                with USER_CODE:
                    loader_spec.loader.exec_module(module)
            except BaseException as exc:  # noqa: BLE001 - sys.exit() at import too: one line
                sys.modules.pop(name, None)
                user_code_error(spec, "", exc)  # re-raises a real signal
                raise ControllerError(
                    f"controller {spec}: importing {target} failed: "
                    f"{type(exc).__name__}: {one_line(exc, limit=200, with_type=False)}"
                ) from None
        return module, path
    try:
        with USER_CODE:
            module = importlib.import_module(target)
    except BaseException as exc:  # noqa: BLE001 - user code: one line
        user_code_error(spec, "", exc)  # re-raises a real signal
        raise ControllerError(
            f"controller {spec}: cannot import {target}: {type(exc).__name__}: {one_line(exc, limit=200, with_type=False)}"
        ) from None
    file = getattr(module, "__file__", None)
    return module, Path(file) if file else None


def wants_rig(factory: Any) -> str | None:
    """How ``factory`` takes the rig description: ``"keyword"`` (a parameter named ``rig``),
    ``"positional"`` (a third positional parameter of another name) or None (``(params,
    Ts)`` only, today's factories; also when the signature cannot be read)."""
    try:
        sig = inspect.signature(factory)
    except (TypeError, ValueError):
        return None
    positional = []
    for p in sig.parameters.values():
        if p.name == "rig" and p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY):
            return "keyword"
        if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD):
            positional.append(p)
        elif p.kind is p.VAR_POSITIONAL:
            return None
    return "positional" if len(positional) >= 3 else None


def default_rig(params: Any, Ts: float) -> Any:
    """The description of the preset whose parameters are ``params`` (the paper rig's
    numbers beyond them when none is), for callers that name no rig."""
    from heli_mj.loop.rig_info import describe_rig
    from heli_mj.plants.presets import PAPER, PRESETS

    preset = next((p for p in PRESETS.values() if p.params == params), PAPER)
    return describe_rig(preset, params, Ts)


def _fmu_path(spec: str, base: Path | None) -> Path:
    path = Path(spec)
    if not path.is_absolute() and base is not None:
        path = base / path
    return path.resolve()


def load_controller(
    spec: str,
    params: Any,
    Ts: float,
    base: Path | None = None,
    rig: Any = None,
    controller_params: dict[str, float] | None = None,
) -> Controller:
    """Build the controller of ``spec`` for ``params`` and ``Ts`` (checked, not yet reset).

    ``rig``: the :class:`~heli_mj.loop.rig_info.RigInfo` handed to a factory that asks for
    it (:func:`wants_rig`); None: :func:`default_rig`. ``controller_params`` are an FMU's
    parameters for this run (refused for the others).
    """
    kind = external_kind(spec)
    if controller_params and kind != "fmu":
        raise ControllerError(
            f"controller {spec}: controller parameters are for FMU "
            "controllers (a Python factory takes its own arguments)"
        )
    if kind == "fmu":
        from heli_mj.loop.fmu_controller import FmuController

        fmu = FmuController(_fmu_path(spec, base), Ts, controller_params, spec=spec)
        check_controller(fmu, Ts)
        return fmu
    if kind == "lockstep":
        from heli_mj.loop.lockstep import LockstepController

        lockstep = LockstepController(spec, Ts)
        check_controller(lockstep, Ts)
        return lockstep
    module, _ = load_module(spec, base)
    _, factory_name = split_spec(spec)
    factory = getattr(module, factory_name, None)
    if factory is None:
        raise ControllerError(f"controller {spec}: the module has no {factory_name!r}")
    if not callable(factory):
        raise ControllerError(f"controller {spec}: {factory_name} is not callable")
    how = wants_rig(factory)
    if how is not None and rig is None:
        rig = default_rig(params, Ts)
    try:
        with USER_CODE:
            if how == "keyword":
                controller = factory(params, Ts, rig=rig)
            elif how == "positional":
                controller = factory(params, Ts, rig)
            else:
                controller = factory(params, Ts)
    except BaseException as exc:  # noqa: BLE001 - user code, sys.exit() too: one line
        user_code_error(spec, "", exc)  # re-raises a real signal
        call = "(params, Ts)" if how is None else "(params, Ts, rig)"
        raise ControllerError(
            f"controller {spec}: {factory_name}{call} raised {type(exc).__name__}: {one_line(exc, limit=200, with_type=False)}"
        ) from None
    try:
        check_controller(controller, Ts)
    except ControllerError as exc:
        raise ControllerError(
            f"controller {spec}: {exc}".replace(
                f"controller {spec}: controller ", f"controller {spec}: "
            )
        ) from None
    if not getattr(controller, "name", None):
        try:
            controller.name = spec
        except AttributeError:
            pass
    return controller


def source_info(spec: str, base: Path | None = None) -> dict[str, Any]:
    """Where the controller's code lives and the sha256 of that file (for an FMU: its
    FMI identity too; for a lockstep controller: its address)."""
    kind = external_kind(spec)
    if kind == "fmu":
        from heli_mj.loop.fmu_controller import fmu_identity

        path = _fmu_path(spec, base)
        if not path.is_file():
            raise ControllerError(f"controller {spec}: no such file: {spec}")
        return fmu_identity(path, spec)
    if kind == "lockstep":
        from heli_mj.loop.lockstep import lockstep_identity

        return lockstep_identity(spec)
    _, source = load_module(spec, base)
    info: dict[str, Any] = {"spec": spec}
    if source is not None and source.is_file():
        info["file"] = source.name
        info["sha256"] = hashlib.sha256(source.read_bytes()).hexdigest()
    return info
