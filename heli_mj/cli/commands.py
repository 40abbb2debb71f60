"""The commands: parse, call the job with typed arguments and callbacks, print its summary."""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from heli_mj.cli.errors import classify
from heli_mj.cli.parser import UsageError, build_parser
from heli_mj.cli.signals import Interrupt, ignore_signals_in_worker, study_worker_signals

EXIT_FAILURE, EXIT_USAGE = 1, 2


def dispatch(argv: Sequence[str] | None, interrupt: Interrupt) -> int:
    try:
        args = build_parser().parse_args(argv)
        if args.command is None:
            raise UsageError(
                "heli-mj: a command is required ("
                + ", ".join(COMMANDS)
                + "); try 'heli-mj run' or 'heli-mj --help'"
            )
        return COMMANDS[args.command](args, interrupt)
    except KeyboardInterrupt:
        raise
    except Exception as exc:  # noqa: BLE001 - the last line of defence: one line, exit code
        code, text = classify(exc)
        print(text, file=sys.stderr)
        return code


def _one(text: str) -> str:
    return " ".join(text.split())


# -- progress ---------------------------------------------------------------------------


class LazyBar:
    """A tqdm bar as a ``progress(done, total)`` callback, shown from its first call.

    When stderr is not a terminal (a log, a pipe, CI) there is no bar, whose carriage
    returns would flood the log: a phase shorter than :attr:`LOG_INTERVAL_S` writes
    nothing; a longer one writes a line per :attr:`LOG_INTERVAL_S` seconds and one when
    it ends (or is left unfinished).
    """

    #: Seconds between the progress lines written to a stderr that is not a terminal.
    LOG_INTERVAL_S = 60.0

    def __init__(self, **kw: Any) -> None:
        self.kw = kw
        self.bar: Any = None
        self.plain: _PlainProgress | None = None

    def __call__(self, done: int, total: int) -> None:
        if self.bar is None and self.plain is None:
            if not _stderr_is_terminal():
                self.plain = _PlainProgress(
                    self.kw.get("desc", "progress"), self.kw.get("unit", "it"), self.LOG_INTERVAL_S
                )
            else:
                from tqdm import tqdm

                self.bar = tqdm(
                    total=total, dynamic_ncols=True, smoothing=0.1, leave=False, **self.kw
                )
        if self.plain is not None:
            self.plain(done, total)
            return
        self.bar.update(done - self.bar.n)

    def close(self) -> None:
        if self.plain is not None:
            self.plain.close()
            self.plain = None
        if self.bar is not None:
            self.bar.close()
            self.bar = None


def _stderr_is_terminal() -> bool:
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):  # replaced or closed stream
        return False


class _PlainProgress:
    """Progress as whole lines, for a stderr that is not a terminal."""

    def __init__(self, desc: str, unit: str, interval_s: float) -> None:
        self.desc, self.unit, self.interval_s = desc, unit, interval_s
        self.t0 = self.last = time.monotonic()
        self.done = self.total = 0
        self.ended = False
        self.printed = False  # a phase that printed nothing ends silently too

    def __call__(self, done: int, total: int) -> None:
        self.done, self.total = done, total
        now = time.monotonic()
        if done >= total:
            if self.printed:
                self._line(f"done, {done} {self.unit} in {now - self.t0:.0f} s")
            self.ended = True
        elif now - self.last >= self.interval_s:
            self._line(f"{done}/{total} {self.unit}")
            self.last = now

    def close(self) -> None:
        if not self.ended and self.printed:
            self._line(f"left at {self.done}/{self.total} {self.unit}")
        self.ended = True

    def _line(self, text: str) -> None:
        if not self.ended:
            print(f"{self.desc}: {text}", file=sys.stderr, flush=True)
            self.printed = True


class PhaseBars:
    """``progress(phase, done, total)`` as one bar per phase."""

    def __init__(self, desc: str) -> None:
        self.desc = desc
        self.phase = ""
        self.bar: LazyBar | None = None

    def __call__(self, phase: str, done: int, total: int) -> None:
        if phase != self.phase:
            self.close()
            self.phase = phase
            unit = "step" if phase == "simulate" else "part"
            self.bar = LazyBar(unit=unit, desc=f"{self.desc}: {phase}")
        if phase == "simulate" or total > 1:
            self.bar(done, total)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def prepare_loop(interrupt: Interrupt) -> None:
    """Compile (first use on this machine) or load the compiled loop, as its own step."""
    from heli_mj.loop import prepare as loop_prepare

    if loop_prepare.is_prepared():
        return
    cold = not loop_prepare.cache_is_warm()
    if cold:
        print(
            "heli-mj: compiling the closed loop for this machine (first run only, 30-60 s "
            "on 2 cores; later runs load it from the cache in about a second)",
            file=sys.stderr,
        )
    bar = LazyBar(unit="part", desc="compiling" if cold else "loading")
    try:
        loop_prepare.prepare(lambda what, done, total: bar(done, total))
    finally:
        bar.close()


# -- synth ------------------------------------------------------------------------------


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


def _fmt(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


# -- run settings from the command line ------------------------------------------------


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


def _parse_sets(items: list[str]) -> tuple[dict[str, float], dict[str, float]]:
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


def _config_from_args(args: argparse.Namespace, plant: str | None = None):
    from heli_mj.settings import RunConfig, takes_mismatch

    plant = plant or getattr(args, "plant", "mujoco")
    params, mismatch = _parse_sets(args.set)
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


def load_config_file(path: Path):
    """A RunConfig from JSON: a study's ``replay/<run_id>.json`` (a bare RunConfig) or a
    run's ``config.json``, whose ``replay`` block points at the ``scenario.toml`` and
    ``gains.json`` written beside it (paths are taken relative to the file); the run comes
    back resolved (:class:`heli_mj.resolved.ResolvedRun`, its scenario parsed)."""
    from heli_mj.settings import ConfigError, RunConfig
    from heli_mj_controllers.tomlfile import read_json

    path = Path(path)

    class _Err(ConfigError):
        pass

    data = read_json(path, "config", _Err)
    recorded: Any = None  # the controller as the run recorded it (its file's sha256)
    if isinstance(data, dict) and isinstance(data.get("replay"), dict):
        recorded = data.get("controller")
        data = dict(data["replay"])
        for key in ("case", "gains", "rig"):
            if isinstance(data.get(key), str) and data[key].endswith((".toml", ".json")):
                data[key] = str(path.parent / data[key])
        spec = data.get("controller")
        if isinstance(spec, str) and spec.lower().endswith(".fmu"):
            if not Path(spec).is_absolute():
                data["controller"] = str(path.parent / spec)
            _check_controller_file(path, Path(data["controller"]), recorded)
        elif isinstance(spec, str) and spec.rpartition(":")[0].endswith(".py"):
            target, _, factory = spec.rpartition(":")
            if not Path(target).is_absolute():
                data["controller"] = f"{path.parent / target}:{factory}"
            _check_controller_file(path, Path(data["controller"].rpartition(":")[0]), recorded)
    if not isinstance(data, dict):
        raise ConfigError(f"--config: {path} does not hold a run configuration")
    cfg = RunConfig.from_dict(data, f"--config {path}")
    from heli_mj.resolved import resolve_run

    try:  # the scenario it names, scaled and shifted as it says, exists: the run's one parse
        return resolve_run(cfg, with_gains=False)
    except ConfigError as exc:
        raise ConfigError(f"--config {path}: {exc}") from None


def _check_controller_file(config: Path, file: Path, recorded: Any) -> None:
    """Refuse to replay a controller file that is not the one the run recorded."""
    import hashlib

    sha = recorded.get("sha256") if isinstance(recorded, dict) else None
    if not isinstance(sha, str) or not file.is_file():
        return  # nothing recorded to compare with; a missing file is the loader's line
    try:
        now = hashlib.sha256(file.read_bytes()).hexdigest()
    except OSError:
        return
    if now != sha:
        from heli_mj.settings import ConfigError

        raise ConfigError(
            f"--config {config}: the controller file {file} is not the one "
            f"that ran (sha256 {now[:12]}..., recorded {sha[:12]}...); restore "
            "it, or run the edited controller anew with --controller"
        )


def _default_out(cfg, suffix: str = "") -> Path:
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


# -- run --------------------------------------------------------------------------------


def _live_view(port: int, command: str) -> Any:
    """A started :class:`~heli_mj.records.live.LiveView` on ``port``, announced."""
    from heli_mj.records.live import LiveView, LiveViewError

    if not 0 <= port <= 65535:
        raise UsageError(f"heli-mj {command}: --live {port}: a port is 0-65535")
    try:
        live = LiveView(port=port)
    except LiveViewError as exc:
        raise UsageError(f"heli-mj {command}: {exc}") from None
    print(
        f"live view: open {live.url} in Foxglove (Open connection, Foxglove WebSocket)", flush=True
    )
    return live


def cmd_run(args: argparse.Namespace, interrupt: Interrupt) -> int:
    if args.list_settings:
        return _list_settings(args.rig)
    from heli_mj.jobs.run import record_run

    run = load_config_file(args.config) if args.config else _config_from_args(args)
    cfg = getattr(run, "config", run)  # a --config run comes resolved
    out = args.out or _default_out(cfg)
    if interrupt():
        print(
            f"heli-mj run: interrupted by {interrupt.signal_name} before the run started; "
            "nothing written",
            file=sys.stderr,
        )
        return interrupt.exit_code
    live = _live_view(args.live, "run") if args.live is not None else None
    bars = PhaseBars(f"{cfg.plant} {cfg.case}")
    try:
        result = record_run(
            run,
            out,
            video=not args.no_video,
            mcap=not args.no_mcap,
            overlay=not args.no_overlay_run,
            plots=not args.no_plots,
            progress=bars,
            stop_requested=interrupt,
            prepare=lambda: prepare_loop(interrupt),
            worker_init=ignore_signals_in_worker,
            realtime=args.realtime,
            live=live,
        )
    finally:
        bars.close()
        if live is not None:
            live.close()
    print(run_summary(result, interrupt.signal_name))
    if result.interrupted:
        return interrupt.exit_code
    if interrupt():  # the run was complete when the signal came: its files say so
        print(
            f"heli-mj run: {interrupt.signal_name} arrived after the run was complete; "
            "its files are whole",
            file=sys.stderr,
        )
        return interrupt.exit_code
    return EXIT_FAILURE if result.failed else 0


def _list_settings(rig: str = "paper") -> int:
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


def run_summary(result: Any, signal_name: str = "") -> str:
    exp = result.experiment
    if exp is None:
        return (
            f"heli-mj run: interrupted by {signal_name or 'a signal'} during "
            f"{result.interrupted_in}; nothing was simulated"
        )
    from heli_mj.records.metrics import success

    m = exp.metrics
    cfg = exp.config
    who = cfg.controller or f"{cfg.design} design, {cfg.gains} gains"
    rig = "" if cfg.rig == "paper" else f" ({cfg.rig} rig)"
    lines = [
        f"heli-mj run: {cfg.case}, {who}, {cfg.plant} plant{rig}, "
        f"{exp.trajectory.n * cfg.dt_control:.2f} s simulated in {m['wall_s']:.2f} s"
    ]
    if result.interrupted:
        lines.append(
            f"  INTERRUPTED by {signal_name or 'a signal'} during "
            f"{result.interrupted_in}: the files hold the run up to t = "
            f"{exp.trajectory.n * cfg.dt_control:.3f} s"
            + ("" if result.interrupted_in == "simulate" else "; the later outputs were not made")
        )
    if m["diverged"]:
        lines.append(f"  DIVERGED: {m['diverged_reason']}")

    def f(key: str, unit: str = "") -> str:
        v = m.get(key)
        return "n/a" if v is None else (f"{v:.3g}{unit}" if isinstance(v, float) else str(v))

    tracking = m.get("tracking")
    if tracking:  # a tracking run: the error against the reference, not the angle itself

        def g(key: str) -> str:
            v = tracking.get(key)
            return "n/a" if v is None else f"{v:.3g} deg"

        settle = ", ".join(
            f"{st['axis']} step at {st['t_s']:g} s settles in "
            + ("never" if st["settling_s"] is None else f"{st['settling_s']:.2f} s")
            for st in tracking.get("steps", [])
        )
        lines.append(
            f"  tracking RMS error: elevation {g('rms_err_elevation_deg')}, pitch "
            f"{g('rms_err_pitch_deg')}, travel {g('rms_err_travel_deg')}"
            + (f"; {settle}" if settle else "")
        )
    lines += [
        f"  RMS last 10 s: elevation {f('rms_elev_last10_deg', ' deg')}, pitch "
        f"{f('rms_pitch_last10_deg', ' deg')}  ->  "
        + (
            "(regulation criterion; this run tracks a reference)"
            if tracking
            else f"{'stabilised' if success(m) else 'NOT stabilised'}"
        ),
        f"  settling (|angles| < 1 deg): {f('settling_time_s', ' s')}; saturated "
        f"{100 * (m['sat_fraction'] or 0):.1f} % of periods; stop contact {m['stop_hit']} "
        f"({f('stop_time_s', ' s')}); fault-estimate RMS {f('fe_rms_V', ' V')}",
        f"  files in {result.out}:",
    ]
    if m.get("mean_input_last5_V") is not None:
        lines.insert(
            -1,
            f"  trim: mean applied input over the last 5 s "
            f"{m['mean_input_last5_V'][0]:.3f} / {m['mean_input_last5_V'][1]:.3f} V "
            f"(front / back); closed form {m['trim_V']:.3f} V per motor at level",
        )
    for name, path in result.files.items():
        lines.append(f"    {name:<16} {path.name}")
    return "\n".join(lines)


# -- compare, paper, study, bench ------------------------------------------------------


def cmd_compare(args: argparse.Namespace, interrupt: Interrupt) -> int:
    from heli_mj.jobs.compare import compare_plants

    cfg = _config_from_args(args, plant="mujoco")
    out = args.out or _default_out(cfg, "compare")
    text = compare_plants(
        cfg, out, stop_requested=interrupt, prepare=lambda: prepare_loop(interrupt)
    )
    if text is None:
        print(
            f"heli-mj compare: interrupted by {interrupt.signal_name or 'a signal'} before "
            "both runs were complete; nothing written",
            file=sys.stderr,
        )
        return interrupt.exit_code
    print(text)
    return interrupt.exit_code if interrupt() else 0


def cmd_paper(args: argparse.Namespace, interrupt: Interrupt) -> int:
    from heli_mj.jobs.paper import write_report

    prepare_loop(interrupt)
    t0 = time.perf_counter()
    bar = LazyBar(unit="run", desc="paper runs")
    try:
        path = write_report(
            args.out,
            duration=args.duration,
            seed=args.seed,
            n_seeds=args.seeds,
            progress=bar,
            stop_requested=interrupt,
        )
    finally:
        bar.close()
    if path is None:
        print(
            f"interrupted: no report written (it needs every run; the gains are in "
            f"{Path(args.out) / 'gains'})"
        )
        return interrupt.exit_code
    print(f"report written to {path} ({time.perf_counter() - t0:.1f} s)")
    return interrupt.exit_code if interrupt() else 0


def cmd_lab(args: argparse.Namespace, interrupt: Interrupt) -> int:
    from heli_mj.jobs.lab import lab_report

    prepare_loop(interrupt)
    bar = LazyBar(unit="run", desc="lab task")
    try:
        paths = lab_report(
            args.out, duration=args.duration, seed=args.seed, progress=bar, stop_requested=interrupt
        )
    finally:
        bar.close()
    if not paths:
        print(
            f"heli-mj lab: interrupted by {interrupt.signal_name or 'a signal'}: no report "
            "written (it needs every run; an earlier report stays as it was)",
            file=sys.stderr,
        )
        return interrupt.exit_code
    print(
        f"lab report: {paths['report']}"
        + (f", figure {paths['figure']}" if "figure" in paths else "")
    )
    return interrupt.exit_code if interrupt() else 0


def cmd_study(args: argparse.Namespace, interrupt: Interrupt) -> int:
    """``heli-mj study FILE.toml [--out DIR] [--jobs N] [--scheduler S] [--log-runs]``, or
    ``heli-mj study --report DIR``. An interrupted study exits 128 + the signal number
    after storing what finished; a study none of whose runs succeeded exits 1."""
    from heli_mj.jobs.study import StudyError, load_study, run_study
    from heli_mj.jobs.study import report as study_report

    if args.report is not None:
        if args.file is not None:
            raise StudyError("give a study FILE.toml or --report DIR, not both")
        paths = study_report.rebuild_report(args.report)
        print(f"report rebuilt from the stored results: {paths['summary']}")
        return 0
    if args.file is None:
        raise StudyError("a study FILE.toml is required (or --report DIR to rebuild a report)")
    study = load_study(args.file)
    out = args.out or Path("runs") / f"study-{study.name}"
    if args.jobs == 0:
        raise StudyError("--jobs must be >= 1")
    prepare_loop(interrupt)
    live = _live_view(args.live, "study") if getattr(args, "live", None) is not None else None
    bar = LazyBar(unit="run", desc=study.name)

    def progress(done: int, total: int) -> None:
        bar(done, total)
        if live is not None:
            live.study_status(done, total, study=study.name)

    try:
        result = run_study(
            study,
            out,
            jobs=args.jobs,
            scheduler=args.scheduler,
            progress=progress,
            log_runs=args.log_runs,
            stop_requested=interrupt,
            worker_init=study_worker_signals,
            run_time_limit_s=args.run_time_limit,
        )
    finally:
        bar.close()
        if live is not None:
            live.close()
    if result.interrupted:
        print(
            f"heli-mj study: interrupted by {interrupt.signal_name or 'SIGINT'}: "
            f"{result.stored} of {result.total} runs stored in {out}; rerun the same "
            "command to resume",
            file=sys.stderr,
        )
        return interrupt.exit_code
    paths = study_report.write_report(out)
    s = result.status
    print(
        f"heli-mj study {study.name}: {result.total} runs ({result.ran} run now, "
        f"{result.resumed} already stored) in {result.wall_s:.1f} s "
        f"({result.runs_per_s:.1f} runs/s, {result.executor}); ok {s['ok']}, diverged "
        f"{s['diverged']}, error {s['error']}"
        + (
            f", unknown status {s['unknown']} (rows not written by heli-mj)"
            if s.get("unknown")
            else ""
        )
    )
    for line in paths.get("rates", []):
        print(f"  {line}")
    print(f"  summary: {paths['summary']}")
    if result.machine_failures:
        print(
            f"heli-mj study: {result.machine_failures} runs failed for lack of disk and "
            f"were not stored (first: {result.machine_error}); free space and rerun the "
            "same command to make them",
            file=sys.stderr,
        )
        return EXIT_FAILURE
    if s.get("ok", 0) == 0:
        print(
            f"heli-mj study: no run of {study.name} succeeded (diverged {s['diverged']}, "
            f"error {s['error']}); see {paths['summary']}",
            file=sys.stderr,
        )
        return _late_signal("study", interrupt) or EXIT_FAILURE
    return _late_signal("study", interrupt) or 0


def _late_signal(what: str, interrupt: Interrupt) -> int | None:
    """128 + the signal, with a note, if one arrived after the runs were complete (while
    the report was written, which then finished: its files are whole); else None."""
    if not interrupt():
        return None
    print(
        f"heli-mj {what}: {interrupt.signal_name} arrived after the runs were complete; "
        "the report was finished and its files are whole",
        file=sys.stderr,
    )
    return interrupt.exit_code


# -- falsify, boundary, sensitivity ---------------------------------------------------------


def _search_setup(args: argparse.Namespace, interrupt: Interrupt, what: str):
    from heli_mj.jobs.study import load_study

    study = load_study(args.file)
    if getattr(args, "requirement", None) is not None:
        study.requirement(args.requirement)  # a bad name fails before anything starts
    from heli_mj.jobs.falsify.space import SearchSpace

    # the box and the designs are checked before the loop loads (its compile announces
    # itself: a bad name must be the only line)
    names = [n for n in (getattr(args, "x", None), getattr(args, "y", None)) if n] or None
    SearchSpace.from_study(study, names).arms(args.design)
    out = args.out or Path("runs") / f"{what}-{study.name}"
    prepare_loop(interrupt)
    return (
        study,
        out,
        {
            "jobs": args.jobs,
            "scheduler": args.scheduler,
            "designs": args.design,
            "stop_requested": interrupt,
            "worker_init": study_worker_signals,
        },
    )


def _interrupted(what: str, result: Any, interrupt: Interrupt) -> int:
    print(
        f"heli-mj {what}: interrupted by {interrupt.signal_name or 'SIGINT'}: "
        f"{result.ran + result.reused} runs stored in {result.out}; rerun the same command "
        "to resume",
        file=sys.stderr,
    )
    return interrupt.exit_code


def _runs_line(result: Any) -> str:
    return (
        f"  runs: {result.runs} ({result.ran} run now, {result.reused} already stored) in "
        f"{result.wall_s:.1f} s ({result.executor})"
    )


def cmd_falsify(args: argparse.Namespace, interrupt: Interrupt) -> int:
    """``heli-mj falsify FILE.toml --requirement NAME [--budget N] ...``: exit 1 if a
    counterexample was found (the requirement is violated), 0 if none was."""
    from heli_mj.jobs.falsify import falsify

    study, out, kw = _search_setup(args, interrupt, "falsify")
    bar = LazyBar(unit="run", desc=f"falsify {args.requirement}")
    try:
        result = falsify(
            study,
            out,
            args.requirement,
            budget=args.budget,
            seed=args.seed,
            popsize=args.popsize,
            stop_at_first=not args.whole_budget,
            progress=bar,
            **kw,
        )
    finally:
        bar.close()
    if result.interrupted:
        return _interrupted("falsify", result, interrupt)
    req = result.requirement
    print(
        f"heli-mj falsify {result.study}: requirement {req['name']} ({req['text']}), CMA-ES, "
        f"at most {result.budget} runs per design"
    )
    for a in result.arms:
        least = a.least
        line = f"  {a.arm.label}: {a.verdict()}"
        if a.first_counterexample:
            line += f" (first at run {a.first_counterexample})"
        if least is not None:
            values = ", ".join(f"{k} = {v:.5g}" for k, v in least.values.items())
            line += f"; least robust: rho = {least.rho:.4g} at {values}"
        print(line)
        for p in a.counterexamples[:1] or ([least] if least is not None else []):
            path = result.replays.get(p.run_id)
            if path is not None:
                from heli_mj.jobs.study.report import replay_command

                print(f"    replay: {replay_command(p.run_id, path)}")
    print(_runs_line(result))
    print(f"  report: {result.report}")
    return _late_signal("falsify", interrupt) or (EXIT_FAILURE if result.falsified else 0)


def cmd_boundary(args: argparse.Namespace, interrupt: Interrupt) -> int:
    """``heli-mj boundary FILE.toml --x VAR [--y VAR] [--grid DIR] ...``."""
    from heli_mj.jobs.falsify.boundary import margin_rows, trace_boundary

    study, out, kw = _search_setup(args, interrupt, "boundary")
    bar = LazyBar(unit="run", desc="boundary")
    try:
        result = trace_boundary(
            study,
            out,
            args.x,
            args.y,
            budget=args.budget,
            rays=args.rays,
            requirement=args.requirement,
            grid=args.grid,
            progress=bar,
            **kw,
        )
    finally:
        bar.close()
    if result.interrupted:
        return _interrupted("boundary", result, interrupt)
    print(
        f"heli-mj boundary {result.study}: {' x '.join(result.variables)}, pass = "
        f"{result.criterion}; bisection along rays from nominal"
    )
    rows = margin_rows(result)
    for a in result.arms:
        nr = a.nearest
        if a.search.nominal_passes is False:
            where = "fails at nominal (no margin)"
        elif nr is None:
            where = "no failure found in the box"
        else:
            where = "nearest failure at " + ", ".join(
                f"{k} = {v:.4g}" for k, v in nr["values"].items()
            )
        print(f"  {a.arm.label} ({a.spent} run{'s' if a.spent != 1 else ''}): {where}")
        for r in rows:
            if r[0] == a.arm.label and a.search.nominal_passes and r[6] != "-":
                print(f"    {r[1].strip('`')} {r[3]}: margin {r[6]} ({r[7]} of nominal)")
        if a.agreement:
            g = a.agreement
            print(
                f"    against the grid: {g['agree']} of {g['points']} grid points agree; "
                f"{g['disagree']} differ, {g['disagree_at_boundary']} of them next to the "
                "boundary"
            )
    print(
        f"  runs: {result.runs} for the boundary ({result.ran} run now, {result.reused} "
        f"already stored) in {result.wall_s:.1f} s; the study's grid: {result.grid_runs} "
        f"runs ({result.grid_per_arm} per design)"
    )
    print(f"  report: {result.report}; picture: {result.figure}")
    return _late_signal("boundary", interrupt) or 0


def cmd_sensitivity(args: argparse.Namespace, interrupt: Interrupt) -> int:
    """``heli-mj sensitivity FILE.toml --requirement NAME [--samples N] [--method M]``."""
    from heli_mj.jobs.falsify.sensitivity import (
        check_samples,
        ranking_rows,
        samples_warning,
        sensitivity,
    )

    check_samples(args.method, args.samples)  # before the study and the loop are loaded
    if (warning := samples_warning(args.method, args.samples)) is not None:
        print(f"heli-mj sensitivity: warning: {warning}", file=sys.stderr)
    study, out, kw = _search_setup(args, interrupt, "sensitivity")
    bar = LazyBar(unit="run", desc=f"sensitivity {args.requirement}")
    try:
        result = sensitivity(
            study,
            out,
            args.requirement,
            samples=args.samples,
            method=args.method,
            seed=args.seed,
            progress=bar,
            **kw,
        )
    finally:
        bar.close()
    if result.interrupted:
        return _interrupted("sensitivity", result, interrupt)
    index = "ST" if result.method == "sobol" else "mu*"
    print(
        f"heli-mj sensitivity {result.study}: requirement {result.requirement['name']}, "
        f"{result.method}, {result.samples} samples"
    )
    for a in result.arms:
        mine = [r for r in ranking_rows(result) if r[0] == a.arm.label]
        if a.indices is None:
            print(f"  {a.arm.label}: {a.note}")
            continue
        print(
            f"  {a.arm.label}: "
            + "; ".join(f"{r[1]}. {r[2].strip('`')} ({index} {r[3]})" for r in mine)
        )
    print(_runs_line(result))
    print(f"  report: {result.report}")
    return _late_signal("sensitivity", interrupt) or 0


def cmd_bench(args: argparse.Namespace, interrupt: Interrupt) -> int:
    from heli_mj.jobs.bench import run_bench

    prepare_loop(interrupt)
    report = run_bench(
        quick=bool(args.quick),
        progress=lambda text: print(text, flush=True),
        stop_requested=interrupt,
    )
    print(report)
    return interrupt.exit_code if interrupt() else 0


def cmd_inspect(args: argparse.Namespace, interrupt: Interrupt) -> int:
    """Topics, counts, time span and attachments of an MCAP log; a log whose writer was
    killed (``run.mcap.partial``) is read up to its last complete chunk, and says so."""
    from heli_mj.records.mcap_log import read_summary

    path = Path(args.path)
    if path.is_dir():
        found = [p for p in (path / "run.mcap", path / "run.mcap.partial") if p.is_file()]
        if not found:
            raise UsageError(f"heli-mj inspect: {path}: no run.mcap or run.mcap.partial here")
        path = found[0]
    elif not path.is_file():
        raise UsageError(f"heli-mj inspect: {path}: " + _not_a_file(path))
    try:
        info = read_summary(path)
    except ValueError as exc:
        raise UsageError(f"heli-mj inspect: {exc}") from None
    from heli_mj.records.mcap_log import check_crcs

    damage = [] if info["recovered"] else check_crcs(path)
    span = (info["end_ns"] - info["start_ns"]) / 1e9 if info["message_count"] else 0.0
    print(
        f"{path}: {info['message_count']} messages over {span:.3f} s "
        f"(t = {info['start_ns'] / 1e9:.3f} .. {info['end_ns'] / 1e9:.3f} s)"
    )
    if info["recovered"]:
        print(
            f"  recovered: the {info['note']} -- its writer was killed or cut off before "
            "it closed the file; what is listed is whole"
        )
    for topic, (schema, encoding, count) in info["topics"].items():
        print(f"  {topic:<28} {count:>9} messages  {schema} ({encoding})")
    if info["attachments"]:
        print(f"  attachments: {', '.join(info['attachments'])}")
    if info["metadata"]:
        print(f"  metadata: {', '.join(info['metadata'])}")
    if damage:
        print(
            f"heli-mj inspect: {path}: DAMAGED: {'; '.join(damage[:3])}"
            + (f" and {len(damage) - 3} more" if len(damage) > 3 else ""),
            file=sys.stderr,
        )
        return EXIT_USAGE
    return 0


def _not_a_file(path: Path) -> str:
    """What ``path`` is when it is not a regular file (a FIFO is not "no such file")."""
    import stat

    try:
        mode = path.stat().st_mode
    except FileNotFoundError:
        return "no such file"
    except OSError as exc:
        return f"cannot be read ({exc.strerror or exc})"
    for test, what in (
        (stat.S_ISFIFO, "a FIFO (named pipe)"),
        (stat.S_ISSOCK, "a socket"),
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
    ):
        if test(mode):
            return f"is {what}, not an MCAP file"
    return "is not a regular file"


COMMANDS: dict[str, Callable[[argparse.Namespace, Interrupt], int]] = {
    "synth": cmd_synth,
    "run": cmd_run,
    "compare": cmd_compare,
    "paper": cmd_paper,
    "lab": cmd_lab,
    "study": cmd_study,
    "falsify": cmd_falsify,
    "boundary": cmd_boundary,
    "sensitivity": cmd_sensitivity,
    "bench": cmd_bench,
    "inspect": cmd_inspect,
    "identify": lambda args, interrupt: _identify(args, interrupt),
}


def _identify(args: argparse.Namespace, interrupt: Interrupt) -> int:
    from heli_mj.cli.identify import cmd_identify

    return cmd_identify(
        args,
        interrupt,
        parse_sets=_parse_sets,
        bar_class=LazyBar,
        prepare=lambda: prepare_loop(interrupt),
    )
