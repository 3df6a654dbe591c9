#pragma once
// Parts of the tool that pull in large libraries (FFmpeg, OpenCV) live in modules loaded only
// when asked for: linking them into the tool itself maps ~130 shared libraries at every start
// (+24 MB resident even for `egoflow limits`), which a Pi-sized sensor should not pay.
//
// One convention for every module: egoflow_<name>_plugin.so exports
//     extern "C" const void* egoflow_<name>_module();
// returning a static, immutable struct of function pointers (<name>_module.hpp) that lives as
// long as the process. Modules sit in the modules directory (build and install trees alike:
// EGOFLOW_MODULE_RELDIR from the tool's own directory).
#include <string>

namespace egoflow::tool {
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
