# Source this file (bash): sets up ROS 2 (real install or the repo's .venv) and the mmam
# workspace, so that `scripts/ros2run`, the project's executables and Python modules resolve.
#   source scripts/env.sh
# It does not build: run scripts/setup.sh first.
# Safe to source from scripts that run with `set -u`: the ROS setup files need it off.
case $- in *u*) _mmam_had_u=1; set +u;; *) _mmam_had_u="";; esac
_mmam_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
export MMAM_ROOT="$_mmam_root"
export MMAM_CONFIG_DIR="${MMAM_CONFIG_DIR:-$_mmam_root/config}"
_mmam_ros_setup="${MMAM_ROS_SETUP:-/opt/ros/jazzy/setup.bash}"
if [ -f "$_mmam_ros_setup" ]; then
    # shellcheck disable=SC1090
    source "$_mmam_ros_setup"
    # setup.sh's .venv on top of the ROS install holds the project's extra Python packages and
    # provides `python` (Ubuntu has only python3).
    if [ -x "$_mmam_root/.venv/bin/python" ]; then
        # shellcheck disable=SC1091
        VIRTUAL_ENV_DISABLE_PROMPT=1 source "$_mmam_root/.venv/bin/activate"
    fi
elif [ -x "$_mmam_root/.venv/bin/python" ]; then
    # shellcheck disable=SC1091
    VIRTUAL_ENV_DISABLE_PROMPT=1 source "$_mmam_root/.venv/bin/activate"
else
    echo "env.sh: no ROS 2 found (no $_mmam_ros_setup, no .venv); run scripts/setup.sh" >&2
    [ -n "$_mmam_had_u" ] && set -u
    return 1 2>/dev/null || exit 1
fi
if [ -f "$_mmam_root/install/setup.bash" ]; then
    # shellcheck disable=SC1091
    source "$_mmam_root/install/setup.bash"
else
    echo "env.sh: workspace not built; run scripts/setup.sh" >&2
fi
if [ ! -f "$_mmam_ros_setup" ]; then
    # The venv's share/ holds the ament index of the ROS wheels (note, pitfall 3).
    export AMENT_PREFIX_PATH="${AMENT_PREFIX_PATH:+$AMENT_PREFIX_PATH:}$VIRTUAL_ENV"
    export CMAKE_PREFIX_PATH="${CMAKE_PREFIX_PATH:+$CMAKE_PREFIX_PATH:}$VIRTUAL_ENV"
fi
# Keep separate runs on one machine apart unless the user chose otherwise.
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
if [ "$ROS_AUTOMATIC_DISCOVERY_RANGE" != "LOCALHOST" ]; then
    # Opening the graph to the network is the user's explicit choice; say what it opens.
    echo "env.sh: WARNING: ROS_AUTOMATIC_DISCOVERY_RANGE=$ROS_AUTOMATIC_DISCOVERY_RANGE: hosts on the network can" \
        "discover this graph and call mmam/bridge/arm, publish mmam/command and mmam/estop; these wheels have" \
        "no DDS security (docs/hardware_protocol.md, \"Who can reach the ROS side\")" >&2
fi
export PATH="$_mmam_root/scripts:$PATH"
unset _mmam_root _mmam_ros_setup
[ -n "$_mmam_had_u" ] && set -u
unset _mmam_had_u
