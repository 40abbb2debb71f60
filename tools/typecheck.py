"""Run mypy over ``heli_mj`` and ``heli_mj_controllers`` under their installed names.

``controllers/`` installs as ``heli_mj_controllers`` (``setup.py``), a name that no folder of
the repository carries, and mypy follows neither setuptools' editable finder nor a
``package_dir`` mapping. This script therefore lays out, in a temporary folder, links named as
the packages are installed (``heli_mj`` and ``heli_mj_controllers``) to the repository's folders,
runs mypy there with the repository's ``[tool.mypy]`` settings, and prints each finding with
the repository path of its file. Exit status: mypy's own (0 when nothing is found).

    python tools/typecheck.py            # both packages
"""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

from mypy import api

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = {"heli_mj": ROOT / "heli_mj", "heli_mj_controllers": ROOT / "controllers"}


def main() -> int:
    with tempfile.TemporaryDirectory(prefix="heli-mj-typecheck-") as tmp:
        for name, folder in PACKAGES.items():
            os.symlink(folder, Path(tmp) / name)
        args = [
            "--config-file",
            str(ROOT / "pyproject.toml"),
            "--cache-dir",
            str(ROOT / ".mypy_cache"),
        ]
        for name in PACKAGES:
            args += ["-p", name]
        cwd = os.getcwd()
        os.chdir(tmp)
        try:
            out, err, status = api.run(args)
        finally:
            os.chdir(cwd)
    for name, folder in PACKAGES.items():
        out = (
            out.replace(name + "/", str(folder.relative_to(ROOT)) + "/")
            if name != "heli_mj"
            else out
        )
    sys.stdout.write(out)
    sys.stderr.write(err)
    return status


if __name__ == "__main__":
    raise SystemExit(main())
