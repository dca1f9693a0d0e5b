# Source this file (bash/zsh) to use the workspace: `source scripts/env.sh`.
# Activates .venv, overlays the colcon install (like `source install/setup.bash`) and
# isolates ROS 2 traffic to this machine. Safe to source more than once.
_ibrl_root="$(cd "$(dirname "${BASH_SOURCE[0]:-$0}")/.." && pwd)"
export VIRTUAL_ENV="$_ibrl_root/.venv"
case ":$PATH:" in *":$VIRTUAL_ENV/bin:"*) ;; *) export PATH="$VIRTUAL_ENV/bin:$PATH" ;; esac
if [ -f "$VIRTUAL_ENV/local_setup.sh" ]; then
  # colcon's script reads unset variables: tolerate them even when the caller runs `set -u`
  case $- in *u*) _ibrl_nounset=1; set +u ;; *) _ibrl_nounset= ;; esac
  COLCON_CURRENT_PREFIX="$VIRTUAL_ENV" . "$VIRTUAL_ENV/local_setup.sh"
  [ -n "$_ibrl_nounset" ] && set -u
  unset _ibrl_nounset
fi
# `ibrl` (the project's CLI) on PATH; ros2-run-style executables stay in lib/<pkg>/.
case ":$PATH:" in *":$VIRTUAL_ENV/lib/ibrl_controller:"*) ;; *) export PATH="$VIRTUAL_ENV/lib/ibrl_controller:$PATH" ;; esac
export AMENT_PREFIX_PATH="${AMENT_PREFIX_PATH:-$VIRTUAL_ENV}"
# DDS stays on this machine: a Fast DDS profile binds every socket to 127.0.0.1 (shared memory
# stays on); ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST would not, it only limits discovery.
# IBRL_DDS_NETWORK=1 before sourcing: the middleware's defaults, for multi-machine use.
if [ "${IBRL_DDS_NETWORK:-0}" = "1" ]; then
  export ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET
else
  export FASTDDS_DEFAULT_PROFILES_FILE="${FASTDDS_DEFAULT_PROFILES_FILE:-$_ibrl_root/src/ibrl_controller/ibrl_controller/fastdds_loopback.xml}"
  export ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT
fi
# ROS_DOMAIN_ID is left as the user set it: `ibrl run` / `demo` use an exported one and pick a
# free one (and print it) when none is set; tests always pick their own.
export ROS_LOG_DIR="${ROS_LOG_DIR:-$_ibrl_root/build/ros_log}"
export RCUTILS_COLORIZED_OUTPUT="${RCUTILS_COLORIZED_OUTPUT:-0}"
unset _ibrl_root
