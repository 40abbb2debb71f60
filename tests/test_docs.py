"""The documentation against the code it describes: its Python runs, its paths and
modules exist, and the study key tables list what the study validator accepts.

* **Snippets.** Every fenced ``python`` block of README.md and docs/*.md is executed,
  one namespace per file in file order, in a temporary folder that holds a link to the
  repository's ``examples/`` (so ``runs/...`` outputs land there). A block that cannot
  run says so on the line before it, ``<!-- not run: <reason> -->``; the test counts
  them and requires a reason. Snippets that need an optional extra (gymnasium,
  dm_control) are skipped when it is not installed.
* **Paths and modules.** Every backticked repository path (``heli_mj/...``,
  ``controllers/...``, ``examples/...``, ``tests/...``, ``assets/...``, ``docs/...``,
  ``tools/...``, ``runs/README.md``) exists, and every backticked module name
  (``heli_mj.x.y``, ``heli_mj_controllers.x``, optionally ending in an attribute)
  imports and has that attribute.
* **Study keys.** The tables of docs/studies.md list every key of the pydantic schema
  in ``heli_mj/jobs/study/schema.py`` (top level, ``[base]``, ``[report]``) and every
  variable name the validator accepts under ``[vary]``.
"""

from __future__ import annotations

import importlib
import os
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
DOCS = [
    ROOT / "README.md",
    ROOT / "assets" / "README.md",
    *sorted((ROOT / "docs").glob("*.md")),
    *sorted((ROOT / "examples").glob("**/README.md")),
]
FENCE = re.compile(r"^```(\w*)[^\n]*\n(.*?)^```", re.S | re.M)
NOT_RUN = re.compile(r"<!--\s*not run:\s*(.+?)\s*-->\s*$")
OPTIONAL = ("gymnasium", "dm_control")


def _snippets(doc: Path) -> list[tuple[int, str, str | None]]:
    """(line, code, reason it is not run or None) of each python block."""
    text = doc.read_text(encoding="utf-8")
    out = []
    for m in FENCE.finditer(text):
        if m.group(1) != "python":
            continue
        before = text[: m.start()].rstrip("\n").rsplit("\n", 1)[-1]
        reason = NOT_RUN.search(before)
        out.append(
            (text[: m.start()].count("\n") + 1, m.group(2), reason.group(1) if reason else None)
        )
    return out


def test_few_snippets_are_marked_not_run_and_each_says_why():
    marked = [(d.name, line, why) for d in DOCS for line, _, why in _snippets(d) if why]
    total = sum(len(_snippets(d)) for d in DOCS)
    assert total >= 8
    assert len(marked) <= 4, marked
    assert all(len(why) > 15 for _, _, why in marked), marked


@pytest.mark.parametrize("doc", [d for d in DOCS if _snippets(d)], ids=lambda d: d.name)
def test_python_snippets_run(doc, tmp_path, monkeypatch):
    runnable = [(line, code) for line, code, why in _snippets(doc) if why is None]
    for _line, code in runnable:
        for name in OPTIONAL:
            if re.search(rf"^\s*(import|from) [\w., ]*\b{name}\b", code, re.M):
                pytest.importorskip(name)
    (tmp_path / "examples").symlink_to(ROOT / "examples")
    monkeypatch.chdir(tmp_path)
    namespace: dict = {"__name__": f"docs_{doc.stem}"}
    for line, code in runnable:
        try:
            exec(compile(code, f"{doc.name}:{line}", "exec"), namespace)  # noqa: S102
        except Exception as exc:  # the snippet's own error, named by file and line
            pytest.fail(f"{doc.relative_to(ROOT)}:{line}: {type(exc).__name__}: {exc}")


# -- paths and modules ---------------------------------------------------------------

ROOTS = (
    "heli_mj/",
    "controllers/",
    "examples/",
    "tests/",
    "assets/",
    "docs/",
    "tools/",
    "runs/README.md",
)
TICKED = re.compile(r"`([^`\n]+)`")
MODULE = re.compile(r"^(heli_mj(?:_controllers)?(?:\.\w+)*)$")


def _ticked(doc: Path) -> list[tuple[int, str]]:
    """Backticked tokens outside code blocks, with their lines. README's "What changed"
    section names the modules that moved on purpose, so it is left out."""
    text = FENCE.sub(lambda m: "\n" * m.group(0).count("\n"), doc.read_text(encoding="utf-8"))
    history = re.search(r"^## What changed.*?(?=^## )", text, re.S | re.M)
    if history:
        text = text[: history.start()] + "\n" * history.group(0).count("\n") + text[history.end() :]
    return [(text[: m.start()].count("\n") + 1, m.group(1).strip()) for m in TICKED.finditer(text)]


def _path_of(token: str) -> str | None:
    """The repository path a backticked token names, or None if it names none."""
    token = token.split()[0].rstrip(".,;")
    if not token.startswith(ROOTS) or any(c in token for c in "<>*{}[]$"):
        return None
    return token.split(":", 1)[0].split("::", 1)[0]


def test_every_path_named_in_the_docs_exists():
    missing = []
    for doc in DOCS:
        for line, token in _ticked(doc):
            path = _path_of(token)
            if path is not None and not (ROOT / path).exists():
                missing.append(f"{doc.relative_to(ROOT)}:{line}: {path}")
    assert not missing, "\n".join(missing)


def _resolves(name: str) -> bool:
    """``name`` is a module, or a module followed by attributes."""
    parts = name.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        try:
            for attr in parts[i:]:
                obj = getattr(obj, attr)
        except AttributeError:
            return False
        return True
    return False


def test_every_module_named_in_the_docs_imports():
    os.environ.setdefault("MUJOCO_GL", "egl")
    bad = []
    for doc in DOCS:
        for line, token in _ticked(doc):
            name = token.split("(")[0].rstrip(".,;")
            if MODULE.match(name) and "__mutmut_" not in name and not _resolves(name):
                bad.append(f"{doc.relative_to(ROOT)}:{line}: {name}")
    assert not bad, "\n".join(bad)


# -- study keys -----------------------------------------------------------------------


def _section(text: str, heading: str) -> str:
    start = text.index(heading)
    nxt = re.search(r"^#{1,3} ", text[start + len(heading) :], re.M)
    return text[start : start + len(heading) + (nxt.start() if nxt else len(text))]


def _first_column(section: str) -> set[str]:
    keys = set()
    for row in re.findall(r"^\| (.+?) \|", section, re.M):
        keys |= set(re.findall(r"`([^`]+)`", row))
    return keys


def test_the_study_key_tables_list_every_key_the_validator_accepts():
    from heli_mj.jobs.study import schema, variables

    text = (ROOT / "docs" / "studies.md").read_text(encoding="utf-8")
    top = _first_column(_section(text, "### Top-level keys"))
    assert set(schema.StudyFile.model_fields) <= top, set(schema.StudyFile.model_fields) - top
    assert top <= set(schema.StudyFile.model_fields), top - set(schema.StudyFile.model_fields)

    base = set(re.findall(r"`(\w+)`", _section(text, "### `[base]`")))
    assert set(schema.BaseSpec.model_fields) <= base, set(schema.BaseSpec.model_fields) - base

    report = _first_column(_section(text, "### `[report]`"))
    assert set(schema.ReportSpec.model_fields) <= report, (
        set(schema.ReportSpec.model_fields) - report
    )

    vary = _section(text, "### `[vary]`")
    rows = {m.group(1): m.group(2) for m in re.finditer(r"^\| (.+?) \| (.+?) \|", vary, re.M)}
    listed: set[str] = set()
    for names, what in rows.items():
        for name in re.findall(r"`([^`]+)`", names):
            group = re.match(r"^(\w+)\.<field>$", name)
            if group:  # the fields are listed in the second column
                listed |= {f"{group.group(1)}.{f}" for f in re.findall(r"`(\w+)`", what)}
            else:
                listed.add(name)
    accepted = set(variables.variable_names("mujoco"))
    assert accepted <= listed, sorted(accepted - listed)
    assert listed <= accepted, sorted(listed - accepted)
