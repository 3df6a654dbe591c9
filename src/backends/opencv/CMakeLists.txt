# egoflow::opencv — macroblock fields from raw grey frames (coarse-to-fine SAD block matching),
# frames from video files and image sequences (cv::VideoCapture), and `--source frames` replay.
add_library(egoflow_opencv STATIC block_matcher.cpp frame_source.cpp replay_source.cpp i420_source.cpp)
target_link_libraries(egoflow_opencv PUBLIC egoflow_core egoflow_runtime opencv_core
                      PRIVATE opencv_imgproc opencv_videoio opencv_imgcodecs)
egoflow_private_flags(egoflow_opencv)
egoflow_register_component(opencv egoflow_opencv)
set(EGOFLOW_COMPONENTS ${EGOFLOW_COMPONENTS} PARENT_SCOPE)
