"""``heli-mj run --config FILE``: the RunConfig of an earlier run, with its paths
rewritten to the files written beside it.

A study's ``replay/<run_id>.json`` is a bare RunConfig; a run's ``config.json`` holds a
``replay`` block whose scenario, gains, rig and controller files are named relative to
the file. A controller file is replayed only if it is the one the run recorded (its
sha256).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from heli_mj.resolved import ResolvedRun


def load_config_file(path: Path) -> ResolvedRun:
    """A run from JSON: a study's ``replay/<run_id>.json`` (a bare RunConfig) or a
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
