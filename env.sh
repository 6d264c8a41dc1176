# Source me (bash or zsh): `source env.sh` makes this workspace usable in the current shell.
#   venv path: activates .venv (ROS 2 Jazzy wheels + bearing_as_msgs + the two packages, made by make setup)
#              and sets the wheels' LD_LIBRARY_PATH + _ROS_WHEELS_BOOTSTRAP_COMPLETE=1, so that Python
#              starts without the wheels' re-exec.
#   apt path:  with /opt/ros/jazzy already sourced, sources the colcon overlay ros_ws/install/.
# Always: ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST unless already set (no DDS traffic off loopback),
# ROS_LOG_DIR and MPLCONFIGDIR inside the project (.cache/) unless already set.
# Option --quiet: no informational line. Returns 1 (never exits the shell) when setup has not been run.

if [ -n "${BASH_SOURCE:-}" ]; then
    _ba_src="${BASH_SOURCE[0]}"
elif [ -n "${ZSH_VERSION:-}" ]; then
    _ba_src="${(%):-%x}"
else
    _ba_src="$0"
fi
_ba_root="$(cd "$(dirname "$_ba_src")" && pwd)"
# ROS's and colcon's setup scripts read unset variables: run this file without `set -u`, restore it after.
case $- in *u*) _ba_nounset=1; set +u ;; *) _ba_nounset=0 ;; esac
_ba_quiet=0
[ "${1:-}" = "--quiet" ] && _ba_quiet=1

export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
export ROS_LOG_DIR="${ROS_LOG_DIR:-$_ba_root/.cache/ros_log}"
export MPLCONFIGDIR="${MPLCONFIGDIR:-$_ba_root/.cache/matplotlib}"
mkdir -p "$ROS_LOG_DIR" "$MPLCONFIGDIR" 2>/dev/null

_ba_status=0
case ":${AMENT_PREFIX_PATH:-}:" in
    *":/opt/ros/jazzy:"*) _ba_apt="${ROS_DISTRO:-}" ;;
    *) _ba_apt="" ;;
esac
if [ "${BEARING_AS_MODE:-}" = venv ]; then _ba_apt=""; fi

if [ "$_ba_apt" = jazzy ] || [ "${BEARING_AS_MODE:-}" = apt ]; then
    if [ -n "${ZSH_VERSION:-}" ] && [ -f "$_ba_root/ros_ws/install/setup.zsh" ]; then
        . "$_ba_root/ros_ws/install/setup.zsh"
        [ "$_ba_quiet" = 1 ] || echo "env.sh: apt ROS jazzy + overlay $_ba_root/ros_ws/install"
    elif [ -f "$_ba_root/ros_ws/install/setup.bash" ]; then
        . "$_ba_root/ros_ws/install/setup.bash"
        [ "$_ba_quiet" = 1 ] || echo "env.sh: apt ROS jazzy + overlay $_ba_root/ros_ws/install"
    else
        echo "env.sh: workspace not built yet: run 'make setup' (apt ROS found: it runs colcon build in ros_ws)"
        _ba_status=1
    fi
elif [ -x "$_ba_root/.venv/bin/python" ] && [ -f "$_ba_root/.setup/venv.env" ]; then
    . "$_ba_root/.venv/bin/activate"
    case ":${LD_LIBRARY_PATH:-}:" in
        *":$_ba_root/.venv/lib:"*) export _ROS_WHEELS_BOOTSTRAP_COMPLETE=1 ;;  # sourced twice: keep it
        *) . "$_ba_root/.setup/venv.env" ;;
    esac
    [ "$_ba_quiet" = 1 ] || echo "env.sh: using $_ba_root/.venv ($(python -c 'import platform; print("Python", platform.python_version())'), ROS 2 Jazzy wheels)"
else
    echo "env.sh: no environment yet: run 'make setup' in $_ba_root first"
    _ba_status=1
fi

[ "$_ba_nounset" = 1 ] && set -u
unset _ba_src _ba_root _ba_quiet _ba_apt _ba_nounset
return $_ba_status 2>/dev/null || true
