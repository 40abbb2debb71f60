"""Package discovery for heli-mj (everything else is in pyproject.toml).

Packages are found, not listed: a hand-written list once left ``heli_mj.envs`` out of
every wheel. Two folders install under other names:

- ``controllers/`` (the paper's mathematics) installs as ``heli_mj_controllers``, so it
  cannot shadow a user's own top-level ``controllers`` package;
- ``assets/`` (the rig's MJCF) installs as the data package ``heli_mj.assets``.
"""

from setuptools import find_packages, setup

RENAMED = {"controllers": "heli_mj_controllers"}


def _packages() -> list[str]:
    found = find_packages(include=["heli_mj", "heli_mj.*"])
    for folder, name in RENAMED.items():
        found += [name + p[len(folder) :] for p in find_packages(include=[folder, folder + ".*"])]
    return [*found, "heli_mj.assets"]


setup(
    packages=_packages(),
    package_dir={**{name: folder for folder, name in RENAMED.items()}, "heli_mj.assets": "assets"},
)
