#!/usr/bin/env bash
# The one colcon invocation of the project: `make setup` on the apt path and the colcon tests run this.
#   scripts/colcon_build.sh [--base DIR] [CMAKE_ARG...]
# Builds the workspace ros_ws/ next to this script's folder with
#   colcon --log-base DIR/log build --symlink-install --build-base DIR/build --install-base DIR/install
#          [--cmake-args CMAKE_ARG...]
# DIR defaults to ros_ws itself (ros_ws/build, ros_ws/install, ros_ws/log: what a plain `colcon build
# --symlink-install` in ros_ws gives). Needs a sourced ROS (or AMENT_PREFIX_PATH/CMAKE_PREFIX_PATH set).
#
# Failure: the failing package and its log are named on the last line of stderr, the exit code is 1, and
# the install space is removed, so that nothing (env.sh, a later shell) takes a half-built overlay as done.
# The install space is kept only after a build that succeeded (marker file .bearing_as_build_ok in it); one
# left without the marker by a killed build is removed before the next build. The build space is kept
# either way: CMake and setuptools redo what a failed build left undone.
set -euo pipefail

ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
WS="$ROOT/ros_ws"
MARKER=.bearing_as_build_ok

die() { echo "colcon_build: $*" >&2; exit 2; }

base="$WS"
if [[ "${1:-}" == --base ]]; then
    [[ -n "${2:-}" ]] || die "--base needs a directory"
    base=$2
    shift 2
fi
[[ -d "$WS/src" ]] || die "no workspace sources in $WS/src"
command -v colcon >/dev/null || die "colcon not found: install it (apt-get install python3-colcon-common-extensions, or pip install colcon-common-extensions)"
mkdir -p "$base"
base=$(cd "$base" && pwd)
install="$base/install"

if [[ -d "$install" && ! -f "$install/$MARKER" ]]; then
    echo "colcon_build: removing $install (left without $MARKER by an interrupted or failed build)"
    rm -rf "$install"
fi
rm -f "$install/$MARKER"

ok=0
cleanup() {
    if ((!ok)); then
        rm -rf "$install"
    fi
}
trap cleanup EXIT
trap 'exit 130' INT
trap 'exit 143' TERM

cmd=(colcon --log-base "$base/log" build --symlink-install --build-base "$base/build" --install-base "$install")
(($#)) && cmd+=(--cmake-args "$@")
echo "colcon_build: (cd $WS && ${cmd[*]})"
mkdir -p "$base/log"
out="$base/log/colcon_build.out"  # for the summary lines below (colcon's own logs: log/latest_build)
set +e
(cd "$WS" && "${cmd[@]}") 2>&1 | tee "$out"
rc=${PIPESTATUS[0]}
set -e
if ((rc != 0)); then
    # colcon's summary line of a failed package: "Failed   <<< NAME [TIME, exited with code N]"
    failed=$(sed -n 's/^Failed *<<< \([^ ]*\) .*/\1/p' "$out" | paste -sd, -)
    if [[ -n "$failed" ]]; then
        logs=""
        for p in ${failed//,/ }; do logs+=" $base/log/latest_build/$p/stdout_stderr.log"; done
        echo "colcon_build: colcon build failed in package(s) $failed (exit code $rc); log:$logs" >&2
    else
        echo "colcon_build: colcon build failed (exit code $rc); log: $base/log/latest_build" >&2
    fi
    exit 1
fi
touch "$install/$MARKER"
ok=1
echo "colcon_build: done; source $install/setup.bash (or local_setup.bash on top of a sourced ROS)"
