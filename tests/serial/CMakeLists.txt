egoflow_test(test_serial SOURCES test_hrlv_serial.cpp LIBS egoflow_serial)
