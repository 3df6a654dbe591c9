# The Python module `egoflow` (pybind11 from Debian). Built into build/python/; installed into the
# interpreter's site directory under the prefix (EGOFLOW_PYTHON_DIR).
# Debian's interpreter (the one python3-numpy and python3-pytest belong to), not another on PATH.
find_program(EGOFLOW_PYTHON3 NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH)
if(EGOFLOW_PYTHON3 AND NOT Python_EXECUTABLE)
  set(Python_EXECUTABLE ${EGOFLOW_PYTHON3})
endif()
find_package(Python COMPONENTS Interpreter Development.Module NumPy QUIET)
set(PYBIND11_FINDPYTHON ON)
if(Python_FOUND)
  find_package(pybind11 CONFIG QUIET)
endif()
if(Python_FOUND AND pybind11_FOUND)
  set(_egoflow_py_possible ON)
else()
  set(_egoflow_py_possible OFF)
endif()
egoflow_auto_option(EGOFLOW_WITH_PYTHON "The Python module (pybind11, NumPy)" _egoflow_py_possible)
if(NOT EGOFLOW_WITH_PYTHON)
  return()
endif()
if(NOT _egoflow_py_possible)
  message(FATAL_ERROR "EGOFLOW_WITH_PYTHON=ON but pybind11 or the Python 3 headers were not found (apt install pybind11-dev python3-dev python3-numpy)")
endif()
pybind11_add_module(egoflow_python MODULE egoflow_module.cpp)
set_target_properties(egoflow_python PROPERTIES OUTPUT_NAME egoflow LIBRARY_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/python)
target_link_libraries(egoflow_python PRIVATE egoflow_runtime egoflow_scoring egoflow_warnings)
if(TARGET egoflow_ffmpeg)
  target_link_libraries(egoflow_python PRIVATE egoflow_ffmpeg)
  target_compile_definitions(egoflow_python PRIVATE EGOFLOW_PY_HAVE_FFMPEG)
endif()
if(TARGET egoflow_opencv)
  target_link_libraries(egoflow_python PRIVATE egoflow_opencv)
  target_compile_definitions(egoflow_python PRIVATE EGOFLOW_PY_HAVE_OPENCV)
endif()
configure_file(egoflow.pyi ${PROJECT_BINARY_DIR}/python/egoflow.pyi COPYONLY)
set(EGOFLOW_PYTHON_DIR lib/python3/dist-packages CACHE STRING "Where the Python module is installed (relative: to the prefix)")
if(EGOFLOW_INSTALL)
  install(TARGETS egoflow_python LIBRARY DESTINATION ${EGOFLOW_PYTHON_DIR} COMPONENT tool)
  install(FILES egoflow.pyi DESTINATION ${EGOFLOW_PYTHON_DIR} COMPONENT tool)
endif()
if(EGOFLOW_BUILD_TESTS AND TARGET egoflow)
  add_test(NAME python_pytest
           COMMAND ${Python_EXECUTABLE} -m pytest -q -p no:cacheprovider ${CMAKE_CURRENT_SOURCE_DIR}/tests)
  set_tests_properties(python_pytest PROPERTIES
    ENVIRONMENT "PYTHONPATH=${PROJECT_BINARY_DIR}/python;EGOFLOW_TOOL=$<TARGET_FILE:egoflow>;EGOFLOW_SAMPLE=${PROJECT_SOURCE_DIR}/data/sample"
    TIMEOUT 900)
endif()
if(EGOFLOW_BUILD_TESTS)
  add_test(NAME example_python_replay_and_plot
           COMMAND ${Python_EXECUTABLE} ${PROJECT_SOURCE_DIR}/examples/python/replay_and_plot.py ${PROJECT_SOURCE_DIR}/data/sample
                   ${CMAKE_CURRENT_BINARY_DIR}/example_python.png)
  set_tests_properties(example_python_replay_and_plot PROPERTIES ENVIRONMENT "PYTHONPATH=${PROJECT_BINARY_DIR}/python"
                       PASS_REGULAR_EXPRESSION "599/599 valid")
  add_test(NAME example_python_frame_by_frame
           COMMAND ${Python_EXECUTABLE} ${PROJECT_SOURCE_DIR}/examples/python/frame_by_frame.py ${PROJECT_SOURCE_DIR}/data/sample)
  set_tests_properties(example_python_frame_by_frame PROPERTIES ENVIRONMENT "PYTHONPATH=${PROJECT_BINARY_DIR}/python"
                       PASS_REGULAR_EXPRESSION "599/599 valid")
endif()
