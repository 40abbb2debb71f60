"""What a fresh machine installs (issue 18): the tested versions, a complete wheel, --version.

The wheel test builds heli-mj's wheel, installs it (not editable) into a fresh venv made
with this interpreter, and runs it from a folder outside the source tree. The fresh venv
borrows this venv's installed dependencies through a path file that only appends this
venv's site-packages to ``sys.path`` (no nested path files, so the editable install of
the source tree stays invisible), so nothing is downloaded and it takes seconds plus the
loop's first compilation for the new file locations.
"""

from __future__ import annotations

import importlib.metadata
import os
import re
import shutil
import subprocess
import sys
import sysconfig
import tomllib
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

from heli_mj.cli import main

ROOT = Path(__file__).resolve().parent.parent
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]


def _pins() -> dict[str, str]:
    pins = {}
    for line in (ROOT / "constraints.txt").read_text(encoding="utf-8").splitlines():
        if line.strip() and not line.startswith("#"):
            name, version = line.split("==")
            pins[canonicalize_name(name)] = version.strip()
    return pins


def _commented() -> set[str]:
    """Requirements listed as not installed when the file was made ('# name==...')."""
    out = set()
    for line in (ROOT / "constraints.txt").read_text(encoding="utf-8").splitlines():
        m = re.match(r"#\s*([A-Za-z0-9._-]+)\s*[=<>!~\[]", line)
        if m:
            out.add(canonicalize_name(m.group(1)))
    return out


def test_version_is_the_installed_distributions(capsys):
    """``heli-mj --version`` prints the distribution's version, which pyproject.toml sets."""
    with pytest.raises(SystemExit) as info:
        main(["--version"])
    assert info.value.code in (0, None)
    out = capsys.readouterr().out.strip()
    assert out == f"heli-mj {PYPROJECT['version']}"
    assert out == f"heli-mj {importlib.metadata.version('heli-mj')}"


def test_the_install_commands_use_the_constraints():
    """The README's two fresh-machine commands and .ci/run install the tested versions, and
    .ci/run runs the README's test command."""
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8")
    main_job = "pip install -e . -c constraints.txt && heli-mj run"
    tests = 'pip install -e ".[dev]" -c constraints.txt && python -m pytest -q'
    assert main_job in readme and tests in readme
    ci_line = next(ln for ln in ci.splitlines() if "pip install" in ln)
    readme_line = next(ln for ln in readme.splitlines() if tests in ln)
    assert ci_line.strip() == readme_line.strip()


def test_constraints_pin_every_requirement_within_its_bounds():
    """Every requirement of pyproject.toml (base and extras) is pinned in constraints.txt at
    a version its specifier admits, or listed there as untested; a dependency added without
    regenerating the file (tools/lock_constraints.py) fails here."""
    pins, untested = _pins(), _commented()
    reqs = list(PYPROJECT["dependencies"])
    for extra in PYPROJECT["optional-dependencies"].values():
        reqs += extra
    for line in reqs:
        req = Requirement(line)
        name = canonicalize_name(req.name)
        if name == canonicalize_name(PYPROJECT["name"]):
            continue
        if name in untested and name not in pins:
            continue
        assert name in pins, f"{req.name} is not in constraints.txt"
        assert req.specifier.contains(pins[name], prereleases=True), (line, pins[name])
    assert "heli-mj" not in pins


def test_the_solver_is_pinned_where_the_floor_test_passes():
    """clarabel 0.11 crashes where 0.10 certifies infeasibility (test_synthesis.py); the
    tested set holds a release below the upper bound."""
    pins = _pins()
    assert pins["clarabel"].startswith("0.10.")
    assert "cvxpy" in pins and "mujoco" in pins


def _site_packages(python: Path) -> Path:
    out = subprocess.run(
        [str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout.strip()
    return Path(out)


@pytest.mark.slow
def test_a_built_wheel_installs_and_runs_outside_the_source_tree(tmp_path):
    """The wheel (not an editable install) holds every package, the gains data and the MJCF:
    heli_mj.envs and heli_mj_controllers import, a top-level ``controllers`` does not
    exist, and the main job runs for 1 s."""
    src = tmp_path / "src"
    src.mkdir()
    for name in ("pyproject.toml", "setup.py", "README.md"):
        shutil.copy2(ROOT / name, src / name)
    for name in ("heli_mj", "controllers", "assets"):
        shutil.copytree(
            ROOT / name,
            src / name,
            ignore=shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info"),
        )
    dist = tmp_path / "dist"
    subprocess.run(
        [
            sys.executable,
            "-m",
            "build",
            "--wheel",
            "--no-isolation",
            "--outdir",
            str(dist),
            str(src),
        ],
        check=True,
        capture_output=True,
        text=True,
    )
    wheel = next(dist.glob("heli_mj-*.whl"))

    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    python = venv / "bin" / "python"
    # append (not addsitedir) this venv's site-packages: its dependencies, and neither the
    # editable finder of the source tree nor its path files
    here = Path(sysconfig.get_paths()["purelib"])
    (_site_packages(python) / "zz_borrowed_dependencies.pth").write_text(f"{here}\n")
    subprocess.run(
        [str(python), "-m", "pip", "install", "-q", "--no-deps", "--no-index", str(wheel)],
        check=True,
        capture_output=True,
        text=True,
    )

    work = tmp_path / "elsewhere"
    work.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH",)}
    env["MUJOCO_GL"] = env.get("MUJOCO_GL", "egl")
    probe = (
        "import importlib.util, heli_mj, heli_mj.envs, heli_mj_controllers, heli_mj.assets\n"
        "print(heli_mj.__file__)\n"
        "print(heli_mj_controllers.__file__)\n"
        "print(importlib.util.find_spec('controllers'))\n"
    )
    out = subprocess.run(
        [str(python), "-c", probe], cwd=work, env=env, capture_output=True, text=True, check=True
    ).stdout.splitlines()
    site = str(_site_packages(python))
    assert out[0].startswith(site) and out[1].startswith(site), out
    assert out[2] == "None", out

    version = subprocess.run(
        [str(venv / "bin" / "heli-mj"), "--version"],
        cwd=work,
        env=env,
        capture_output=True,
        text=True,
    )
    assert version.returncode == 0 and version.stdout.strip() == f"heli-mj {PYPROJECT['version']}"
    run = subprocess.run(
        [
            str(venv / "bin" / "heli-mj"),
            "run",
            "--duration",
            "1",
            "--no-video",
            "--out",
            str(work / "run"),
        ],
        cwd=work,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert run.returncode == 0, run.stderr[-2000:]
    assert (work / "run" / "metrics.json").is_file()


def test_the_package_says_the_version_of_its_distribution():
    """heli_mj.__version__ (in study identities and MCAP metadata) is pyproject.toml's."""
    import heli_mj

    assert heli_mj.__version__ == PYPROJECT["version"]
