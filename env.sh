# shellcheck shell=bash
# The one place that sets what the ROS 2 Jazzy wheels need in the venv: source it
# (`source env.sh`) before running nodes or scripts by hand; the Makefile does.
WIFI_NMPC_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]:-$0}")" && pwd)"
export WIFI_NMPC_ROOT
# ament index of the packages (colcon --merge-install prefix made by `make bootstrap`)
export AMENT_PREFIX_PATH="$WIFI_NMPC_ROOT/.venv/ros_prefix${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
export RMW_IMPLEMENTATION="${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}"
# DDS stays on this machine, as the workplace requires: the Fast DDS profile restricts
# every transport to 127.0.0.1 and shared memory, and the discovery range is the
# profile's (SYSTEM_DEFAULT; rmw_fastrtps's LOCALHOST range adds a UDP transport bound
# to 0.0.0.0 and every interface). To open DDS to a network, see README "Opening DDS".
if [ -z "${FASTRTPS_DEFAULT_PROFILES_FILE:-}${FASTDDS_DEFAULT_PROFILES_FILE:-}" ]; then
  export FASTRTPS_DEFAULT_PROFILES_FILE="$WIFI_NMPC_ROOT/src/wifi_nmpc_common/config/fastdds_loopback.xml"
  export FASTDDS_DEFAULT_PROFILES_FILE="$FASTRTPS_DEFAULT_PROFILES_FILE"
  export ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT
else
  export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
fi
export ROS_LOG_DIR="${ROS_LOG_DIR:-$WIFI_NMPC_ROOT/.venv/ros_log}"
export MPLBACKEND="${MPLBACKEND:-Agg}"
export PYTHONUNBUFFERED=1
case ":$PATH:" in
  *":$WIFI_NMPC_ROOT/.venv/bin:"*) ;;
  *) export PATH="$WIFI_NMPC_ROOT/.venv/bin:$PATH" ;;
esac
