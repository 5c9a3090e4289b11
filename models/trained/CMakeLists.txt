# The shipped, trained demo model (issue 6) is converted by the build, so a build tree always holds
# a .osmi made by its own converter from the committed checkpoints: <build>/models/trained/demo.osmi
# and demo_l1only.osmi. Host builds only: a cross build's converter would have to run under the
# emulator, and the robot can convert on board with its own osmi-convert.
if(NOT CMAKE_CROSSCOMPILING)
  set(_osmi_trained_models "")
  foreach(_name demo demo_l1only)
    set(_src ${CMAKE_CURRENT_SOURCE_DIR}/${_name}.safetensors)
    set(_dst ${CMAKE_CURRENT_BINARY_DIR}/${_name}.osmi)
    add_custom_command(
      OUTPUT ${_dst}
      COMMAND osmi-convert --weights ${_src} -o ${_dst}
      DEPENDS osmi-convert ${_src}
      COMMENT "Converting the trained ${_name} checkpoint to ${_name}.osmi"
      VERBATIM)
    list(APPEND _osmi_trained_models ${_dst})
  endforeach()
  add_custom_target(osmi_trained_models ALL DEPENDS ${_osmi_trained_models})
endif()
