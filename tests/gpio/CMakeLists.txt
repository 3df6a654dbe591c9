egoflow_test(test_gpio SOURCES test_pulse_width.cpp LIBS egoflow_gpio)
