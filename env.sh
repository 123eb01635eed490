# shellcheck shell=bash
# The one place that sets what the ROS 2 Jazzy wheels need in the venv: source it
# (`source env.sh`) before running nodes or scripts by hand; the Makefile does.
WIFI_NMPC_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]:-$0}")" && pwd)"
export WIFI_NMPC_ROOT
# ament index of the packages (colcon --merge-install prefix made by `make bootstrap`)
export AMENT_PREFIX_PATH="$WIFI_NMPC_ROOT/.venv/ros_prefix${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
export RMW_IMPLEMENTATION="${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}"
# discovery stays on this machine (loopback), as the workplace requires
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
export ROS_LOG_DIR="${ROS_LOG_DIR:-$WIFI_NMPC_ROOT/.venv/ros_log}"
export MPLBACKEND="${MPLBACKEND:-Agg}"
export PYTHONUNBUFFERED=1
case ":$PATH:" in
  *":$WIFI_NMPC_ROOT/.venv/bin:"*) ;;
  *) export PATH="$WIFI_NMPC_ROOT/.venv/bin:$PATH" ;;
esac
