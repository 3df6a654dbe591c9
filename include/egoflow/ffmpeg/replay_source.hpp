#pragma once
// `h264[:FILE]`: an H.264 stream's own motion vectors (FFmpeg) as a motion source; without FILE
// the recording's video.h264, with its frames.pts as the clock.
#include "egoflow/ffmpeg/h264_vectors.hpp"
#include "egoflow/runtime/registry.hpp"

namespace egoflow::ffmpeg {

/// Adds `h264[:FILE]` to the registry's motion sources (OpenContext: the camera, the frame times).
void add_sources(runtime::SourceRegistry& registry);

}  // namespace egoflow::ffmpeg
