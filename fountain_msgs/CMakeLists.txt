cmake_minimum_required(VERSION 3.16)
project(fountain_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(builtin_interfaces REQUIRED)

# Trap of the PyPI-built ROS wheels: imported generator targets list, in
# INTERFACE_INCLUDE_DIRECTORIES, a Python include folder of the machine that built the wheels.
# CMake refuses a path that does not exist; drop such entries and add this machine's Python headers.
# Harmless on a regular ROS install, where every listed folder exists.
find_package(Python3 REQUIRED COMPONENTS Interpreter Development.Module)
function(fountain_msgs_fix_includes)
  foreach(pkg std_msgs builtin_interfaces service_msgs)
    foreach(suffix rosidl_generator_py rosidl_generator_c rosidl_typesupport_c rosidl_typesupport_fastrtps_c
                   rosidl_typesupport_introspection_c)
      set(tgt "${pkg}::${pkg}__${suffix}")
      if(TARGET ${tgt})
        get_target_property(dirs ${tgt} INTERFACE_INCLUDE_DIRECTORIES)
        if(dirs)
          set(kept "")
          foreach(d IN LISTS dirs)
            if(d MATCHES "^\\$<" OR EXISTS "${d}")
              list(APPEND kept "${d}")
            endif()
          endforeach()
          list(APPEND kept ${Python3_INCLUDE_DIRS})
          list(REMOVE_DUPLICATES kept)
          set_target_properties(${tgt} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${kept}")
        endif()
      endif()
    endforeach()
  endforeach()
endfunction()
find_package(service_msgs QUIET)
fountain_msgs_fix_includes()

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/SimStats.msg"
  "srv/LoadScene.srv"
  DEPENDENCIES std_msgs builtin_interfaces
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
