# Host tools on top of the runtime: image I/O (OpenCV), .npy/.ply readers, the osmi CLI.
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs ximgproc)
find_package(nlohmann_json REQUIRED)

add_library(osmi_io STATIC io/npy.cpp io/image_io.cpp io/ply.cpp io/seg_provider.cpp)
target_include_directories(osmi_io PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(osmi_io PUBLIC osmi_runtime ${OpenCV_LIBS})
target_include_directories(osmi_io SYSTEM PUBLIC ${OpenCV_INCLUDE_DIRS})

add_executable(osmi cli/main.cpp cli/args.cpp cli/cmd_info.cpp cli/cmd_ot.cpp cli/cmd_run.cpp cli/cmd_bench.cpp cli/graph_stats.cpp)
target_include_directories(osmi PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(osmi PRIVATE osmi_io osmi_runtime nlohmann_json::nlohmann_json)

# The commit the binary was built from, for `osmi bench` reports.
execute_process(COMMAND git -C ${PROJECT_SOURCE_DIR} rev-parse --short=12 HEAD
                OUTPUT_VARIABLE OSMI_GIT_COMMIT OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
if(NOT OSMI_GIT_COMMIT)
  set(OSMI_GIT_COMMIT "unknown")
endif()
set_source_files_properties(cli/cmd_bench.cpp PROPERTIES COMPILE_DEFINITIONS OSMI_BUILD_COMMIT="${OSMI_GIT_COMMIT}")
