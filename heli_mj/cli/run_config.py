"""A run's settings from the command line: the ``--set`` names and their values, the
controller's parameters, the measurement and command chains of ``--rig-chain``, the
:class:`~heli_mj.settings.RunConfig` they make, its default output folder, and
``heli-mj run --list-settings``."""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from heli_mj.cli.errors import UsageError

if TYPE_CHECKING:
    from heli_mj.settings import RunConfig


def setting_names() -> tuple[list[tuple[str, str, Any, str]], list[tuple[str, str, Any, str]]]:
    """``(name, unit, default, what)`` of every plant parameter and mismatch option."""
    from heli_mj.plants.rig import Mismatch
    from heli_mj_controllers.params import NOMINAL, HeliParams

    def rows(cls: Any, instance: Any) -> list[tuple[str, str, Any, str]]:
        out = []
        fields = getattr(cls, "__pydantic_fields__", {})
        for f in dataclasses.fields(cls):
            info = fields.get(f.name)
            extra = getattr(info, "json_schema_extra", None)
            unit = extra.get("unit", "") if isinstance(extra, dict) else ""
            out.append(
                (
                    f.name,
                    unit,
                    getattr(instance, f.name),
                    (getattr(info, "description", None) or "").strip(),
                )
            )
        return out

    return rows(HeliParams, NOMINAL), rows(Mismatch, Mismatch())


def parse_sets(items: list[str]) -> tuple[dict[str, float], dict[str, float]]:
    """Split ``--set NAME=VALUE`` into plant parameters and MuJoCo mismatch options."""
    import math

    params_rows, mismatch_rows = setting_names()
    param_names = [r[0] for r in params_rows]
    mismatch_names = [r[0] for r in mismatch_rows]
    params: dict[str, float] = {}
    mismatch: dict[str, float] = {}
    for item in items:
        name, sep, text = item.partition("=")
        if not sep:
            raise UsageError(f"heli-mj: --set expects NAME=VALUE, got {item!r}")
        if name not in param_names and name not in mismatch_names:
            raise UsageError(
                f"heli-mj: --set {name}: unknown name; plant parameters: "
                f"{', '.join(param_names)}; MuJoCo mismatch options: "
                f"{', '.join(mismatch_names)} (heli-mj run --list-settings)"
            )
        try:
            value = float(text)
        except ValueError:
            raise UsageError(f"heli-mj: --set {name}: expected a number, got {text!r}") from None
        if not math.isfinite(value):
            raise UsageError(f"heli-mj: --set {name}: expected a finite number, got {text!r}")
        if name in params or name in mismatch:
            raise UsageError(f"heli-mj: --set {name}: given twice")
        (params if name in param_names else mismatch)[name] = value
    return params, mismatch


def _parse_controller_params(items: list[str]) -> dict[str, float]:
    """``--controller-param NAME=VALUE`` as a table of numbers (one line if malformed)."""
    import math

    out: dict[str, float] = {}
    for item in items:
        name, sep, text = item.partition("=")
        if not sep or not name:
            raise UsageError(f"heli-mj: --controller-param expects NAME=VALUE, got {item!r}")
        try:
            value = float(text)
        except ValueError:
            raise UsageError(
                f"heli-mj: --controller-param {name}: expected a number, got {text!r}"
            ) from None
        if not math.isfinite(value):
            raise UsageError(
                f"heli-mj: --controller-param {name}: expected a finite number, got {text!r}"
            )
        if name in out:
            raise UsageError(f"heli-mj: --controller-param {name}: given twice")
        out[name] = value
    return out


def config_from_args(args: argparse.Namespace, plant: str | None = None) -> RunConfig:
    from heli_mj.settings import RunConfig, takes_mismatch

    plant = plant or getattr(args, "plant", "mujoco")
    params, mismatch = parse_sets(args.set)
    if mismatch and not takes_mismatch(plant):
        raise UsageError(
            f"heli-mj: --set {', '.join(mismatch)}: a MuJoCo mismatch option, "
            "not a Table 2 parameter (mismatch options need --plant mujoco)"
        )
    return RunConfig.from_dict(
        {
            "plant": plant,
            "rig": args.rig,
            "case": args.case,
            "design": args.design,
            "gains": args.gains,
            "controller": args.controller,
            "duration": args.duration,
            "seed": args.seed,
            **(
                {"controller_params": _parse_controller_params(args.controller_param)}
                if getattr(args, "controller_param", None)
                else {}
            ),
            "dt_control": args.dt_control,
            "dt_plant": args.dt_plant,
            "plant_params": params,
            "mismatch": mismatch,
            "loop": args.loop,
            **({"x0_deg": args.x0_deg} if args.x0_deg is not None else {}),
            **_chain_settings(args),
        },
        "command line",
    )


def _chain_settings(args: argparse.Namespace) -> dict[str, Any]:
    """``sensor`` and ``command`` tables of RunConfig from the realism options given."""
    sensor = {
        k: v
        for k, v in (
            ("encoder_counts", args.encoder_counts),
            ("rate_source", args.rate_source),
            ("rate_filter_hz", args.rate_filter_hz),
            ("delay_periods", args.sensor_delay),
        )
        if v is not None
    }
    command = {
        k: v
        for k, v in (
            ("limit_V", args.command_limit),
            ("slew_V_per_s", args.slew),
            ("delay_periods", args.command_delay),
        )
        if v is not None
    }
    if getattr(args, "rig_chain", False):
        from heli_mj.plants.presets import get_preset

        preset = get_preset(args.rig)
        sensor = {**preset.sensor_settings(), **sensor}
        command = {
            **{k: v for k, v in preset.command_settings().items() if v is not None},
            **command,
        }
    out: dict[str, Any] = {}
    if sensor:
        out["sensor"] = sensor
    if command:
        out["command"] = command
    return out


def default_out(cfg: RunConfig, suffix: str = "") -> Path:
    from heli_mj.loop.factory import external_kind
    from heli_mj.settings import label

    kind = external_kind(cfg.controller) if cfg.controller else None
    who = (
        cfg.design
        if not cfg.controller
        else label(Path(cfg.controller).stem)
        if kind == "fmu"
        else "tcp-" + label(cfg.controller[len("tcp://") :].partition("?")[0]).replace(":", "-")
        if kind == "lockstep"
        else label(cfg.controller.rpartition(":")[0])
    )
    stamp = time.strftime("%Y%m%d-%H%M%S")
    base = Path("runs") / f"{stamp}-{label(cfg.case)}-{Path(who).stem}-{suffix or cfg.plant}"
    out, i = base, 2
    while out.exists():  # two runs in the same second get their own folders
        out, i = base.with_name(f"{base.name}-{i}"), i + 1
    return out


def list_settings(rig: str = "paper") -> int:
    from heli_mj.plants.presets import get_preset

    preset = get_preset(rig)
    params, mismatch = setting_names()
    print("--set NAME=VALUE accepts (default, unit):")
    print(
        "  plant parameters (Table 2 of the paper; the plant differs, the design stays nominal):"
        if rig == "paper"
        else f"  plant parameters (the {rig} rig's; {', '.join(preset.fixed)} follow from its "
        "masses and cannot be set):"
    )
    for name, unit, default, what in params:
        if name in preset.fixed:
            continue
        if rig != "paper":
            default = f"{getattr(preset.params, name):.6g}"
        print(f"    {name:<22} {default!s:>10} {unit:<10} {what}")
    print("  MuJoCo mismatch options (--plant mujoco):")
    effects = preset.mismatch_defaults()
    for name, unit, default, what in mismatch:
        if name in effects:  # the rig's own effect (heli_mj.plants.presets.RigPreset.effects)
            default = f"{effects[name]:.6g}"
        print(f"    {name:<22} {default!s:>10} {unit:<10} {what}")
    return 0
