#pragma once
// Grey camera frames encoded as they come (LiveEncoder: the Pi's hardware encoder through
// h264_v4l2m2m where it opens, libx264 elsewhere) and their vectors decoded back, as a motion
// source: the live path on Raspberry Pi OS bookworm, where the camera is a V4L2/libcamera device
// and raspivid's -x no longer exists. The stream can be written to a file at the same time.
#include <cstdint>
#include <functional>
#include <memory>

#include "egoflow/core/geometry/camera.hpp"
#include "egoflow/ffmpeg/live_encoder.hpp"
#include "egoflow/runtime/source.hpp"

namespace egoflow::ffmpeg {

/// The next frame: its 8-bit luma, row stride and time; false at the end (or on Ctrl-C).
using FrameProvider = std::function<bool(const std::uint8_t*& luma, int& stride, double& t_s)>;

/// Throws Error if no encoder opens.
std::unique_ptr<runtime::MotionSource> encoding_source(FrameProvider next, const LiveEncoderOptions& opt);

}  // namespace egoflow::ffmpeg
