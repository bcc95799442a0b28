# Source this file to get the fountain_sim environment in your shell:
#     source launch_scripts/env.sh
# It bootstraps first if needed (launch_scripts/bootstrap), then sets PATH, AMENT_PREFIX_PATH,
# LD_LIBRARY_PATH and PYTHONPATH for the venv (a ROS prefix) and the fountain_msgs install, and
# ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST unless you set it yourself: DDS stays on this machine.
# Set FOUNTAIN_NO_BOOTSTRAP=1 to skip the bootstrap check.

_fountain_root="$(cd "$(dirname "${BASH_SOURCE[0]:-$0}")/.." && pwd)"

if [ -z "${FOUNTAIN_NO_BOOTSTRAP:-}" ]; then
  "$_fountain_root/launch_scripts/bootstrap" || return 1 2>/dev/null || exit 1
fi

_fountain_venv="${FOUNTAIN_VENV:-$_fountain_root/.venv}"
_fountain_prefix="$_fountain_root/install"
_fountain_py="python3.11"

_fountain_prepend() {  # VAR DIR: put DIR first in the colon list VAR, once
  local cur="${!1:-}"
  case ":$cur:" in *":$2:"*) ;; *) export "$1=$2${cur:+:$cur}" ;; esac
}

export VIRTUAL_ENV="$_fountain_venv"
_fountain_prepend PATH "$_fountain_venv/bin"
_fountain_prepend AMENT_PREFIX_PATH "$_fountain_venv"
_fountain_prepend AMENT_PREFIX_PATH "$_fountain_prefix"
_fountain_prepend PYTHONPATH "$_fountain_prefix/lib/$_fountain_py/site-packages"
# The ROS wheels re-execute Python once to set LD_LIBRARY_PATH; setting it here, with the libraries
# the wheels bundle and fountain_msgs' own, makes that unnecessary (and keeps subprocesses consistent).
for _d in "$_fountain_venv"/lib/$_fountain_py/site-packages/ros_*.libs; do
  [ -d "$_d" ] && _fountain_prepend LD_LIBRARY_PATH "$_d"
done
_fountain_prepend LD_LIBRARY_PATH "$_fountain_venv/lib"
_fountain_prepend LD_LIBRARY_PATH "$_fountain_prefix/lib"
export _ROS_WHEELS_BOOTSTRAP_COMPLETE=1
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
export RMW_IMPLEMENTATION="${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}"
# Readers of /fountain/particles use UDP loopback, not shared memory: a SIGKILLed reader would otherwise
# stall cloud delivery to every other reader for minutes (why: fountain_sim/config/fastdds.xml).
export FASTRTPS_DEFAULT_PROFILES_FILE="${FASTRTPS_DEFAULT_PROFILES_FILE:-$_fountain_root/fountain_sim/config/fastdds.xml}"
export FOUNTAIN_ROOT="$_fountain_root"

unset _d _fountain_venv _fountain_prefix _fountain_py
unset -f _fountain_prepend
