"""``heli-mj synth``: the LMIs of Theorems 2-4 solved (or the corrected gains), the
gains and their provenance printed, and written with ``--out``."""

from __future__ import annotations

import argparse
import json
from typing import Any

from heli_mj.cli.errors import UsageError
from heli_mj.cli.signals import Interrupt

SYNTH_PARAMS = {
    "integrated": ("eps1", "eps2", "eps3"),
    "separated": ("eps_s", "gamma_s1", "gamma_s2"),
}


def _synth_params(args: argparse.Namespace) -> dict[str, Any]:
    import math

    known = SYNTH_PARAMS[args.design]
    out: dict[str, Any] = {}
    for item in args.param:
        name, sep, text = item.partition("=")
        if not sep:
            raise UsageError(f"heli-mj: --param expects NAME=VALUE, got {item!r}")
        if name not in known:
            raise UsageError(
                f"heli-mj: --param {name}: not a parameter of the {args.design} "
                f"design; expected one of {', '.join(known)}"
            )
        try:
            value = float(text)
        except ValueError:
            raise UsageError(f"heli-mj: --param {name}: expected a number, got {text!r}") from None
        if not value > 0 or not math.isfinite(value) or value > 1e9:
            raise UsageError(
                f"heli-mj: --param {name}: expected a positive number up to 1e9, got {text!r}"
            )
        out[name] = value
    if args.lambda_ is not None:
        try:
            values = [float(v) for v in args.lambda_.split(",")]
        except ValueError:
            raise UsageError(f"heli-mj: --lambda: expected L1,L2, got {args.lambda_!r}") from None
        if len(values) not in (1, 2) or not all(math.isfinite(v) and 0 < v <= 1e4 for v in values):
            raise UsageError(
                f"heli-mj: --lambda: expected one or two positive numbers up to "
                f"1e4, got {args.lambda_!r}"
            )
        out["Lambda"] = values if len(values) == 2 else values[0]
    return out


def cmd_synth(args: argparse.Namespace, interrupt: Interrupt) -> int:
    from heli_mj.plants.presets import get_preset
    from heli_mj_controllers import synthesis
    from heli_mj_controllers.model import design_model

    params = get_preset(args.rig).params
    if args.corrected:
        if args.param or args.lambda_ or args.gamma or args.min_gamma:
            raise UsageError(
                "heli-mj: --corrected takes no --param, --lambda, --gamma or "
                "--min-gamma (its parameters are fixed, see docs/paper-notes.md)"
            )
        gains = (
            synthesis.corrected_gains(params)
            if args.design == "integrated"
            else synthesis.corrected_separated_gains(params)
        )
    else:
        gains = synthesis.synthesize(
            args.design,
            args.variant,
            gamma=args.gamma,
            min_gamma=args.min_gamma,
            heli=params,
            **_synth_params(args),
        )
        gains.provenance.update(synthesis.design_params_record(params))
        if args.smc == "remark3":
            smc = synthesis.smc_constants(gains.Kx, gains.N1, design_model(params))
            gains = gains.with_smc(**smc)
    if args.rig != "paper":
        print(
            f"designed on the {args.rig} rig's nominal model: b1 {params.b1:.4g}, b2 "
            f"{params.b2:.4g} 1/(V s^2), L_f {params.lipschitz:.4g} 1/s^2"
        )
    prov = gains.provenance
    gamma = prov.get("gamma")
    gamma_text = (
        ", ".join(f"{k} {v:.4g}" for k, v in gamma.items())
        if isinstance(gamma, dict)
        else _fmt(gamma)
    )
    print(
        f"theorem {prov.get('theorem')} ({args.design}, {prov.get('variant')}): status "
        f"{prov.get('status')}, gamma {gamma_text}, largest LMI eigenvalue at the solution "
        f"{_fmt(prov.get('lmi_max_eig'))}, {_fmt(prov.get('solve_time_s'))} s"
    )
    print(
        f"SMC constants: phi {gains.phi:.4g}, varphi {gains.varphi:.4g}, epsilon "
        f"{gains.epsilon:.4g}, sigma {gains.sigma:.4g}, theta0 {gains.theta0:.4g} "
        f"(boundary-layer gain (varphi + epsilon)/theta0 = "
        f"{(gains.varphi + gains.epsilon) / gains.theta0:.3g} 1/s)"
    )
    if args.min_gamma:
        print(
            f"minimal gamma: {gamma_text}"
            + (
                " (gamma_s2 kept: Theorem 3 has no positive lower bound)"
                if isinstance(gamma, dict)
                else ""
            )
        )
    if args.out is not None:
        from heli_mj.records.files import atomic_write

        args.out.parent.mkdir(parents=True, exist_ok=True)
        atomic_write(args.out, json.dumps(gains.to_dict(), indent=2) + "\n")
        print(f"gains written to {args.out}")
    return 0


def _fmt(value: object) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)
