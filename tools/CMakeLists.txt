# Tools on top of the runtime: the osmi CLI, .npy/.ply readers and (with OpenCV) image I/O.
# Without OpenCV (e.g. a cross build with no target OpenCV) `osmi info|ot|bench` still build, so
# a robot can benchmark on board; `osmi run` then says it needs an OpenCV build.
find_package(nlohmann_json REQUIRED)
find_package(OpenCV QUIET COMPONENTS core imgproc imgcodecs ximgproc)

add_library(osmi_io STATIC io/npy.cpp io/ply.cpp io/dataset.cpp)
target_include_directories(osmi_io PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(osmi_io PUBLIC osmi_runtime PRIVATE nlohmann_json::nlohmann_json)

set(osmi_cli_sources cli/main.cpp cli/args.cpp cli/cmd_info.cpp cli/cmd_ot.cpp cli/cmd_bench.cpp cli/host_floors.cpp cli/graph_stats.cpp)
if(OpenCV_FOUND)
  add_library(osmi_image STATIC io/image_io.cpp io/seg_provider.cpp)
  target_include_directories(osmi_image PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
  target_include_directories(osmi_image SYSTEM PUBLIC ${OpenCV_INCLUDE_DIRS})
  target_link_libraries(osmi_image PUBLIC osmi_io ${OpenCV_LIBS})
  list(APPEND osmi_cli_sources cli/cmd_run.cpp cli/cmd_eval.cpp cli/frame_source.cpp)
else()
  message(STATUS "osmi: OpenCV not found: `osmi run` and `osmi eval` are built without image support")
  list(APPEND osmi_cli_sources cli/cmd_run_unavailable.cpp cli/cmd_eval_unavailable.cpp)
endif()

add_executable(osmi ${osmi_cli_sources})
target_include_directories(osmi PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(osmi PRIVATE osmi_io osmi_runtime nlohmann_json::nlohmann_json)
if(OpenCV_FOUND)
  target_link_libraries(osmi PRIVATE osmi_image)
endif()

# The commit the binary was built from, for `osmi bench` reports: re-read at every build (a
# configure-time value goes stale with each new commit), see write_build_commit.cmake.
set(osmi_commit_header ${CMAKE_CURRENT_BINARY_DIR}/generated/osmi_build_commit.h)
add_custom_target(osmi_build_commit
                  COMMAND ${CMAKE_COMMAND} -DSRC=${PROJECT_SOURCE_DIR} -DOUT=${osmi_commit_header}
                          -P ${CMAKE_CURRENT_SOURCE_DIR}/write_build_commit.cmake
                  BYPRODUCTS ${osmi_commit_header} VERBATIM)
add_dependencies(osmi osmi_build_commit)
target_include_directories(osmi PRIVATE ${CMAKE_CURRENT_BINARY_DIR}/generated)
