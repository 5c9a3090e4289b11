# ---- lead: safetensors reader/writer (host side; also used by tests) ----
find_package(nlohmann_json REQUIRED)
add_library(osmi_safetensors STATIC ${CMAKE_CURRENT_SOURCE_DIR}/safetensors.cpp)
target_include_directories(osmi_safetensors PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
# Only status.h is needed from the runtime (header-only), so the reader builds on its own.
target_include_directories(osmi_safetensors PUBLIC ${PROJECT_SOURCE_DIR}/runtime/include)
target_link_libraries(osmi_safetensors PRIVATE nlohmann_json::nlohmann_json)
# ---- converter engineer: targets below ----
