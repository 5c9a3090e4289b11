# Model file, arena, executor, session. Depends on kernels and FlatBuffers only (cross-compiles).
set(OSMI_SCHEMA ${CMAKE_CURRENT_SOURCE_DIR}/schema/osmi_model.fbs)
set(OSMI_SCHEMA_DIR ${CMAKE_CURRENT_BINARY_DIR}/generated/osmi)
set(OSMI_SCHEMA_HEADER ${OSMI_SCHEMA_DIR}/osmi_model_generated.h)
find_program(OSMI_FLATC flatc REQUIRED)
add_custom_command(
  OUTPUT ${OSMI_SCHEMA_HEADER}
  COMMAND ${CMAKE_COMMAND} -E make_directory ${OSMI_SCHEMA_DIR}
  COMMAND ${OSMI_FLATC} --cpp --scoped-enums -o ${OSMI_SCHEMA_DIR} ${OSMI_SCHEMA}
  DEPENDS ${OSMI_SCHEMA}
  COMMENT "flatc: generating osmi_model_generated.h")
add_custom_target(osmi_schema DEPENDS ${OSMI_SCHEMA_HEADER})

file(GLOB OSMI_RUNTIME_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(osmi_runtime STATIC ${OSMI_RUNTIME_SOURCES} ${OSMI_SCHEMA_HEADER})
add_dependencies(osmi_runtime osmi_schema)
# The generated schema header and FlatBuffers stay build-tree only: no public header includes
# them (the converter and tests in this tree do), so an installed osmi::runtime needs neither.
target_include_directories(osmi_runtime
  PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
         $<BUILD_INTERFACE:${CMAKE_CURRENT_BINARY_DIR}/generated>
  PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(osmi_runtime PUBLIC osmi_kernels $<BUILD_INTERFACE:osmi_flatbuffers>)
add_library(osmi::runtime ALIAS osmi_runtime)

# CUDA backend (docs/cuda.md): only with -DOSMI_CUDA=ON; src/cuda is outside the glob above.
if(OSMI_CUDA)
  target_sources(osmi_runtime PRIVATE
    src/cuda/cuda_plan.cpp src/cuda/cuda_backend.cpp
    src/cuda/gemm.cu src/cuda/attention.cu src/cuda/norm.cu src/cuda/elementwise.cu
    src/cuda/sinkhorn.cu)
  target_compile_definitions(osmi_runtime PUBLIC OSMI_HAVE_CUDA=1)
  # Static cudart: the binaries need only the driver (libcuda) on the target machine.
  target_link_libraries(osmi_runtime PUBLIC CUDA::cudart_static)
  # No relocatable device code: every kernel is launched from its own .cu file.
  set_target_properties(osmi_runtime PROPERTIES CUDA_SEPARABLE_COMPILATION OFF)
endif()

# Library usage example (issue 3): load once, run per frame from memory.
add_executable(osmi_example_robot_loop ${CMAKE_CURRENT_SOURCE_DIR}/examples/robot_loop.cpp)
target_link_libraries(osmi_example_robot_loop PRIVATE osmi_runtime)
