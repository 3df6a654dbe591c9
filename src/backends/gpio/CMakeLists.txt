# egoflow::gpio — the HRLV-EZ4's pulse width (both-edge events) and trigger through libgpiod v1.
add_library(egoflow_gpio STATIC pulse_width.cpp gpiod_lines.cpp)
target_link_libraries(egoflow_gpio PUBLIC egoflow_core PRIVATE PkgConfig::EGOFLOW_GPIOD)
egoflow_private_flags(egoflow_gpio)
egoflow_register_component(gpio egoflow_gpio)
set(EGOFLOW_COMPONENTS ${EGOFLOW_COMPONENTS} PARENT_SCOPE)
