# egoflow::live — the sensor on the vehicle: device (or file stand-in) sources through the same
# pipeline as replay, CSV/UDP output, recording. Devices come from whichever backends are built.
add_library(egoflow_live STATIC config.cpp live.cpp)
target_link_libraries(egoflow_live PUBLIC egoflow_runtime PRIVATE egoflow_pi Threads::Threads)
foreach(_c i2c serial gpio mavlink)
  if(TARGET egoflow_${_c})
    string(TOUPPER ${_c} _C)
    target_link_libraries(egoflow_live PRIVATE egoflow_${_c})
    target_compile_definitions(egoflow_live PRIVATE EGOFLOW_LIVE_HAVE_${_C})
  endif()
endforeach()
egoflow_private_flags(egoflow_live)
egoflow_register_component(live egoflow_live)
set(EGOFLOW_COMPONENTS ${EGOFLOW_COMPONENTS} PARENT_SCOPE)
