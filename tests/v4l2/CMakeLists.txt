egoflow_test(test_v4l2_capture SOURCES test_capture.cpp LIBS egoflow::v4l2)
