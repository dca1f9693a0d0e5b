cmake_minimum_required(VERSION 3.16)
project(ibrl_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/VehicleState.msg"
  "msg/LaneGeometry.msg"
  "msg/VehicleCommand.msg"
  "msg/Reward.msg"
  "msg/TrialResult.msg"
  "msg/Transition.msg"
  "msg/LearnerStats.msg"
  "msg/PlannerStats.msg"
  "msg/Road.msg"
  "msg/Tracking.msg"
  "msg/Traffic.msg"
  "msg/SupervisorEvent.msg"
  "srv/ResetTrial.srv"
  DEPENDENCIES std_msgs
)

# ROS 2 from PyPI wheels only: the wheels' exported CMake targets carry the include
# directories of the machine that built them (Python and numpy headers under /opt/python).
# On a full ROS 2 install this block finds nothing to rewrite and does nothing.
option(IBRL_FIX_WHEEL_INCLUDES "Rewrite build-machine include paths of pip-installed ROS wheels" ON)
if(IBRL_FIX_WHEEL_INCLUDES)
  find_package(Python3 REQUIRED COMPONENTS Interpreter Development.Module NumPy)
  get_property(_ibrl_targets DIRECTORY PROPERTY IMPORTED_TARGETS)
  foreach(_target IN LISTS _ibrl_targets)
    get_target_property(_dirs ${_target} INTERFACE_INCLUDE_DIRECTORIES)
    if(NOT _dirs)
      continue()
    endif()
    set(_fixed "")
    foreach(_dir IN LISTS _dirs)
      if(_dir MATCHES "^/opt/python/.*/include/python3" AND NOT EXISTS "${_dir}")
        set(_dir "${Python3_INCLUDE_DIRS}")
      elseif(_dir MATCHES "numpy/.*include$" AND NOT EXISTS "${_dir}")
        set(_dir "${Python3_NumPy_INCLUDE_DIRS}")
      endif()
      list(APPEND _fixed "${_dir}")
    endforeach()
    set_target_properties(${_target} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_fixed}")
  endforeach()
endif()

ament_export_dependencies(rosidl_default_runtime)
ament_package()
