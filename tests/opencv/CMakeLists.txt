egoflow_test(test_block_matcher SOURCES test_block_matcher.cpp LIBS egoflow::opencv opencv_imgproc)
egoflow_test(test_frame_sources SOURCES test_frame_sources.cpp LIBS egoflow::opencv egoflow_scoring opencv_imgproc opencv_imgcodecs opencv_videoio)
