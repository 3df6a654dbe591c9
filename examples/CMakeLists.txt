# The examples: each a single file that builds against the installed package. Standalone:
#   cmake -S examples -B build-examples -DCMAKE_PREFIX_PATH=/usr/local && cmake --build build-examples
# In egoflow's own build, ctest builds them this way against a test install and runs them.
cmake_minimum_required(VERSION 3.16)
project(egoflow_examples LANGUAGES CXX)
find_package(egoflow REQUIRED COMPONENTS core)
find_package(egoflow OPTIONAL_COMPONENTS recorded opencv pi)

add_executable(fit_field fit_field.cpp)
target_link_libraries(fit_field PRIVATE egoflow::core)
add_executable(own_sensors own_sensors.cpp)
target_link_libraries(own_sensors PRIVATE egoflow::core)
if(TARGET egoflow::recorded)
  add_executable(replay_vectors replay_vectors.cpp)
  target_link_libraries(replay_vectors PRIVATE egoflow::recorded)
endif()
if(TARGET egoflow::opencv)
  add_executable(block_match block_match.cpp)
  target_link_libraries(block_match PRIVATE egoflow::opencv)
endif()
if(TARGET egoflow::pi)
  add_executable(pi_pipe pi_pipe.cpp)
  target_link_libraries(pi_pipe PRIVATE egoflow::pi)
endif()
