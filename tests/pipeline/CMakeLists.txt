egoflow_test(test_pipeline SOURCES test_pipeline.cpp LIBS egoflow::runtime egoflow_scoring)
egoflow_test(test_pipeline_allocation SOURCES test_pipeline_allocation.cpp)
egoflow_test(test_recording SOURCES test_recording.cpp LIBS egoflow::runtime egoflow_scoring)
