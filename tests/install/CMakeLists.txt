# `cmake --install` + find_package(osmi) from a separate project (cmake/osmi_install.cmake).
# The consumer is built with this build's compiler, flags and toolchain, so the sanitizer and
# cross builds check their own installs (a cross build runs the installed binaries in its emulator).
list(JOIN CMAKE_CROSSCOMPILING_EMULATOR " " osmi_emu)
string(TOUPPER "${CMAKE_BUILD_TYPE}" osmi_cfg)
set(osmi_consumer_args -G "${CMAKE_GENERATOR}" -DCMAKE_BUILD_TYPE=${CMAKE_BUILD_TYPE}
    -DCMAKE_CXX_COMPILER=${CMAKE_CXX_COMPILER}
    "-DCMAKE_CXX_FLAGS=${CMAKE_CXX_FLAGS}" "-DCMAKE_CXX_FLAGS_${osmi_cfg}=${CMAKE_CXX_FLAGS_${osmi_cfg}}"
    "-DCMAKE_EXE_LINKER_FLAGS=${CMAKE_EXE_LINKER_FLAGS}")
if(CMAKE_TOOLCHAIN_FILE)
  list(APPEND osmi_consumer_args -DCMAKE_TOOLCHAIN_FILE=${CMAKE_TOOLCHAIN_FILE})
endif()
add_test(NAME install.find_package_consumer
         COMMAND env "OSMI_EMU=${osmi_emu}" "OSMI_CXX=${CMAKE_CXX_COMPILER}"
                 "OSMI_CXXFLAGS=${CMAKE_CXX_FLAGS} ${CMAKE_CXX_FLAGS_${osmi_cfg}}" "OSMI_LDFLAGS=${CMAKE_EXE_LINKER_FLAGS}" bash ${CMAKE_CURRENT_SOURCE_DIR}/install_consumer_test.sh
                 ${CMAKE_BINARY_DIR} ${CMAKE_CURRENT_BINARY_DIR}/work ${PROJECT_SOURCE_DIR} ${osmi_consumer_args})
set_tests_properties(install.find_package_consumer PROPERTIES
  PASS_REGULAR_EXPRESSION "frame 2: .* ms \\((met|MISSED)\\), first vertex.*install test: package at .* passed"
  TIMEOUT 300)
