# libFuzzer targets (issue 8). Configure with clang and -DOSMI_FUZZ=ON (preset `fuzz`); each
# target links the code under test built with -fsanitize=fuzzer-no-link,address,undefined.
# scripts/fuzz.sh runs every target for a bounded time on its seed corpus (fuzz/corpus/<target>).
foreach(t fuzz_model_loader fuzz_safetensors fuzz_darknet fuzz_npy fuzz_ply)
  add_executable(${t} ${t}.cpp)
  target_link_options(${t} PRIVATE -fsanitize=fuzzer)
endforeach()
target_link_libraries(fuzz_model_loader PRIVATE osmi_runtime)
target_link_libraries(fuzz_safetensors PRIVATE osmi_safetensors)
target_link_libraries(fuzz_darknet PRIVATE osmi_converter)
target_link_libraries(fuzz_npy PRIVATE osmi_io)
target_link_libraries(fuzz_ply PRIVATE osmi_io)
