# Scoring against truth.csv: the tool's replay table, the tests and the Python module use it; not
# part of the installed library (a vehicle has no truth to score against).
add_library(egoflow_scoring STATIC scoring.cpp)
target_include_directories(egoflow_scoring PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(egoflow_scoring PUBLIC egoflow_recorded PRIVATE egoflow_warnings)
set_target_properties(egoflow_scoring PROPERTIES POSITION_INDEPENDENT_CODE ON)
