# egoflow::i2c — the L3GD20H gyroscope over Linux i2c-dev (UAPI headers only).
add_library(egoflow_i2c STATIC l3gd20h.cpp)
target_link_libraries(egoflow_i2c PUBLIC egoflow_core)
egoflow_private_flags(egoflow_i2c)
egoflow_register_component(i2c egoflow_i2c)
set(EGOFLOW_COMPONENTS ${EGOFLOW_COMPONENTS} PARENT_SCOPE)
