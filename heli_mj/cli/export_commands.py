"""``heli-mj export-fmu``: the rig written as an FMI 2.0 co-simulation FMU."""

from __future__ import annotations

import argparse

from heli_mj.cli.signals import Interrupt


def cmd_export_fmu(args: argparse.Namespace, interrupt: Interrupt) -> int:
    from heli_mj.export.rig_fmu import export_rig_fmu

    out = export_rig_fmu(
        args.out,
        rig=args.rig,
        plant=args.plant,
        dt_control=args.dt_control,
        replace=args.replace,
    )
    print(
        f"the {args.rig} rig ({args.plant} plant, control period {args.dt_control:g} s) "
        f"written as an FMI 2.0 co-simulation FMU to {out}"
    )
    return 0
