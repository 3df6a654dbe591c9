# egoflow::runtime — sources, sample streams, run_pipeline, sinks and the URI registry; the
# recording as pipeline sources. The backends that deliver motion (pi, ffmpeg, opencv) implement
# its interfaces; the live program and the tool run it.
find_package(Threads REQUIRED)
add_library(egoflow_runtime STATIC pipeline.cpp estimate_csv.cpp sink.cpp recording_sources.cpp options.cpp timecode.cpp)
target_link_libraries(egoflow_runtime PUBLIC egoflow_core egoflow_recorded Threads::Threads)
egoflow_private_flags(egoflow_runtime)
egoflow_register_component(runtime egoflow_runtime)
set(EGOFLOW_COMPONENTS ${EGOFLOW_COMPONENTS} PARENT_SCOPE)
