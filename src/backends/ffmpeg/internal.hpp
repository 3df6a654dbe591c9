#pragma once
// Shared by the FFmpeg backend's sources (not installed).
extern "C" {
#include <libavcodec/avcodec.h>
}
#include "egoflow/ffmpeg/h264_vectors.hpp"

namespace egoflow::ffmpeg::detail {
void fill_vectors(const AVFrame* frame, int width_px, int height_px, VectorFrame& out);
std::string av_error(int err);
}  // namespace egoflow::ffmpeg::detail
