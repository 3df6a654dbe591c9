# egoflow::ffmpeg — motion vectors from H.264 streams through libavcodec's vector export.
add_library(egoflow_ffmpeg STATIC h264_vectors.cpp replay_source.cpp rpicam_source.cpp live_encoder.cpp encoding_source.cpp)
target_link_libraries(egoflow_ffmpeg PUBLIC egoflow_core egoflow_runtime PRIVATE PkgConfig::EGOFLOW_FFMPEG)
egoflow_private_flags(egoflow_ffmpeg)
egoflow_register_component(ffmpeg egoflow_ffmpeg)
set(EGOFLOW_COMPONENTS ${EGOFLOW_COMPONENTS} PARENT_SCOPE)
