#!/usr/bin/env bash
# Regenerate a pinned constraints file from a fresh install (maintainers only; make setup never runs this).
#   scripts/freeze_constraints.sh PYTHON [OUT]
# With the 3.12 interpreter: OUT defaults to requirements/constraints.txt and the current pins are kept
# (a re-freeze adds what a changed requirements.txt needs). With 3.11/3.13: OUT defaults to
# requirements/constraints-pyXY.txt; the ROS stack keeps the 3.12 pins exactly, while the compiled
# numerics (numpy, scipy, matplotlib and their compiled dependencies) resolve to the newest releases with
# wheels for that interpreter, then everything is frozen.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
py=${1:?usage: scripts/freeze_constraints.sh PYTHON [OUT]}
ver=$("$py" -c 'import sys; print("%d%d" % sys.version_info[:2])')
out=${2:-requirements/constraints$([[ $ver == 312 ]] || echo "-py$ver").txt}
tmp=$(mktemp -d /tmp/bearing_as_freeze.XXXXXX)
trap 'rm -rf "$tmp"' EXIT
if [[ $ver == 312 ]]; then
    cp requirements/constraints.txt "$tmp/c.txt"
else
    grep -v -i -E '^(numpy|scipy|matplotlib|contourpy|kiwisolver|pillow|fonttools)==' \
        requirements/constraints.txt >"$tmp/c.txt"
fi
"$py" -m venv "$tmp/venv"
PIP_DISABLE_PIP_VERSION_CHECK=1 "$tmp/venv/bin/python" -m pip install -q -c "$tmp/c.txt" -r requirements/requirements.txt
{
    echo "# Every package of the venv, pinned: pip freeze of a fresh install of requirements.txt with CPython"
    echo "# $("$py" -c 'import platform; print(platform.python_version())') (scripts/freeze_constraints.sh). make setup uses it as pip -c."
    # --all: below 3.12 pip freeze hides setuptools, which the editable installs need pinned too.
    "$tmp/venv/bin/python" -m pip freeze --all --exclude-editable | grep -v -i "^pip=="
} >"$out"
echo "wrote $out"
