#pragma once
// `egoflow replay DIR --source h264`: video.h264 (+ frames.pts) of a recording as a motion source.
#include "egoflow/ffmpeg/h264_vectors.hpp"
#include "egoflow/runtime/recording_sources.hpp"

namespace egoflow::ffmpeg {

/// Factory for ReplayOptions::source_factory: decodes DIR/video.h264 with frames.pts as the clock.
runtime::MotionSourceFactory h264_replay_source();

}  // namespace egoflow::ffmpeg
