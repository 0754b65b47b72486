# Source me (bash). The project's whole environment: the venv with the ROS 2
# wheels, the colcon install space, and DDS discovery kept on loopback.
_mj_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# The one rule: DDS discovery never leaves this machine.
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export FASTRTPS_DEFAULT_PROFILES_FILE="$_mj_root/config/fastdds_localhost.xml"
export RMW_IMPLEMENTATION=rmw_fastrtps_cpp
export MINJERK_ROOT="$_mj_root"
# shellcheck disable=SC1091
source "$_mj_root/.venv/bin/activate"
case ":${AMENT_PREFIX_PATH:-}:" in
  *":$VIRTUAL_ENV:"*) ;;
  *) export AMENT_PREFIX_PATH="$VIRTUAL_ENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}" ;;
esac
# Interface packages built here only where the environment has none (control_msgs).
bash "$_mj_root/scripts/skip_installed.sh" "$_mj_root"
if [ -f "$_mj_root/install/setup.bash" ]; then
  # shellcheck disable=SC1091
  source "$_mj_root/install/setup.bash"
fi
unset _mj_root
