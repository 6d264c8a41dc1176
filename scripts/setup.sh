#!/usr/bin/env bash
# `make setup`: make the workspace usable, idempotently.
#
# venv path (default, no ROS installed): find CPython 3.12 (else 3.11, 3.13), create .venv, install the
#   pinned ROS 2 Jazzy wheels + numpy/scipy/... (requirements/), fix the wheels' exported CMake include
#   paths, build bearing_as_msgs with plain CMake into the venv prefix, pip install -e the two ament_python
#   packages.
# apt path (/opt/ros/jazzy sourced): scripts/colcon_build.sh (`colcon build --symlink-install` in ros_ws; the
#   same script the colcon tests run); Python deps from apt/rosdep.
#
# Each step leaves a stamp in .setup/ keyed on the hash of its inputs; the stamp is written only after the
# step succeeded, so a failed or interrupted step is redone by the next call. Nothing is written outside
# the project tree and /tmp.
set -euo pipefail

ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$ROOT"
STATE="$ROOT/.setup"
LOGS="$STATE/logs"
VENV="$ROOT/.venv"
mkdir -p "$LOGS" "$ROOT/.cache/ros_log" "$ROOT/.cache/matplotlib"
export ROS_LOG_DIR="$ROOT/.cache/ros_log" MPLCONFIGDIR="$ROOT/.cache/matplotlib"
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
export PIP_DISABLE_PIP_VERSION_CHECK=1
# pip's wheel cache inside the project, not ~/.cache (nothing persistent outside the tree and /tmp).
export PIP_CACHE_DIR="${PIP_CACHE_DIR:-$ROOT/.cache/pip}"

# --check: only say whether everything is up to date (exit 0) or what would be redone (exit 1).
CHECK_ONLY=0
[[ "${1:-}" == --check ]] && CHECK_ONLY=1

say() { echo "setup: $*"; }
die() { echo "setup: $*" >&2; exit 1; }

# Two concurrent `make setup` (e.g. make test in two shells) must not interleave: serialize on a lock.
exec 9>"$STATE/lock"
flock 9

# run_step NAME CMD...: run CMD with its output in .setup/logs/NAME.log; on failure name the step and log.
run_step() {
    local name=$1; shift
    local log="$LOGS/$name.log" t0=$SECONDS
    printf 'setup: %s ... ' "$name"
    if ! "$@" >"$log" 2>&1; then
        echo "failed"
        echo "setup: step '$name' failed; log: $log" >&2
        tail -n 12 "$log" | sed 's/^/  | /' >&2
        exit 1
    fi
    echo "$((SECONDS - t0)) s"
}

# hash_of FILE...: one sha256 over the names and contents of the given files (missing ones count too).
hash_of() {
    local f
    for f in "$@"; do
        printf '%s\n' "$f"
        if [[ -f "$f" ]]; then sha256sum <"$f"; else echo missing; fi
    done | sha256sum | cut -d' ' -f1
}
stamp_ok() { [[ -f "$STATE/$1.stamp" && "$(cat "$STATE/$1.stamp")" == "$2" ]]; }
stamp_set() { printf '%s\n' "$2" >"$STATE/$1.stamp"; }

# ---------------------------------------------------------------------------------------------- apt path
apt_mode() {
    [[ "${BEARING_AS_MODE:-}" == apt ]] && return 0
    [[ "${BEARING_AS_MODE:-}" == venv ]] && return 1
    [[ "${ROS_DISTRO:-}" == jazzy && ":${AMENT_PREFIX_PATH:-}:" == *":/opt/ros/jazzy:"* ]]
}

setup_apt() {
    command -v colcon >/dev/null || die "colcon not found: install it with 'apt-get install python3-colcon-common-extensions'"
    local missing
    missing=$(python3 - <<'EOF'
import importlib.util
names = {"numpy": "python3-numpy", "scipy": "python3-scipy", "matplotlib": "python3-matplotlib",
         "yaml": "python3-yaml", "tqdm": "python3-tqdm", "pytest": "python3-pytest"}
print(" ".join(pkg for mod, pkg in names.items() if importlib.util.find_spec(mod) is None))
EOF
)
    [[ -z "$missing" ]] || die "missing apt packages: $missing (run: rosdep install --from-paths ros_ws/src --ignore-src -y)"
    # colcon is incremental itself; no stamp. The same colcon command as the README and docker/Dockerfile,
    # in the one script the tests build with; a failed build leaves no install space (colcon_build.sh).
    run_step colcon-build bash scripts/colcon_build.sh
    say "done in ${SECONDS} s (apt ROS ${ROS_DISTRO:-?}, overlay ros_ws/install; 'source env.sh' to use it)"
}

# --------------------------------------------------------------------------------------------- venv path
# find_python: print the path of the preferred CPython (3.12, then 3.11, then 3.13) or nothing.
find_python() {
    local v cand
    local pyenv_root="${PYENV_ROOT:-$HOME/.pyenv}"
    for v in 3.12 3.11 3.13; do
        # Real interpreters first (pyenv shims on PATH exist for every version but fail when not selected).
        for cand in "$(command -v "python$v" 2>/dev/null || true)" /usr/bin/python$v /usr/local/bin/python$v \
                    "$pyenv_root"/versions/$v*/bin/python$v; do
            [[ -n "$cand" && -x "$cand" ]] || continue
            if "$cand" -c "import sys, venv, ensurepip; sys.exit(sys.version_info[:2] != tuple(map(int, '$v'.split('.'))) or sys.implementation.name != 'cpython')" 2>/dev/null; then
                "$cand" -c 'import sys; print(sys.executable)'
                return 0
            fi
        done
    done
    return 0
}

check_tools() {
    local missing=()
    command -v cmake >/dev/null || missing+=(cmake)
    command -v make >/dev/null || command -v ninja >/dev/null || missing+=(make)
    command -v cc >/dev/null || command -v gcc >/dev/null || missing+=("a C compiler (gcc)")
    command -v c++ >/dev/null || command -v g++ >/dev/null || missing+=("a C++ compiler (g++)")
    if ((${#missing[@]})); then
        local IFS=', '
        die "missing build tools: ${missing[*]} (e.g. apt-get install cmake build-essential)"
    fi
}

setup_venv() {
    # Fast path check first: the venv interpreter must still exist, else every stamp is void.
    if [[ ! -x "$VENV/bin/python" ]]; then
        rm -f "$STATE"/*.stamp
    fi
    local py pyver
    if [[ -n "${BEARING_AS_PYTHON:-}" ]]; then
        # Explicit choice (e.g. BEARING_AS_PYTHON=/usr/bin/python3.11 make setup); must be CPython 3.11-3.13.
        py=$("${BEARING_AS_PYTHON}" -c 'import sys, venv, ensurepip; ok = sys.implementation.name == "cpython" and (3, 11) <= sys.version_info[:2] <= (3, 13); print(sys.executable if ok else "")' 2>/dev/null || true)
        [[ -n "$py" ]] || die "BEARING_AS_PYTHON=$BEARING_AS_PYTHON is not a CPython 3.11-3.13 with venv and ensurepip"
    elif [[ -f "$STATE/venv.stamp" && -x "$VENV/bin/python" ]]; then
        py=$(sed -n 2p "$STATE/venv.stamp")
    else
        py=$(find_python)
        [[ -n "$py" ]] || die "no CPython 3.12, 3.11 or 3.13 found: install Python 3.12 (e.g. apt-get install python3.12-venv python3.12-dev, or pyenv install 3.12)"
    fi
    pyver=$("$VENV/bin/python" -c 'import sys; print("%d%d" % sys.version_info[:2])' 2>/dev/null \
            || "$py" -c 'import sys; print("%d%d" % sys.version_info[:2])')

    local constraints="requirements/constraints.txt"
    [[ -f "requirements/constraints-py$pyver.txt" ]] && constraints="requirements/constraints-py$pyver.txt"

    local k_venv k_pip k_fix k_msgs k_dev
    k_venv=$(printf 'venv\n%s\n' "$py")
    k_pip=$(hash_of requirements/requirements.txt "$constraints"; echo "$py")
    k_msgs=$(hash_of $(find ros_ws/src/bearing_as_msgs -type f | LC_ALL=C sort); echo "$k_pip")
    k_dev=$(hash_of ros_ws/src/bearing_as_agent/{setup.py,setup.cfg,package.xml} \
                    ros_ws/src/bearing_as_sim/{setup.py,setup.cfg,package.xml}; echo "$k_pip")
    if stamp_ok venv "$k_venv" && stamp_ok pip "$k_pip" && stamp_ok msgs "$k_msgs" && stamp_ok develop "$k_dev" \
       && [[ -f "$STATE/venv.env" ]]; then
        say "up to date (.venv, Python $("$VENV/bin/python" -c 'import platform; print(platform.python_version())'))"
        return 0
    fi
    if ((CHECK_ONLY)); then
        local stale=() s
        stamp_ok venv "$k_venv" || stale+=(venv)
        stamp_ok pip "$k_pip" || stale+=(pip)
        stamp_ok msgs "$k_msgs" || stale+=(msgs)
        stamp_ok develop "$k_dev" || stale+=(develop)
        die "not up to date: ${stale[*]:-env} (run 'make setup')"
    fi

    check_tools

    # 1. venv (recreated only when the chosen interpreter changed or it is missing).
    if ! stamp_ok venv "$k_venv" || [[ ! -x "$VENV/bin/python" ]]; then
        rm -f "$STATE"/*.stamp "$STATE/venv.env"
        rm -rf "$VENV"
        run_step venv "$py" -m venv "$VENV"
        stamp_set venv "$k_venv"
    fi
    local inc
    inc=$("$VENV/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["include"])')
    [[ -f "$inc/Python.h" ]] || die "Python headers missing ($inc/Python.h): install the -dev package of $py"

    # 2. pinned wheels.
    if ! stamp_ok pip "$k_pip"; then
        rm -f "$STATE/pip.stamp" "$STATE/msgs.stamp" "$STATE/develop.stamp"
        run_step pip-install "$VENV/bin/python" -m pip install -c "$constraints" -r requirements/requirements.txt
        stamp_set pip "$k_pip"
    fi

    # From here on, run the venv's interpreter with the wheels' library path set (no re-exec needed).
    local ldp
    ldp=$(env -u LD_LIBRARY_PATH _ROS_WHEELS_BOOTSTRAP_COMPLETE=1 "$VENV/bin/python" - <<'EOF'
import glob, os, sys
sp = os.path.join(sys.prefix, "lib", "python%d.%d" % sys.version_info[:2], "site-packages")
print(":".join([os.path.join(sys.prefix, "lib")] + sorted(d for d in glob.glob(os.path.join(sp, "ros_*.libs")) if os.path.isdir(d))))
EOF
)
    export LD_LIBRARY_PATH="$ldp${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}" _ROS_WHEELS_BOOTSTRAP_COMPLETE=1

    # 3. bearing_as_msgs with plain CMake into the venv prefix.
    if ! stamp_ok msgs "$k_msgs"; then
        rm -f "$STATE/msgs.stamp"
        run_step fix-wheel-cmake "$VENV/bin/python" scripts/fix_wheel_cmake.py "$VENV"
        local b="$STATE/build/bearing_as_msgs"
        # A removed .msg must not survive in the venv: drop what the previous install put there.
        if [[ -f "$b/install_manifest.txt" ]]; then
            while IFS= read -r f; do [[ "$f" == "$VENV"/* ]] && rm -f "$f"; done <"$b/install_manifest.txt"
        fi
        export AMENT_PREFIX_PATH="$VENV" CMAKE_PREFIX_PATH="$VENV" PATH="$VENV/bin:$PATH"
        run_step msgs-configure cmake -S ros_ws/src/bearing_as_msgs -B "$b" -DCMAKE_INSTALL_PREFIX="$VENV" \
            -DCMAKE_BUILD_TYPE=Release -DBUILD_TESTING=OFF -DPython3_EXECUTABLE="$VENV/bin/python" \
            -DPython3_FIND_VIRTUALENV=ONLY
        run_step msgs-build cmake --build "$b" -j "$(nproc 2>/dev/null || echo 2)"
        run_step msgs-install cmake --install "$b"
        stamp_set msgs "$k_msgs"
    fi

    # 4. the two ament_python packages, editable (source edits need no re-setup; entry points do).
    if ! stamp_ok develop "$k_dev"; then
        rm -f "$STATE/develop.stamp"
        run_step pip-develop "$VENV/bin/python" -m pip install --no-deps --no-build-isolation \
            -e ros_ws/src/bearing_as_agent -e ros_ws/src/bearing_as_sim
        stamp_set develop "$k_dev"
    fi

    # 5. what env.sh sources, then a smoke import of everything the workspace needs.
    printf 'export LD_LIBRARY_PATH="%s${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"\nexport _ROS_WHEELS_BOOTSTRAP_COMPLETE=1\n' \
        "$ldp" >"$STATE/venv.env.tmp"
    mv "$STATE/venv.env.tmp" "$STATE/venv.env"
    run_step check-imports "$VENV/bin/python" -c \
        'import rclpy, rclpy.experimental, bearing_as_msgs.msg, std_msgs.msg, geometry_msgs.msg, visualization_msgs.msg, rosgraph_msgs.msg, nav_msgs.msg, numpy, scipy, numba, matplotlib, yaml, tqdm, pytest, bearing_as_agent.core.params, bearing_as_sim'
    say "done in ${SECONDS} s (.venv, Python $("$VENV/bin/python" -c 'import platform; print(platform.python_version())'); 'source env.sh' to use it)"
}

if apt_mode; then
    ((CHECK_ONLY)) && die "--check is for the venv path (colcon decides itself on the apt path)"
    setup_apt
else
    setup_venv
fi
