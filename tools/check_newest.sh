#!/usr/bin/env bash
# Drift check: install the NEWEST releases of every dependency (no constraints.txt) into
# a scratch venv and run the tests there, so a release that changes results (the LMI
# solver, MuJoCo) is seen rather than suffered. Run it on a schedule (weekly) and before
# regenerating constraints.txt (docs/testing.md, "Newest versions").
#
#   tools/check_newest.sh                     # the whole suite
#   tools/check_newest.sh tests/test_synthesis.py -k floor   # any pytest arguments
#
# The scratch venv is made in a temporary folder and removed afterwards; its `pip freeze`
# is printed first, so a failure can be matched to the versions that caused it.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
scratch="$(mktemp -d)"
trap 'rm -rf "$scratch"' EXIT
export MUJOCO_GL="${MUJOCO_GL:-egl}"
python3 -m venv "$scratch/venv"
. "$scratch/venv/bin/activate"
pip install -q --upgrade pip
pip install -q --upgrade -e "$root[dev]"
echo "== newest versions installed:"
pip freeze --exclude-editable
cd "$root"
python -m pytest -q -p no:cacheprovider "$@"
