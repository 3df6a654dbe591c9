#pragma once
// What a replay motion-source module (egoflow_h264_plugin.so, egoflow_frames_plugin.so) gives the tool.
#include "egoflow/runtime/recording_sources.hpp"

namespace egoflow::tool {
struct SourceModule {
  runtime::MotionSourceFactory (*factory)();
};
}  // namespace egoflow::tool
