"""The rules of the house (docs/architecture.md), checked on the source itself.

- Only the CLI prints, parses arguments or installs signal handlers.
- ``controllers/`` imports neither MuJoCo nor heli_mj (the paper's mathematics only).
- No import circle between modules (imports inside functions count too: a lazy
  import that closes a circle is still a circle, just a later one).
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# folder -> the name it installs under (controllers/ installs as heli_mj_controllers)
PACKAGES = {"heli_mj": "heli_mj", "controllers": "heli_mj_controllers"}


def _modules() -> dict[str, Path]:
    out = {}
    for pkg, installed in PACKAGES.items():
        for path in sorted((ROOT / pkg).rglob("*.py")):
            rel = path.relative_to(ROOT).with_suffix("")
            parts = [installed, *rel.parts[1:]]
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = path
    return out


MODULES = _modules()


def _in_cli(name: str) -> bool:
    return name == "heli_mj.cli" or name.startswith("heli_mj.cli.")


def test_only_the_cli_prints_parses_arguments_or_installs_signal_handlers():
    found = []
    for name, path in MODULES.items():
        if _in_cli(name):
            continue
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            f = getattr(node, "func", None)
            if isinstance(node, ast.Call) and isinstance(f, ast.Name) and f.id == "print":
                found.append(f"{name}:{node.lineno} print()")
            if (
                isinstance(node, ast.Call)
                and isinstance(f, ast.Attribute)
                and f.attr in ("signal", "sigaction")
                and getattr(f.value, "id", "") == "signal"
            ):
                found.append(f"{name}:{node.lineno} signal.signal()")
            if isinstance(node, ast.Import) and any(a.name == "argparse" for a in node.names):
                found.append(f"{name}:{node.lineno} import argparse")
            if isinstance(node, ast.ImportFrom) and node.module == "argparse":
                found.append(f"{name}:{node.lineno} from argparse")
            if (
                isinstance(node, ast.Attribute)
                and node.attr in ("stdout", "stderr")
                and getattr(node.value, "id", "") == "sys"
            ):
                found.append(f"{name}:{node.lineno} sys.{node.attr}")
    assert not found, found


def _imports(name: str, path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = name.split(".")[: -node.level + (1 if path.name == "__init__.py" else 0)]
                if path.name != "__init__.py":
                    base = name.split(".")[: -node.level]
                mod = ".".join([*base, node.module] if node.module else base)
            else:
                mod = node.module or ""
            targets = [mod] + [f"{mod}.{a.name}" for a in node.names]
        else:
            continue
        for t in targets:
            while t and t not in MODULES:
                t = t.rpartition(".")[0]
            if t and t != name:
                out.add(t)
    return out


def test_controllers_import_neither_mujoco_nor_heli_mj():
    bad = []
    for name, path in MODULES.items():
        if not name.startswith("heli_mj_controllers"):
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            mods = (
                [a.name for a in node.names]
                if isinstance(node, ast.Import)
                else [node.module or ""]
                if isinstance(node, ast.ImportFrom)
                else []
            )
            bad += [f"{name}: {m}" for m in mods if m.split(".")[0] in ("mujoco", "heli_mj")]
    assert not bad, bad


def test_no_import_circles():
    graph = {name: _imports(name, path) for name, path in MODULES.items()}
    # A package's __init__ re-exporting its own submodules is not a circle of concepts.
    for name in graph:
        graph[name] = {
            t
            for t in graph[name]
            if not (name.startswith(t + ".") and MODULES[t].name == "__init__.py")
        }
    cycles = []
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(n: str) -> None:
        state[n] = 1
        stack.append(n)
        for m in sorted(graph[n]):
            if state.get(m) == 1:
                cycles.append(stack[stack.index(m) :] + [m])
            elif m not in state:
                visit(m)
        stack.pop()
        state[n] = 2

    for n in sorted(graph):
        if n not in state:
            visit(n)
    assert not cycles, [" -> ".join(c) for c in cycles[:5]]


def _package(module: str) -> str:
    """The room of a module: its subpackage of heli_mj (``heli_mj.jobs``), else the
    module itself (``heli_mj.settings``, a top-level module, is a room of its own)."""
    parts = module.split(".")
    if parts[0] == "heli_mj" and len(parts) > 2:
        return ".".join(parts[:2])
    if parts[0] == "heli_mj" and len(parts) == 2 and MODULES[module].name == "__init__.py":
        return module
    return module if parts[0] == "heli_mj" else parts[0]


#: Package circles still to end (each with what ends it); this list only shrinks. Empty:
#: heli_mj has none.
PENDING_PACKAGE_CIRCLES: set[frozenset[str]] = set()


def test_no_package_circles():
    """No two rooms of heli_mj import each other (lazy imports count), e.g. ``envs`` and
    ``jobs``: one of them is the lower floor."""
    edges: dict[tuple[str, str], str] = {}
    for name, path in MODULES.items():
        if not name.startswith("heli_mj."):
            continue
        for target in _imports(name, path):
            a, b = _package(name), _package(target)
            if a != b and b.startswith("heli_mj"):
                edges.setdefault((a, b), f"{name} -> {target}")
    graph: dict[str, set[str]] = {}
    for a, b in edges:
        if not any(frozenset({a, b}) <= pending for pending in PENDING_PACKAGE_CIRCLES):
            graph.setdefault(a, set()).add(b)
    circles: list[str] = []
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(n: str) -> None:
        state[n] = 1
        stack.append(n)
        for m in sorted(graph.get(n, ())):
            if state.get(m) == 1:
                ring = stack[stack.index(m) :] + [m]
                circles.append(
                    "; ".join(edges[x, y] for x, y in zip(ring[:-1], ring[1:], strict=True))
                )
            elif m not in state:
                visit(m)
        stack.pop()
        state[n] = 2

    for n in sorted(graph):
        if n not in state:
            visit(n)
    assert not circles, circles


def test_a_run_without_plots_imports_neither_cvxpy_nor_matplotlib(tmp_path):
    """Issue 11 item 6 (plumbing): the solver and the plotting library load only where
    used, so the first result does not wait for them."""
    code = (
        "import sys\n"
        "from heli_mj.cli import main\n"
        f"rc = main(['run', '--no-video', '--no-plots', '--duration', '0.2', '--out', "
        f"{str(tmp_path / 'run')!r}])\n"
        "loaded = [m for m in ('cvxpy', 'matplotlib') if m in sys.modules]\n"
        "print(rc, loaded)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.stdout.strip().splitlines()[-1] == "0 []", out.stdout + out.stderr


def test_ruff_finds_nothing():
    """The linter's contract (pyproject's [tool.ruff]) holds on every Python file of the
    project: it runs here, so the README's test command and .ci/run keep it."""
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "ruff",
            "check",
            "--no-cache",
            "heli_mj",
            "controllers",
            "tests",
            "tools",
            "examples",
            "setup.py",
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr


LINTED = ["heli_mj", "controllers", "tests", "tools", "examples", "setup.py"]


def test_ruff_format_changes_nothing():
    """One layout for every file (ruff format, pyproject's [tool.ruff]): checked here, so
    that a change that is not formatted fails the README's test command and .ci/run."""
    proc = subprocess.run(
        [sys.executable, "-m", "ruff", "format", "--check", "--no-cache", *LINTED],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_type_checker_finds_nothing():
    """mypy (pyproject's [tool.mypy], run by tools/typecheck.py under the installed package
    names) finds nothing in heli_mj and heli_mj_controllers."""
    proc = subprocess.run(
        [sys.executable, str(ROOT / "tools" / "typecheck.py")],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stdout[-6000:] + proc.stderr


def test_no_module_imports_a_private_name_of_another():
    """A name one module takes from another is that module's public API: no
    ``from heli_mj... import _name`` (or from heli_mj_controllers) anywhere in the two
    packages."""
    import ast

    found = []
    for folder in ("heli_mj", "controllers"):
        for path in sorted((ROOT / folder).rglob("*.py")):
            for node in ast.walk(ast.parse(path.read_text())):
                if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                    if not node.module.startswith("heli_mj"):
                        continue
                    for alias in node.names:
                        if alias.name.startswith("_") and not alias.name.startswith("__"):
                            rel = path.relative_to(ROOT)
                            found.append(f"{rel}:{node.lineno}: {node.module}.{alias.name}")
    assert not found, "\n".join(found)


def test_a_module_over_600_lines_says_why_in_its_docstring():
    """Giants are split along their seams; a module that stays over 600 lines says why in
    its docstring (a sentence such as "one concept over 600 lines: ...")."""
    import re

    found = []
    for folder in ("heli_mj", "controllers"):
        for path in sorted((ROOT / folder).rglob("*.py")):
            text = path.read_text()
            if text.count("\n") <= 600:
                continue
            doc = ast.get_docstring(ast.parse(text)) or ""
            if not re.search(r"\b(over|about) \d{3,} lines\b", doc):
                found.append(f"{path.relative_to(ROOT)}: {text.count(chr(10))} lines")
    assert not found, "\n".join(found)
