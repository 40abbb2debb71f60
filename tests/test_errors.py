"""One base for heli-mj's errors (issue 20): every public error type derives from
``heli_mj.errors.HeliMjError`` through exactly one family, and the CLI's exit code
follows the family (``InputError`` 2, ``WorkFailure`` 1)."""

from __future__ import annotations

import ast
import importlib
from pathlib import Path

import pytest

from heli_mj.cli.errors import UsageError, classify
from heli_mj.errors import HeliMjError, InputError, WorkFailure, one_line

ROOT = Path(__file__).resolve().parents[1]
#: stop signals that never leave their job: not errors (heli_mj/errors.py says so)
STOP_SIGNALS = {"heli_mj.identify.fit.FitStopped", "heli_mj.jobs.falsify.engine.Interrupted"}


def _public_exception_classes() -> list[str]:
    """``module.Class`` of every public class of heli_mj that looks like an exception
    (its name or a base's name ends in Error, Failure, Exception or Stopped)."""
    found = []
    for path in sorted((ROOT / "heli_mj").rglob("*.py")):
        module = ".".join(path.relative_to(ROOT).with_suffix("").parts).removesuffix(".__init__")
        for node in ast.parse(path.read_text()).body:
            if not isinstance(node, ast.ClassDef) or node.name.startswith("_"):
                continue
            names = [node.name] + [ast.unparse(b).rpartition(".")[2] for b in node.bases]
            if any(n.endswith(("Error", "Failure", "Exception", "Stopped")) for n in names):
                found.append(f"{module}.{node.name}")
    return found


def test_every_public_error_of_heli_mj_has_the_base_through_one_family():
    names = _public_exception_classes()
    assert len(names) >= 12, names  # the scan finds them (ConfigError, StudyError, ...)
    wrong = []
    for name in names:
        if name in STOP_SIGNALS or name.startswith("heli_mj.errors."):
            continue
        module, _, cls_name = name.rpartition(".")
        cls = getattr(importlib.import_module(module), cls_name)
        assert issubclass(cls, BaseException), name
        if issubclass(cls, InputError) == issubclass(cls, WorkFailure):
            wrong.append(name)
    assert not wrong, f"not in exactly one family of heli_mj.errors: {wrong}"


@pytest.mark.parametrize(
    ("exc", "code", "line"),
    [
        (
            type("Bad", (ValueError, InputError), {})("a  bad\n value"),
            2,
            "heli-mj: error: a bad value",
        ),
        (
            type("Lost", (WorkFailure,), {})("the scheduler\tleft"),
            1,
            "heli-mj: error: the scheduler left",
        ),
        (
            UsageError("heli-mj run: --duration: expected a number"),
            2,
            "heli-mj run: --duration: expected a number",
        ),
        (HeliMjError("no family"), 1, "heli-mj: unexpected error: HeliMjError: no family"),
    ],
)
def test_the_exit_code_follows_the_family(exc, code, line):
    assert classify(exc) == (code, line)


def test_the_families_keep_their_standard_bases():
    from heli_mj.records.video import RenderError
    from heli_mj.settings import ConfigError

    assert issubclass(ConfigError, ValueError) and issubclass(ConfigError, InputError)
    assert issubclass(RenderError, RuntimeError) and issubclass(RenderError, WorkFailure)


def test_one_line():
    assert one_line(ValueError("a\n  b\tc")) == "ValueError: a b c"
    assert one_line(KeyError()) == "KeyError: (no message)"
    assert one_line(ValueError("x y"), with_type=False) == "x y"
    long = one_line(ValueError("z" * 500), limit=240, with_type=False)
    assert len(long) == 240 and long.endswith("z...")
    assert one_line(ValueError("z" * 296)) == "ValueError: " + "z" * 285 + "..."
