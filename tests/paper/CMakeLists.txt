# Paper-size parity (480x640, 278M parameters, random weights): PyTorch writes a ~1.1 GB checkpoint
# and a golden into the test's temporary directory (removed afterwards, never committed), then
# osmi-convert + osmi run vs PyTorch (vertices <= 1e-4, mask IoU >= 0.999). Label `slow`: several
# minutes (checkpoint BN calibration at full size, plus the run on the scalar reference kernels) and
# ~4-5 GB of RAM; `ctest -L slow` runs it alone, `ctest -LE slow` skips it. It runs on one core
# (measured: 72 s at 99% of a CPU, 3.3 GB peak RSS), so it is not RUN_SERIAL: its high COST makes
# `ctest -j` start it first and run the rest of the suite beside it, instead of alone at the end
# (that serial tail was ~70 s of the host stage's 173 s).
execute_process(COMMAND ${OSMI_PYTHON} -c "import PIL" RESULT_VARIABLE OSMI_PAPER_PIL_RC OUTPUT_QUIET ERROR_QUIET)
if(NOT OSMI_HAVE_TORCH OR NOT OSMI_PAPER_PIL_RC EQUAL 0 OR NOT TARGET osmi_image)
  message(STATUS "osmi: no torch/PIL or no osmi run; paper parity test skipped")
  return()
endif()
add_test(NAME paper.parity
         COMMAND ${OSMI_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/test_paper_parity.py $<TARGET_FILE:osmi>
                 $<TARGET_FILE:osmi-convert> ${PROJECT_SOURCE_DIR}
                 --report ${CMAKE_CURRENT_BINARY_DIR}/paper_parity_report.json)
set_tests_properties(paper.parity PROPERTIES TIMEOUT 1800 LABELS slow COST 10000
                     ENVIRONMENT "OMP_NUM_THREADS=1;PYTHONDONTWRITEBYTECODE=1")
