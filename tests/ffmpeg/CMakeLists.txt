egoflow_test(test_h264_vectors SOURCES test_h264_vectors.cpp LIBS egoflow::ffmpeg egoflow_scoring PkgConfig::EGOFLOW_FFMPEG)
egoflow_test(test_live_encoder SOURCES test_live_encoder.cpp LIBS egoflow::ffmpeg PkgConfig::EGOFLOW_FFMPEG)
