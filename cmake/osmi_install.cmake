# `cmake --install` and find_package(osmi): the runtime as a library for the robot's own build.
#
#   cmake --install build/release --prefix /opt/osmi          # or a cross build's staging prefix
#   # consumer CMakeLists.txt:
#   find_package(osmi 0.1 REQUIRED CONFIG)                      # CMAKE_PREFIX_PATH=/opt/osmi
#   target_link_libraries(robot_node PRIVATE osmi::runtime)
#
# Installed: the static libraries osmi_runtime and osmi_kernels (targets osmi::runtime and
# osmi::kernels), their public headers (osmi/*.h, osmi/kernels/*.h), the model schema
# (share/osmi/osmi_model.fbs), the tools osmi-convert and osmi, and lib/pkgconfig/osmi.pc. The public headers include
# neither FlatBuffers nor the generated schema header, so a consumer needs only a C++17
# compiler and pthreads (plus the CUDA runtime when built with OSMI_CUDA). The package is
# relocatable: every path in it is relative to the config file (tests/install checks that, and
# builds runtime/examples/robot_loop.cpp against an installed, moved copy).
include(GNUInstallDirs)
include(CMakePackageConfigHelpers)

set(OSMI_INSTALL_CMAKEDIR ${CMAKE_INSTALL_LIBDIR}/cmake/osmi)

set_target_properties(osmi_kernels PROPERTIES EXPORT_NAME kernels)
set_target_properties(osmi_runtime PROPERTIES EXPORT_NAME runtime)
install(TARGETS osmi_kernels osmi_runtime EXPORT osmiTargets
        ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
        INCLUDES DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(DIRECTORY ${PROJECT_SOURCE_DIR}/runtime/include/ ${PROJECT_SOURCE_DIR}/kernels/include/
        DESTINATION ${CMAKE_INSTALL_INCLUDEDIR} FILES_MATCHING PATTERN "*.h")
install(FILES ${PROJECT_SOURCE_DIR}/runtime/schema/osmi_model.fbs
        DESTINATION ${CMAKE_INSTALL_DATADIR}/osmi)
install(TARGETS osmi-convert RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
if(TARGET osmi)
  install(TARGETS osmi RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
endif()

install(EXPORT osmiTargets NAMESPACE osmi:: FILE osmiTargets.cmake DESTINATION ${OSMI_INSTALL_CMAKEDIR})
configure_package_config_file(${CMAKE_CURRENT_LIST_DIR}/osmiConfig.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/osmiConfig.cmake INSTALL_DESTINATION ${OSMI_INSTALL_CMAKEDIR})
# 0.x: a minor release may change the API (and the model file's packing ids), so only the same
# major.minor satisfies a request.
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/osmiConfigVersion.cmake
  COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/osmiConfig.cmake ${CMAKE_CURRENT_BINARY_DIR}/osmiConfigVersion.cmake
        DESTINATION ${OSMI_INSTALL_CMAKEDIR})

# pkg-config, for a robot's Makefile / Bazel / colcon-without-CMake build. Static libraries, so
# the dependencies go in Libs itself (the CUDA runtime too, when the build has the CUDA backend).
# Relative to the .pc's own directory (relocatable); an absolute libdir/includedir (e.g.
# -DCMAKE_INSTALL_LIBDIR=/usr/lib64) cannot be, so the file then names the install paths as given.
if(IS_ABSOLUTE "${CMAKE_INSTALL_LIBDIR}" OR IS_ABSOLUTE "${CMAKE_INSTALL_INCLUDEDIR}")
  set(OSMI_PC_PREFIX "${CMAKE_INSTALL_PREFIX}")
  set(OSMI_PC_LIBDIR "${CMAKE_INSTALL_FULL_LIBDIR}")
  set(OSMI_PC_INCLUDEDIR "${CMAKE_INSTALL_FULL_INCLUDEDIR}")
else()
  file(RELATIVE_PATH osmi_pc_up /p/${CMAKE_INSTALL_LIBDIR}/pkgconfig /p)
  set(OSMI_PC_PREFIX "\${pcfiledir}/${osmi_pc_up}")
  set(OSMI_PC_LIBDIR "\${prefix}/${CMAKE_INSTALL_LIBDIR}")
  set(OSMI_PC_INCLUDEDIR "\${prefix}/${CMAKE_INSTALL_INCLUDEDIR}")
endif()
set(OSMI_PC_EXTRA_LIBS "")
if(OSMI_CUDA)
  set(OSMI_PC_EXTRA_LIBS " -L${CUDAToolkit_LIBRARY_DIR} -lcudart_static -ldl -lrt")
endif()
configure_file(${CMAKE_CURRENT_LIST_DIR}/osmi.pc.in ${CMAKE_CURRENT_BINARY_DIR}/osmi.pc @ONLY)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/osmi.pc DESTINATION ${CMAKE_INSTALL_LIBDIR}/pkgconfig)
