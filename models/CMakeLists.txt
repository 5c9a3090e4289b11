# OSMI-3D graph description in C++ (config, canonical weights, graph builder): host side, used by
# osmi-convert and its tests. The PyTorch reference lives beside it in models/*.py.
find_package(nlohmann_json REQUIRED)
add_library(osmi_graph STATIC
  ${CMAKE_CURRENT_SOURCE_DIR}/graph/config.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/graph/ir.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/graph/weight_spec.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/graph/osmi3d_graph.cpp)
target_include_directories(osmi_graph PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}
                                              ${PROJECT_SOURCE_DIR}/runtime/include)
# osmi_kernels: the graph sizes transformer scratch tensors with the kernels' *_scratch_floats.
target_link_libraries(osmi_graph PUBLIC osmi_kernels PRIVATE nlohmann_json::nlohmann_json)
