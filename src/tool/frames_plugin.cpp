// `frames[:FILE]` sources as a module: OpenCV's libraries are mapped only when one is asked for (modules.hpp).
#include "egoflow/opencv/frame_source.hpp"
#include "modules.hpp"
#include "source_module.hpp"

extern "C" __attribute__((visibility("default"))) const void* egoflow_frames_module_v2(const char* tool_version) {
  static const egoflow::tool::SourceModule m{
      static_cast<void (*)(egoflow::runtime::SourceRegistry&)>(&egoflow::opencv::add_sources)};
  return egoflow::tool::same_version(tool_version) ? &m : nullptr;
}
