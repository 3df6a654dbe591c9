#pragma once
// Parts of the tool that pull in large libraries (FFmpeg, OpenCV) live in modules loaded only
// when asked for: linking them into the tool itself maps ~130 shared libraries at every start
// (+24 MB resident even for `egoflow limits`), which a Pi-sized sensor should not pay.
//
// One convention for every module: egoflow_<name>_plugin.so exports
//     extern "C" const void* egoflow_<name>_module_v2(const char* tool_version);
// returning a static, immutable struct of function pointers (<name>_module.hpp) that lives as
// long as the process — or null when tool_version is not the egoflow version the module was built
// with (its struct may differ: a module left from another install). The _v2 in the name is the
// convention's own version: a module of the older convention has no such symbol. Modules sit in
// the modules directory (build and install trees alike: EGOFLOW_MODULE_RELDIR from the tool's own
// directory).
#include <cstring>
#include <string>

#include "egoflow/version.hpp"

namespace egoflow::tool {
/// For a module's entry: is the tool that loads it of this module's version?
inline bool same_version(const char* tool_version) noexcept {
  return tool_version && std::strcmp(tool_version, egoflow::version_string()) == 0;
}
/// A file the tool ships beside itself: <the tool's directory>/<reldir>/<file>.
std::string shipped_file(const std::string& reldir, const std::string& file);

/// The struct module `name` hands out (loaded on first use, kept loaded). Throws
/// std::runtime_error naming `what` (e.g. "--source h264") if the module or its entry is missing.
const void* module_entry(const std::string& name, const std::string& what);

template <class Module>
const Module* module(const std::string& name, const std::string& what) {
  return static_cast<const Module*>(module_entry(name, what));
}
}  // namespace egoflow::tool
