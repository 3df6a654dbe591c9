# egoflow::pi — the Pi encoder's vectors live from raspivid -x / -pts pipes or FIFOs (no dependencies).
add_library(egoflow_pi STATIC raspivid.cpp)
target_link_libraries(egoflow_pi PUBLIC egoflow_runtime)
egoflow_private_flags(egoflow_pi)
egoflow_register_component(pi egoflow_pi)
set(EGOFLOW_COMPONENTS ${EGOFLOW_COMPONENTS} PARENT_SCOPE)
