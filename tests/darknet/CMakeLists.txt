# Darknet .weights (spec §7) against OpenCV's own Darknet importer (cv::dnn::readNetFromDarknet) and
# through osmi-convert --darknet-img/--darknet-seg + osmi run against the PyTorch reference. Needs
# OpenCV's dnn module (the helper binary) and, for the test itself, Debian's python3 with torch + PIL.
find_package(OpenCV QUIET COMPONENTS core dnn)
if(NOT OpenCV_FOUND OR NOT TARGET osmi_io)
  message(STATUS "osmi: OpenCV dnn not found; darknet_vs_opencv tests skipped")
  return()
endif()
add_executable(opencv_darknet_features opencv_darknet_features.cpp)
target_include_directories(opencv_darknet_features SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
target_link_libraries(opencv_darknet_features PRIVATE osmi_io ${OpenCV_LIBS})

execute_process(COMMAND ${OSMI_PYTHON} -c "import PIL" RESULT_VARIABLE OSMI_DN_PIL_RC OUTPUT_QUIET ERROR_QUIET)
if(NOT OSMI_HAVE_TORCH OR NOT OSMI_DN_PIL_RC EQUAL 0 OR NOT TARGET osmi_image)
  message(STATUS "osmi: no torch/PIL or no osmi run; darknet_vs_opencv tests skipped")
  return()
endif()
# tiny (w0 = 1, 64x64) and demo (w0 = 4, 128x128) widths at Darknet-53's depth (blocks 1/2/8/8/4, so
# the .weights file holds all 52 backbone convs and the taps are darknet layers 36, 61, 74), plus the
# plain demo config (blocks 1/1/1/1/1, 16 backbone convs).
foreach(config tiny demo)
  add_test(NAME darknet.vs_opencv_${config}_depth53
           COMMAND ${OSMI_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/test_darknet_opencv.py $<TARGET_FILE:osmi>
                   $<TARGET_FILE:osmi-convert> $<TARGET_FILE:opencv_darknet_features> ${PROJECT_SOURCE_DIR}
                   --config ${config} --set "blocks=[1,2,8,8,4]" --set neck_blocks=2)
  set_tests_properties(darknet.vs_opencv_${config}_depth53 PROPERTIES TIMEOUT 600
                       ENVIRONMENT "OMP_NUM_THREADS=1;PYTHONDONTWRITEBYTECODE=1")
endforeach()
foreach(config demo)
  add_test(NAME darknet.vs_opencv_${config}
           COMMAND ${OSMI_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/test_darknet_opencv.py $<TARGET_FILE:osmi>
                   $<TARGET_FILE:osmi-convert> $<TARGET_FILE:opencv_darknet_features> ${PROJECT_SOURCE_DIR}
                   --config ${config})
  set_tests_properties(darknet.vs_opencv_${config} PROPERTIES TIMEOUT 600
                       ENVIRONMENT "OMP_NUM_THREADS=1;PYTHONDONTWRITEBYTECODE=1")
endforeach()
