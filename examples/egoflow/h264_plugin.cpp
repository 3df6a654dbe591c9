// The H.264 motion source as a module the egoflow tool loads only when --source h264 is asked
// for (see modules.hpp).
#include "egoflow/ffmpeg/replay_source.hpp"

extern "C" __attribute__((visibility("default"))) void* egoflow_h264_source_factory() {
  return new egoflow::recorded::MotionSourceFactory(egoflow::ffmpeg::h264_replay_source());
}
