# egoflow::recorded — the recording format: readers and writers; yaml-cpp reads camera.yaml.
# The recording as pipeline sources (and `replay`) is egoflow::runtime.
find_package(yaml-cpp REQUIRED)
add_library(egoflow_recorded STATIC recording.cpp)
target_link_libraries(egoflow_recorded PUBLIC egoflow_core PRIVATE yaml-cpp)
egoflow_private_flags(egoflow_recorded)
egoflow_register_component(recorded egoflow_recorded)
set(EGOFLOW_COMPONENTS ${EGOFLOW_COMPONENTS} PARENT_SCOPE)
