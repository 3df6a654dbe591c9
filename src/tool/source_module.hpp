#pragma once
// What a replay motion-source module (egoflow_h264_plugin.so, egoflow_frames_plugin.so) gives the tool.
#include "egoflow/recorded/replay.hpp"

namespace egoflow::tool {
struct SourceModule {
  recorded::MotionSourceFactory (*factory)();
};
}  // namespace egoflow::tool
