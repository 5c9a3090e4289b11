# Spec §15 ablation models (i) use_vci=false, (ii) use_ova=false, (iii) use_seg=false (d_sbae = C3) at
# the demo config: a random checkpoint + golden written at test time by the PyTorch reference, then
# osmi-convert + osmi run without the dropped input, vs PyTorch (vertices <= 1e-4, mask IoU >= 0.999).
execute_process(COMMAND ${OSMI_PYTHON} -c "import PIL" RESULT_VARIABLE OSMI_AB_PIL_RC OUTPUT_QUIET ERROR_QUIET)
if(NOT OSMI_HAVE_TORCH OR NOT OSMI_AB_PIL_RC EQUAL 0 OR NOT TARGET osmi_image)
  message(STATUS "osmi: no torch/PIL or no osmi run; ablation demo tests skipped")
  return()
endif()
foreach(variant vci ova seg)
  add_test(NAME ablation.demo_no_${variant}
           COMMAND ${OSMI_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/test_ablation_demo.py $<TARGET_FILE:osmi>
                   $<TARGET_FILE:osmi-convert> ${PROJECT_SOURCE_DIR} --variant ${variant})
  set_tests_properties(ablation.demo_no_${variant} PROPERTIES TIMEOUT 600
                       ENVIRONMENT "OMP_NUM_THREADS=1;PYTHONDONTWRITEBYTECODE=1")
endforeach()
