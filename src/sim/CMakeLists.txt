# egoflow::sim — the flight simulator behind `egoflow sim`: renders a camera over textured ground,
# encodes with libx264 (through the ffmpeg component) and writes a complete recording.
find_package(OpenCV 4 REQUIRED COMPONENTS core imgcodecs)
add_library(egoflow_sim STATIC trajectory.cpp render.cpp simulate.cpp)
target_link_libraries(egoflow_sim PUBLIC egoflow_core egoflow_recorded
                      PRIVATE egoflow_ffmpeg opencv_core opencv_imgcodecs)
egoflow_private_flags(egoflow_sim)
egoflow_register_component(sim egoflow_sim)
set(EGOFLOW_COMPONENTS ${EGOFLOW_COMPONENTS} PARENT_SCOPE)
