// `--source frames` as a module (OpenCV's libraries are mapped only when it is asked for).
#include "egoflow/opencv/frame_source.hpp"

extern "C" __attribute__((visibility("default"))) void* egoflow_frames_source_factory() {
  return new egoflow::recorded::MotionSourceFactory(egoflow::opencv::frames_replay_source());
}
