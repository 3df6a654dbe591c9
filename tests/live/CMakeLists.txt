egoflow_test(test_live SOURCES test_live.cpp LIBS egoflow_live egoflow_recorded)
target_compile_definitions(test_live PRIVATE EGOFLOW_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
