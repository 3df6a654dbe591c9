# egoflow::mavlink — MAVLink 2 framing written here (no MAVLink library is packaged for Debian),
# the estimate as an autopilot's flow/velocity/distance messages (a runtime sink), the links, and
# message signing (SHA-256 from GNU Nettle).
add_library(egoflow_mavlink STATIC protocol.cpp signing.cpp link.cpp sink.cpp connection.cpp)
target_link_libraries(egoflow_mavlink PUBLIC egoflow_runtime PRIVATE PkgConfig::EGOFLOW_NETTLE)
egoflow_private_flags(egoflow_mavlink)
egoflow_register_component(mavlink egoflow_mavlink)
set(EGOFLOW_COMPONENTS ${EGOFLOW_COMPONENTS} PARENT_SCOPE)
