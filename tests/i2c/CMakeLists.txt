egoflow_test(test_i2c SOURCES test_l3gd20h.cpp LIBS egoflow_i2c)
