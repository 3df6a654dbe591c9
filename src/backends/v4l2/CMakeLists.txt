# egoflow::v4l2 — camera frames through V4L2 memory-mapped streaming (Linux UAPI headers only).
add_library(egoflow_v4l2 STATIC capture.cpp)
target_link_libraries(egoflow_v4l2 PUBLIC egoflow_core)
egoflow_private_flags(egoflow_v4l2)
egoflow_register_component(v4l2 egoflow_v4l2)
set(EGOFLOW_COMPONENTS ${EGOFLOW_COMPONENTS} PARENT_SCOPE)
