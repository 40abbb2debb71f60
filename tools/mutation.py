"""Mutation testing of the paper's mathematics and the plants (docs/testing.md).

Runs mutmut (configured in ``pyproject.toml``, ``[tool.mutmut]``) over the functions of
:data:`SCOPE` with numba's JIT off, so that the compiled functions are mutated too, and
prints the score per module and the surviving mutants::

    python tools/mutation.py run       # mutate, test, then report (about 9 min on 2 cores)
    python tools/mutation.py report    # the table and the survivors of the last run
    python tools/mutation.py named     # the hand-written mutants of NAMED (about 1 min)

mutmut runs in a copy of the sources, :data:`TREE`, where ``controllers/`` sits under the
name it installs as (``heli_mj_controllers``): mutmut names a mutant after its file's path
and activates it only in the module of that name, so the mutants of the folder
``controllers/`` would never run in tests that import ``heli_mj_controllers``.
``mutmut show <name>`` (in :data:`TREE`) prints the diff of one mutant. Results are cached
in ``TREE/mutants/``: a second ``run`` redoes only the mutants whose code or tests changed.
"""

from __future__ import annotations

import argparse
import collections
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
#: Where mutmut runs (ignored by git): the sources under the names they import as.
TREE = ROOT / "mutants-tree"

#: Module -> the functions whose mutants are scored ("*": every function of the module).
SCOPE: dict[str, tuple[str, ...]] = {
    "heli_mj_controllers.model": ("*",),
    "heli_mj_controllers.nuio": ("*",),
    "heli_mj_controllers.smc": ("*",),
    "heli_mj_controllers.faults": ("*",),
    "heli_mj_controllers.saturation": ("*",),
    # the LMI assembly and the structural facts; the solve wrappers around them are not
    # scored (each mutant there costs several LMI solves)
    "heli_mj_controllers.lmi": ("sym", "he", "assemble"),
    "heli_mj_controllers.lmi_bounds": (
        "printed_structural_bound",
        "printed_x_block",
        "structural_infeasibility",
        "observer_dc_gain",
        "gamma_lower_bound",
        "paper_ce",
    ),
    "heli_mj_controllers.theorems": (
        "theorem2_lmi",
        "theorem3_lmi",
        "observer_lyapunov_product",
        "theorem4_lmi",
        "theorem4_lmi_size",
        "theorem4_proof_matrix",
    ),
    "heli_mj_controllers.designs": ("ftc_tick",),
    "heli_mj.plants.analytic": ("*",),
    "heli_mj.plants.rig": ("*",),
    "heli_mj.plants.mujoco_rig": ("mujoco_before", "mujoco_after", "mujoco_period"),
}

#: Mutants that mutmut's operators do not make but that a reader of the paper would
#: (issue "What a reader sees is true"): label and edits (file, text, replacement).
#: Eq. (1) lives in two places (docs/testing.md): the plant and the tests' oracle; the
#: first mutant drops ``cos p`` from both at once, which a test comparing one with the
#: other cannot see.
_COS_MODEL = (
    "tests/helpers/oracles.py",
    "K_f * L_a * math.cos(x[1]) * (u[0] + u[1])",
    "K_f * L_a * (u[0] + u[1])",
)
_COS_PLANT = (
    "heli_mj/plants/analytic.py",
    "K_f * L_a * math.cos(p) * (u0 + u1)",
    "K_f * L_a * (u0 + u1)",
)
_XI23 = "xi23 = Q @ B - M2 @ C @ B - A.T @ C.T @ M4.T - C.T @ M5.T"


def _xi23(flipped: str) -> tuple[str, str, str]:
    return ("controllers/theorems.py", _XI23, f"xi23 = {flipped}")


NAMED: tuple[tuple[str, tuple[tuple[str, str, str], ...]], ...] = (
    ("eq. (1) without cos p, in the model and in the plant", (_COS_MODEL, _COS_PLANT)),
    ("eq. (1) without cos p, in the model only", (_COS_MODEL,)),
    ("eq. (1) without cos p, in the plant only", (_COS_PLANT,)),
    ("Theorem 4, Xi23 with +Q B", (_xi23("-Q @ B - M2 @ C @ B - A.T @ C.T @ M4.T - C.T @ M5.T"),)),
    (
        "Theorem 4, Xi23 with +M2 C B",
        (_xi23("Q @ B + M2 @ C @ B - A.T @ C.T @ M4.T - C.T @ M5.T"),),
    ),
    (
        "Theorem 4, Xi23 with +A^T C^T M4^T",
        (_xi23("Q @ B - M2 @ C @ B + A.T @ C.T @ M4.T - C.T @ M5.T"),),
    ),
    (
        "Theorem 4, Xi23 with +C^T M5^T",
        (_xi23("Q @ B - M2 @ C @ B - A.T @ C.T @ M4.T + C.T @ M5.T"),),
    ),
)

STATUSES = ("killed", "survived", "timeout", "no tests", "suspicious", "segfault", "not checked")


def patterns() -> list[str]:
    """mutmut's name patterns for :data:`SCOPE` (``<module>.x_<function>__mutmut_<n>``)."""
    out = []
    for module, functions in SCOPE.items():
        for fn in functions:
            out.append(f"{module}.*" if fn == "*" else f"{module}.x_{fn}__mutmut_*")
    return out


def in_scope(name: str) -> bool:
    module, _, rest = name.rpartition(".x")
    functions = SCOPE.get(module)
    if functions is None:
        return False
    fn = rest[1:].rpartition("__mutmut_")[0]  # "_name" -> "name"; methods: "ǁClassǁmethod"
    return "*" in functions or fn in functions


def results() -> list[tuple[str, str]]:
    """``(mutant, status)`` of every mutant in scope, from ``mutmut results --all true``."""
    out = subprocess.run(
        ["mutmut", "results", "--all", "true"], capture_output=True, text=True, check=True, cwd=TREE
    ).stdout
    rows = re.findall(r"^\s+(\S+__mutmut_\d+): (.+)$", out, re.M)
    return [(name, status.strip()) for name, status in rows if in_scope(name)]


def report() -> int:
    rows = results()
    table: dict[str, collections.Counter] = collections.defaultdict(collections.Counter)
    for name, status in rows:
        table[name.rpartition(".x")[0]][status] += 1
    total = collections.Counter(status for _, status in rows)
    cols = [s for s in STATUSES if total[s]] + sorted(set(total) - set(STATUSES))
    print(f"{'module':28s} " + " ".join(f"{c:>11s}" for c in cols) + f" {'total':>7s}")
    for module in SCOPE:
        c = table[module]
        print(f"{module:28s} " + " ".join(f"{c[s]:11d}" for s in cols) + f" {sum(c.values()):7d}")
    print(
        f"{'all':28s} " + " ".join(f"{total[s]:11d}" for s in cols) + f" {sum(total.values()):7d}"
    )
    rest = [(n, s) for n, s in rows if s != "killed"]
    if rest:
        print("\nnot killed:")
        for name, status in rest:
            print(f"  {name}: {status}")
    return 0


def mutation_tree() -> Path:
    """:data:`TREE` with today's sources under their installed names and ``pyproject.toml``
    with ``[tool.mutmut]``'s paths renamed to match (mutmut's cache, ``TREE/mutants``, is
    kept: it redoes what changed)."""
    TREE.mkdir(exist_ok=True)
    for item in ("controllers", "heli_mj", "tests", "assets", "examples"):
        dest = TREE / ("heli_mj_controllers" if item == "controllers" else item)
        if dest.exists():
            shutil.rmtree(dest)
        shutil.copytree(ROOT / item, dest, ignore=shutil.ignore_patterns("__pycache__"))
    text = (ROOT / "pyproject.toml").read_text()
    (TREE / "pyproject.toml").write_text(text.replace('"controllers/', '"heli_mj_controllers/'))
    return TREE


def run(max_children: int | None) -> int:
    env = dict(os.environ, NUMBA_DISABLE_JIT="1", MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    cmd = ["mutmut", "run", *patterns()]
    if max_children:
        cmd[2:2] = ["--max-children", str(max_children)]
    code = subprocess.run(cmd, env=env, cwd=mutation_tree()).returncode
    report()
    return code


#: Source folders that install under another name (setup.py).
_IMPORTED_AS = {"controllers": "heli_mj_controllers", "assets": "heli_mj/assets"}


def named(tests: list[str]) -> int:
    """Run ``tests`` on a copy of the tree, then on a copy with each mutant of :data:`NAMED`."""
    env = dict(os.environ, NUMBA_DISABLE_JIT="1", MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    survived = 0
    for label, edits in (("no mutation (must pass)", ()), *NAMED):
        with tempfile.TemporaryDirectory() as tmp:
            # controllers/ and assets/ are imported as heli_mj_controllers and heli_mj.assets:
            # copied under those names, so
            # the copy on PYTHONPATH (not the editable install's source) is what imports
            for item in ("controllers", "heli_mj", "tests", "assets", "examples"):
                shutil.copytree(
                    ROOT / item,
                    Path(tmp) / _IMPORTED_AS.get(item, item),
                    ignore=shutil.ignore_patterns("__pycache__"),
                )
            shutil.copy(ROOT / "pyproject.toml", tmp)
            for path, text, replacement in edits:
                folder, _, rest = path.partition("/")
                target = Path(tmp) / _IMPORTED_AS.get(folder, folder) / rest
                source = target.read_text()
                if source.count(text) != 1:
                    raise SystemExit(f"{path}: the text of {label!r} is not there once")
                target.write_text(source.replace(text, replacement))
            code = subprocess.run(
                [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", *tests],
                cwd=tmp,
                env=dict(env, PYTHONPATH=tmp),
                capture_output=True,
            ).returncode
        if not edits:
            if code != 0:
                raise SystemExit(f"the tests fail without a mutation (pytest exit {code})")
            continue
        verdict = {0: "SURVIVED", 1: "killed"}.get(code, f"error (pytest exit {code})")
        survived += code != 1
        print(f"  {verdict:9s} {label}")
    return 1 if survived else 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("what", choices=("run", "report", "named"))
    parser.add_argument(
        "tests",
        nargs="*",
        help="named: the tests to run (default: those "
        "of [tool.mutmut] pytest_add_cli_args_test_selection)",
    )
    parser.add_argument(
        "--max-children",
        type=int,
        default=None,
        help="parallel mutants (mutmut's default: one per CPU)",
    )
    args = parser.parse_args()
    if args.what == "named":
        return named(args.tests or _test_selection())
    return run(args.max_children) if args.what == "run" else report()


def _test_selection() -> list[str]:
    import tomllib

    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["mutmut"]
    return list(config["pytest_add_cli_args_test_selection"])


if __name__ == "__main__":
    sys.exit(main())
