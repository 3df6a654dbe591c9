#pragma once
// `h264[:FILE]`: an H.264 stream's own motion vectors (FFmpeg) as a motion source; without FILE
// the recording's video.h264, with its frames.pts as the clock.
#include "egoflow/ffmpeg/h264_vectors.hpp"
#include "egoflow/runtime/registry.hpp"

namespace egoflow::ffmpeg {

/// Adds `h264[:FILE]` (OpenContext: the camera, the frame times) and `rpicam:VIDEO:PTS` to the
/// registry's motion sources.
void add_sources(runtime::SourceRegistry& registry);
/// `rpicam:VIDEO:PTS` alone: rpicam-vid's H.264 and its --save-pts frame times (FIFOs, pipes or
/// files; src/backends/ffmpeg/rpicam_source.cpp).
void add_rpicam_source(runtime::SourceRegistry& registry);

}  // namespace egoflow::ffmpeg
