egoflow_test(test_sim SOURCES test_trajectory.cpp test_render.cpp test_simulator.cpp test_real_world.cpp
             LIBS egoflow_sim egoflow_ffmpeg egoflow_opencv egoflow_scoring)
