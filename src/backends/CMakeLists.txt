# Each backend is an optional component with its own target and EGOFLOW_WITH_<X> switch.
option(EGOFLOW_WITH_RECORDED "Recorded-file sources (recording format readers), no dependencies" ON)
if(EGOFLOW_WITH_RECORDED AND EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/recorded/CMakeLists.txt)
  add_subdirectory(recorded)
endif()
set(EGOFLOW_COMPONENTS ${EGOFLOW_COMPONENTS} PARENT_SCOPE)
