// `h264[:FILE]` sources as a module: FFmpeg's libraries are mapped only when one is asked for (modules.hpp).
#include "egoflow/ffmpeg/replay_source.hpp"
#include "modules.hpp"
#include "source_module.hpp"

extern "C" __attribute__((visibility("default"))) const void* egoflow_h264_module_v2(const char* tool_version) {
  static const egoflow::tool::SourceModule m{&egoflow::ffmpeg::add_sources};
  return egoflow::tool::same_version(tool_version) ? &m : nullptr;
}
