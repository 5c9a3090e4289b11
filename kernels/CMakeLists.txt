# Pure compute: no I/O, no OpenCV, no FlatBuffers.
file(GLOB OSMI_KERNEL_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(osmi_kernels STATIC ${OSMI_KERNEL_SOURCES})
target_include_directories(osmi_kernels PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
