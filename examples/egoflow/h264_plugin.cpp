// The H.264 motion source as a module the egoflow tool loads only when --source h264 is asked
// for: linking FFmpeg into the tool itself maps libavcodec's ~130 shared libraries at every start
// (+24 MB resident, even for `egoflow limits`), which a Pi-sized sensor should not pay.
#include "egoflow/ffmpeg/replay_source.hpp"

extern "C" __attribute__((visibility("default"))) void* egoflow_h264_source_factory() {
  return new egoflow::recorded::MotionSourceFactory(egoflow::ffmpeg::h264_replay_source());
}
