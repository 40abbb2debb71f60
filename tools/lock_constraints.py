"""Write ``constraints.txt``: the tested versions of everything heli-mj's extras pull in.

The README's install commands and ``.ci/run`` install with ``-c constraints.txt``, so a
fresh machine gets the versions the tests passed with. The file is made from the
environment that ran the tests: every requirement of ``pyproject.toml`` (the base
dependencies and every extra, ``heli-mj[...]`` self-references followed), and their
requirements in turn, at the version installed there, ``pip freeze``-like, without
heli-mj itself::

    python tools/lock_constraints.py            # rewrite constraints.txt at the root
    python tools/lock_constraints.py --check    # exit 1 if constraints.txt differs

Regenerate it after adding a dependency (install it first, then run the tool in the
venv that passed the tests). A requirement of an extra that is not installed here
(mutmut, say) is listed as a comment, so nothing is pinned that was not tested.
Packaging tools are pinned only where a requirement names them (setuptools, for the
wheel test), never pip itself.
"""

from __future__ import annotations

import argparse
import importlib.metadata as md
import sys
import tomllib
from pathlib import Path

from packaging.markers import default_environment
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "constraints.txt"
SKIP = {"pip"}

HEADER = """\
# Tested versions of every dependency of heli-mj and its extras (a pip constraints file).
# Made by tools/lock_constraints.py from the environment that passed the tests; do not
# edit by hand. Install with:  pip install -e ".[dev]" -c constraints.txt
"""


def _project() -> tuple[str, list[str], dict[str, list[str]]]:
    data = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    return data["name"], data.get("dependencies", []), data.get("optional-dependencies", {})


def _applies(req: Requirement, extras: set[str]) -> bool:
    if req.marker is None:
        return True
    env = default_environment()
    return any(req.marker.evaluate({**env, "extra": e}) for e in (extras or {""}))


def closure() -> tuple[dict[str, str], list[str]]:
    """The installed version of every requirement reached from the project (name -> version)
    and the requirements that are not installed here (as written)."""
    name, base, optional = _project()
    self_name = canonicalize_name(name)
    todo: list[tuple[Requirement, set[str]]] = []
    seen_extras: set[str] = set()

    def add_project(extras: set[str]) -> None:
        lines = list(base) if not seen_extras else []
        for extra in sorted(extras - seen_extras):
            seen_extras.add(extra)
            lines += optional[extra]
        for line in lines:
            req = Requirement(line)
            if canonicalize_name(req.name) == self_name:
                add_project(set(req.extras))
            else:
                todo.append((req, set(req.extras)))

    add_project(set(optional))
    pinned: dict[str, str] = {}
    missing: list[str] = []
    done: set[tuple[str, frozenset[str]]] = set()
    while todo:
        req, extras = todo.pop()
        key = canonicalize_name(req.name)
        if (key, frozenset(extras)) in done:
            continue
        done.add((key, frozenset(extras)))
        try:
            dist = md.distribution(req.name)
        except md.PackageNotFoundError:
            missing.append(str(req))
            continue
        # without a local label (torch's "+cpu"): "==2.13.0" matches the local build on
        # this machine's wheel store and the public release elsewhere (PEP 440)
        pinned[key] = dist.version.split("+", 1)[0]
        for line in dist.requires or []:
            sub = Requirement(line)
            if _applies(sub, extras):
                sub_marker_free = Requirement(line.split(";")[0])
                todo.append((sub_marker_free, set(sub.extras)))
    return {k: v for k, v in pinned.items() if k not in SKIP | {self_name}}, missing


def render(pinned: dict[str, str], missing: list[str]) -> str:
    lines = [HEADER]
    lines += [f"{name}=={version}" for name, version in sorted(pinned.items())]
    if missing:
        lines.append("")
        lines.append("# required by an extra but not installed when this file was made (untested):")
        lines += [f"# {req}" for req in sorted(set(missing))]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--check",
        action="store_true",
        help="exit 1 if constraints.txt differs from this environment",
    )
    parser.add_argument("--out", type=Path, default=OUT)
    args = parser.parse_args(argv)
    text = render(*closure())
    if args.check:
        current = args.out.read_text(encoding="utf-8") if args.out.exists() else ""
        if current != text:
            print(
                f"{args.out.name}: differs from this environment "
                f"(run python tools/lock_constraints.py)",
                file=sys.stderr,
            )
            return 1
        return 0
    tmp = args.out.with_name(args.out.name + ".tmp")
    tmp.write_text(text, encoding="utf-8")
    tmp.replace(args.out)
    print(f"wrote {args.out.name}: {len(text.splitlines())} lines")
    return 0


if __name__ == "__main__":
    sys.exit(main())
