egoflow_test(test_mavlink SOURCES test_mavlink.cpp LIBS egoflow::mavlink)
egoflow_test(test_signing SOURCES test_signing.cpp LIBS egoflow::mavlink)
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
# MAVLink 2 signing against node-mavlink: it signs an autopilot's datagrams (with forged, badly
# signed, replayed, too-new and second-system ones among them), test_signing's hidden case answers
# them, and node-mavlink verifies every packet egoflow sent under the key, and that the
# VISION_SPEED_ESTIMATEs turned by the genuine yaw only. Then a replay's signed stream, verified under
# the key and under no other.
set(_test_signing $<TARGET_FILE:test_signing>)
if(CMAKE_CROSSCOMPILING AND CMAKE_CROSSCOMPILING_EMULATOR)
  set(_test_signing ${CMAKE_CURRENT_BINARY_DIR}/test_signing-emulated)
  file(GENERATE OUTPUT ${_test_signing} CONTENT "#!/bin/sh\nexec \"${_emu}\" \"$<TARGET_FILE:test_signing>\" \"$@\"\n"
       FILE_PERMISSIONS OWNER_READ OWNER_WRITE OWNER_EXECUTE GROUP_READ GROUP_EXECUTE WORLD_READ WORLD_EXECUTE)
endif()
set(_sig_pass "egoflow signing test")
add_test(NAME mavlink_node_signing
         COMMAND sh -c "mkdir -p \"$2\" && NODE_PATH=\"$1\" \"$3\" \"$4\" make \"$2\" \"$5\" && EGOFLOW_SIGNING_DIR=\"$2\" EGOFLOW_SIGNING_PASSPHRASE=\"$5\" \"$0\" \"[.signing-node]\" >/dev/null && NODE_PATH=\"$1\" \"$3\" \"$4\" check \"$2\" \"$5\""
                 ${_test_signing} ${EGOFLOW_NODE_MODULES} ${CMAKE_CURRENT_BINARY_DIR}/signing ${EGOFLOW_NODE}
                 ${CMAKE_CURRENT_SOURCE_DIR}/signed_autopilot.cjs ${_sig_pass})
if(TARGET egoflow)
  add_test(NAME mavlink_node_signed_replay
           COMMAND sh -c "mkdir -p \"$2\" && printf '%s' \"$5\" > \"$2/key\" && chmod 600 \"$2/key\" && rm -f \"$2/key.timestamp\" && \"$0\" replay \"$1\" -q -o \"$2/est.csv\" --mavlink \"file:$2/replay.mav\" --mavlink-signing-key \"$2/key\" >/dev/null && NODE_PATH=\"$3\" \"$4\" \"$6\" stream \"$2/replay.mav\" \"$5\""
                   ${EGOFLOW_TEST_TOOL} ${PROJECT_SOURCE_DIR}/data/sample ${CMAKE_CURRENT_BINARY_DIR}/signed_replay
                   ${EGOFLOW_NODE_MODULES} ${EGOFLOW_NODE} ${_sig_pass} ${CMAKE_CURRENT_SOURCE_DIR}/signed_autopilot.cjs)
endif()
