egoflow_test(test_mavlink SOURCES test_mavlink.cpp LIBS egoflow::mavlink)
# The stream of a replayed flight decoded by an independent implementation (node-mavlink from npm,
# installed by scripts/install-deps.sh): zero CRC errors, every value through the documented
# conversions. A machine without node or the package fails this test; it never skips.
set(EGOFLOW_NODE_MODULES "$ENV{HOME}/.cache/egoflow/node/node_modules" CACHE PATH "node_modules holding node-mavlink")
find_program(EGOFLOW_NODE NAMES node nodejs)
if(TARGET egoflow)
  set(_out ${CMAKE_CURRENT_BINARY_DIR})
  foreach(_profile all px4 ardupilot)
    add_test(NAME mavlink_node_decode_${_profile}
             COMMAND sh -c "\"$0\" replay \"$1\" -q -o \"$2/est_$4.csv\" --mavlink \"file:$2/stream_$4.mav\" --mavlink-profile $4 >/dev/null && NODE_PATH=\"$3\" \"$5\" \"$6\" \"$2/stream_$4.mav\" \"$2/est_$4.csv\" $4"
                     ${EGOFLOW_TEST_TOOL} ${PROJECT_SOURCE_DIR}/data/sample ${_out} ${EGOFLOW_NODE_MODULES} ${_profile}
                     ${EGOFLOW_NODE} ${CMAKE_CURRENT_SOURCE_DIR}/check_stream.cjs)
  endforeach()
endif()
# VISION_SPEED_ESTIMATE against a turning autopilot (test_mavlink's [ned] case writes the stream),
# decoded and checked by node-mavlink. In a cross build the test program runs under the emulator.
set(_test_mavlink $<TARGET_FILE:test_mavlink>)
if(CMAKE_CROSSCOMPILING AND CMAKE_CROSSCOMPILING_EMULATOR)
  list(JOIN CMAKE_CROSSCOMPILING_EMULATOR "\" \"" _emu)
  set(_test_mavlink ${CMAKE_CURRENT_BINARY_DIR}/test_mavlink-emulated)
  file(GENERATE OUTPUT ${_test_mavlink} CONTENT "#!/bin/sh\nexec \"${_emu}\" \"$<TARGET_FILE:test_mavlink>\" \"$@\"\n"
       FILE_PERMISSIONS OWNER_READ OWNER_WRITE OWNER_EXECUTE GROUP_READ GROUP_EXECUTE WORLD_READ WORLD_EXECUTE)
endif()
add_test(NAME mavlink_node_ned
         COMMAND sh -c "mkdir -p \"$2\" && EGOFLOW_NED_OUT=\"$2\" \"$0\" \"[ned]\" >/dev/null && NODE_PATH=\"$1\" \"$3\" \"$4\" \"$2\""
                 ${_test_mavlink} ${EGOFLOW_NODE_MODULES} ${CMAKE_CURRENT_BINARY_DIR}/ned ${EGOFLOW_NODE}
                 ${CMAKE_CURRENT_SOURCE_DIR}/check_ned.cjs)
