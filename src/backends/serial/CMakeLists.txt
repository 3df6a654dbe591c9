# egoflow::serial — the HRLV-EZ4 range finder's serial output (termios; no dependencies).
add_library(egoflow_serial STATIC hrlv_serial.cpp)
target_link_libraries(egoflow_serial PUBLIC egoflow_core)
egoflow_private_flags(egoflow_serial)
egoflow_register_component(serial egoflow_serial)
set(EGOFLOW_COMPONENTS ${EGOFLOW_COMPONENTS} PARENT_SCOPE)
