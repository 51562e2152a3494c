cmake_minimum_required(VERSION 3.16)
project(tf2_msgs)

# Only tf2_msgs/msg/TFMessage (upstream's definition, so its RIHS01 type hash is upstream's).
# Built against the rosidl toolchain of the venv; interfaces/build.sh installs it into the venv.

find_package(ament_cmake REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(rosidl_default_generators REQUIRED)

# The PyPI wheels' exported <pkg>__rosidl_generator_py targets name the include folders of the
# machine that built them (/opt/python/cp311-cp311/...), which CMake refuses as missing; our own
# Python and NumPy include folders come from rosidl_generator_py's find_package(Python3), so the
# missing ones are only dropped.
get_property(_imported DIRECTORY PROPERTY IMPORTED_TARGETS)
foreach(_target IN LISTS _imported)
  if(_target MATCHES "__rosidl_generator_py$")
    get_target_property(_dirs ${_target} INTERFACE_INCLUDE_DIRECTORIES)
    if(_dirs)
      set(_kept "")
      foreach(_dir IN LISTS _dirs)
        if(_dir MATCHES "^\\$<" OR EXISTS "${_dir}")
          list(APPEND _kept "${_dir}")
        endif()
      endforeach()
      set_target_properties(${_target} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_kept}")
    endif()
  endif()
endforeach()

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TFMessage.msg"
  DEPENDENCIES geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
