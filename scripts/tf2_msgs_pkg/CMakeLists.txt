# Minimal tf2_msgs (TFMessage only) for regtr_ros, built by scripts/build_tf2_msgs.sh against the
# ROS 2 Jazzy generator wheels from PyPI.
cmake_minimum_required(VERSION 3.21)
project(tf2_msgs C CXX)

# The PyPI wheels put every ROS library in <venv>/lib and rely on LD_LIBRARY_PATH (set by
# ros_wheels_bootstrapper at interpreter start) to find them. Our libraries live in our own install
# prefix instead, so they find each other through RUNPATH: $ORIGIN for lib/, and lib/ seen from the
# Python extensions in lib/pythonX.Y/site-packages/tf2_msgs/.
set(CMAKE_INSTALL_RPATH "$ORIGIN;$ORIGIN/../../..")

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(geometry_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TFMessage.msg"
  DEPENDENCIES geometry_msgs
)

# rosidl_typesupport_c looks up the typesupport libraries of this package at run time with
# dlopen("libtf2_msgs__rosidl_typesupport_<impl>.so"), i.e. through LD_LIBRARY_PATH only, which
# does not contain our prefix. Making them DT_NEEDED of the dispatch library loads them (through the
# RUNPATH above) together with it, and dlopen then returns the already loaded library by its SONAME.
foreach(_impl rosidl_typesupport_fastrtps_c rosidl_typesupport_introspection_c)
  if(TARGET ${PROJECT_NAME}__${_impl})
    target_link_libraries(${PROJECT_NAME}__rosidl_typesupport_c PRIVATE ${PROJECT_NAME}__${_impl})
  endif()
endforeach()
foreach(_impl rosidl_typesupport_fastrtps_cpp rosidl_typesupport_introspection_cpp)
  if(TARGET ${PROJECT_NAME}__${_impl})
    target_link_libraries(${PROJECT_NAME}__rosidl_typesupport_cpp PRIVATE ${PROJECT_NAME}__${_impl})
  endif()
endforeach()
target_link_options(${PROJECT_NAME}__rosidl_typesupport_c PRIVATE "LINKER:--no-as-needed")
target_link_options(${PROJECT_NAME}__rosidl_typesupport_cpp PRIVATE "LINKER:--no-as-needed")

# The targets that the PyPI wheels export name include folders of the machine they were built on
# (/opt/python/cp311-cp311/include/python3.11 and its numpy headers in the manylinux image, on
# geometry_msgs::geometry_msgs__rosidl_generator_py and the like); CMake refuses missing ones. Drop them:
# our own targets get this interpreter's Python and NumPy headers from rosidl_generator_py itself.
get_property(_imported DIRECTORY PROPERTY IMPORTED_TARGETS)
foreach(_target IN LISTS _imported)
  get_target_property(_dirs ${_target} INTERFACE_INCLUDE_DIRECTORIES)
  if(NOT _dirs)
    continue()
  endif()
  set(_kept "")
  foreach(_dir IN LISTS _dirs)
    if(_dir MATCHES "^\\$<" OR EXISTS "${_dir}")
      list(APPEND _kept "${_dir}")
    else()
      message(STATUS "tf2_msgs: dropping missing include folder ${_dir} of ${_target}")
    endif()
  endforeach()
  set_target_properties(${_target} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_kept}")
endforeach()

ament_export_dependencies(rosidl_default_runtime)
ament_package()
