# 3.21: the IMPORTED_TARGETS directory property used below.
cmake_minimum_required(VERSION 3.21)
project(ftop_msgs)

if(NOT CMAKE_C_STANDARD)
  set(CMAKE_C_STANDARD 99)
endif()
if(NOT CMAKE_CXX_STANDARD)
  set(CMAKE_CXX_STANDARD 17)
endif()

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(builtin_interfaces REQUIRED)

# One line per interface file: adding a message is adding its path here.
set(ftop_msgs_interfaces
  "msg/PointOfInterest.msg"
  "msg/PoiArray.msg"
  "msg/TrajectorySegment.msg"
  "msg/Trajectory.msg"
  "msg/PlannerStatus.msg"
  "msg/VehicleLimits.msg"
  "msg/PoiMeasurement.msg"
  "msg/PoiEstimate.msg"
  "msg/PoiEstimateArray.msg"
  "msg/PoiValues.msg"
  "msg/TrackerState.msg"
  "msg/TrackingError.msg"
  "msg/KeepOutZone.msg"
  "msg/Zones.msg"
)

rosidl_generate_interfaces(${PROJECT_NAME}
  ${ftop_msgs_interfaces}
  DEPENDENCIES builtin_interfaces std_msgs geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)

# Work-around for the ROS 2 wheels on PyPI: their exported `<pkg>__rosidl_generator_py`
# targets list the wheel build host's Python include directories (/opt/python/cpXY-cpXY/...),
# which do not exist here and make CMake's generate step fail. Replace them by this
# interpreter's include directories. Targets whose directories exist (a normal ROS install) are
# left untouched, so this is a no-op under colcon with /opt/ros/jazzy.
get_directory_property(_ftop_imported_targets IMPORTED_TARGETS)
foreach(_target IN LISTS _ftop_imported_targets)
  if(NOT _target MATCHES "__rosidl_generator_py$")
    continue()
  endif()
  get_target_property(_dirs ${_target} INTERFACE_INCLUDE_DIRECTORIES)
  if(NOT _dirs)
    continue()
  endif()
  set(_missing FALSE)
  foreach(_dir IN LISTS _dirs)
    if(NOT IS_DIRECTORY "${_dir}")
      set(_missing TRUE)
    endif()
  endforeach()
  if(_missing)
    if(NOT Python3_INCLUDE_DIRS OR NOT Python3_NumPy_INCLUDE_DIRS)
      find_package(Python3 REQUIRED COMPONENTS Interpreter Development NumPy)
    endif()
    set_target_properties(${_target} PROPERTIES
      INTERFACE_INCLUDE_DIRECTORIES "${Python3_INCLUDE_DIRS};${Python3_NumPy_INCLUDE_DIRS}")
  endif()
endforeach()

ament_package()
