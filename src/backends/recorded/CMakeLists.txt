# egoflow::recorded — the recording format: readers and writers, no dependencies beyond the core.
# The recording as pipeline sources (and `replay`) is egoflow::runtime.
add_library(egoflow_recorded STATIC recording.cpp)
target_link_libraries(egoflow_recorded PUBLIC egoflow_core)
egoflow_private_flags(egoflow_recorded)
egoflow_register_component(recorded egoflow_recorded)
set(EGOFLOW_COMPONENTS ${EGOFLOW_COMPONENTS} PARENT_SCOPE)
