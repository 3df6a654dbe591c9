egoflow_test(test_runtime SOURCES test_runtime.cpp LIBS egoflow::runtime)
