#pragma once
// What a motion-source module (egoflow_h264_plugin.so, egoflow_frames_plugin.so) gives the tool:
// its component's add_sources, which registers the schemes it has (h264:, frames:).
#include "egoflow/runtime/registry.hpp"

namespace egoflow::tool {
struct SourceModule {
  void (*add_sources)(runtime::SourceRegistry&);
};

/// The motion sources of `replay` and `show`: the recording stand-ins, and `h264[:FILE]` and
/// `frames[:FILE]` from their modules, loaded when such a source is opened.
std::shared_ptr<const runtime::SourceRegistry> replay_sources();
/// `scheme` from module `module` (default: the scheme's name), loaded when such a source is opened.
void add_module_source(runtime::SourceRegistry& reg, const std::string& scheme, const std::string& usage,
                       const std::string& module = "");
}  // namespace egoflow::tool
