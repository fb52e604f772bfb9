cmake_minimum_required(VERSION 3.8)
project(cyclist_state_msgs)

# With the pip ROS wheels there is no /opt/ros: point CMake and the ament index at the Python
# environment that holds them. On a real Jazzy install these are no-ops next to the sourced setup.
find_package(Python3 REQUIRED COMPONENTS Interpreter Development NumPy)
execute_process(COMMAND "${Python3_EXECUTABLE}" -c "import sys; print(sys.prefix)"
  OUTPUT_VARIABLE _env_prefix OUTPUT_STRIP_TRAILING_WHITESPACE)
list(APPEND CMAKE_PREFIX_PATH "${_env_prefix}")
if("$ENV{AMENT_PREFIX_PATH}" STREQUAL "")
  set(ENV{AMENT_PREFIX_PATH} "${_env_prefix}")
endif()

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/WheelDetection.msg"
  "msg/WheelDetectionArray.msg"
  "msg/WheelEllipse.msg"
  "msg/WheelEllipseArray.msg"
  "msg/CyclistState.msg"
  "msg/CyclistStateArray.msg"
  "msg/CollisionWarning.msg"
  "msg/CollisionWarningArray.msg"
  DEPENDENCIES std_msgs geometry_msgs
)

# The pip wheels' exported *__rosidl_generator_py targets carry the include paths of the
# manylinux image that built them (/opt/python/...); point them at this interpreter instead.
get_directory_property(_imported IMPORTED_TARGETS)
foreach(_t IN LISTS _imported)
  get_target_property(_inc ${_t} INTERFACE_INCLUDE_DIRECTORIES)
  if(_inc AND "${_inc}" MATCHES "/opt/python/")
    set_target_properties(${_t} PROPERTIES
      INTERFACE_INCLUDE_DIRECTORIES "${Python3_INCLUDE_DIRS};${Python3_NumPy_INCLUDE_DIRS}")
  endif()
endforeach()

ament_export_dependencies(rosidl_default_runtime)
ament_package()
