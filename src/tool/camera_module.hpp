#pragma once
// What the camera module (egoflow_camera_plugin.so: V4L2 capture + the H.264 encoder) gives the tool.
#include <atomic>
#include <memory>
#include <string>

#include "egoflow/runtime/recording_sources.hpp"

namespace egoflow::tool {
struct CameraModule {
  /// `camera:DEVICE` of egoflow live: frames of the camera model's size and rate, encoded as
  /// they come; the stream is also written to `video` unless empty.
  std::unique_ptr<runtime::MotionSource> (*open)(const std::string& device, const CameraModel<double>& cam, double clock_origin_s,
                                                 const std::string& video, const std::atomic<bool>* stop);
};
}  // namespace egoflow::tool
