# ---- lead: safetensors reader/writer (host side; also used by tests) ----
find_package(nlohmann_json REQUIRED)
add_library(osmi_safetensors STATIC ${CMAKE_CURRENT_SOURCE_DIR}/safetensors.cpp)
target_include_directories(osmi_safetensors PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
# Only status.h is needed from the runtime (header-only), so the reader builds on its own.
target_include_directories(osmi_safetensors PUBLIC ${PROJECT_SOURCE_DIR}/runtime/include)
target_link_libraries(osmi_safetensors PRIVATE nlohmann_json::nlohmann_json)
# graph/json_strict.h (header-only strict JSON, shared with the config parser).
target_include_directories(osmi_safetensors PRIVATE ${PROJECT_SOURCE_DIR}/models)
# ---- converter engineer: targets below ----

# osmi-convert: checkpoint checks, Darknet loader, memory planner and .osmi writer, as a library
# (for tests) plus the CLI.
add_library(osmi_converter STATIC
  ${CMAKE_CURRENT_SOURCE_DIR}/arena_planner.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/checkpoint.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/convert.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/darknet_weights.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/model_writer.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/weight_packing.cpp)
target_include_directories(osmi_converter PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
# osmi_runtime provides the generated schema header, format.h and write_container.
target_link_libraries(osmi_converter PUBLIC osmi_graph osmi_safetensors osmi_runtime)
add_dependencies(osmi_converter osmi_schema)
add_executable(osmi-convert ${CMAKE_CURRENT_SOURCE_DIR}/main.cpp)
target_link_libraries(osmi-convert PRIVATE osmi_converter)
