// The tool's one registry of replay motion sources. h264: and frames: come from modules (FFmpeg,
// OpenCV: ~130 shared libraries) loaded when such a source is opened, not at every start.
#include "egoflow/runtime/recording_sources.hpp"
#include "modules.hpp"
#include "source_module.hpp"

namespace egoflow::tool {

// `scheme` from its module: the module's add_sources fills a registry of its own, which opens the URI.
void add_module_source(runtime::SourceRegistry& reg, const std::string& scheme, const std::string& usage,
                       const std::string& module) {
  const std::string name = module.empty() ? scheme : module;
  reg.motion.add(scheme, usage, [scheme, name](const std::string& rest, const runtime::OpenContext& ctx, const auto& hook) {
    runtime::SourceRegistry from_module;
    egoflow::tool::module<SourceModule>(name, "motion source " + scheme)->add_sources(from_module);
    return from_module.motion.open(scheme + ":" + rest, ctx, hook);
  });
}

std::shared_ptr<const runtime::SourceRegistry> replay_sources() {
  auto reg = runtime::registry_with();
  add_module_source(*reg, "h264", "h264[:FILE]");
  add_module_source(*reg, "rpicam", "rpicam:VIDEO:PTS", "h264");
  add_module_source(*reg, "frames", "frames[:FILE]");
  add_module_source(*reg, "i420", "i420[:FILE]", "frames");
  add_module_source(*reg, "rpicam-yuv", "rpicam-yuv:FRAMES:PTS", "frames");
  return reg;
}

}  // namespace egoflow::tool
