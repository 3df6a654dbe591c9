# egoflow::recorded — the recording format: readers, writers, replay and scoring. No dependencies
# beyond the core; this is the recorded twin of every live source.
add_library(egoflow_recorded STATIC recording.cpp replay.cpp)
target_link_libraries(egoflow_recorded PUBLIC egoflow_core)
egoflow_private_flags(egoflow_recorded)
egoflow_register_component(recorded egoflow_recorded)
set(EGOFLOW_COMPONENTS ${EGOFLOW_COMPONENTS} PARENT_SCOPE)
