// `--source frames` as a module: OpenCV's libraries are mapped only when it is asked for (modules.hpp).
#include "egoflow/opencv/frame_source.hpp"
#include "modules.hpp"
#include "source_module.hpp"

namespace {
egoflow::runtime::MotionSourceFactory frames_source() { return egoflow::opencv::frames_replay_source(); }
}  // namespace

extern "C" __attribute__((visibility("default"))) const void* egoflow_frames_module_v2(const char* tool_version) {
  static const egoflow::tool::SourceModule m{&frames_source};
  return egoflow::tool::same_version(tool_version) ? &m : nullptr;
}
