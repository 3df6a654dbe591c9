#pragma once
// Parts of the tool that pull in large libraries (FFmpeg, OpenCV) live in modules loaded only
// when asked for: linking them into the tool itself maps ~130 shared libraries at every start
// (+24 MB resident even for `egoflow limits`), which a Pi-sized sensor should not pay.
#include <string>

namespace egoflow::tool {
/// The address of `symbol` in egoflow_<name>_plugin.so (next to the tool, else where the build
/// put it); the module stays loaded for the life of the process. Throws std::runtime_error naming
/// `what` (e.g. "--source h264") if the module or the symbol is missing.
void* module_symbol(const std::string& name, const std::string& symbol, const std::string& what);

/// The object a module hands out through its `void* symbol()` entry point.
template <class T>
T* module_object(const std::string& name, const std::string& symbol, const std::string& what) {
  using Get = void* (*)();
  return static_cast<T*>(reinterpret_cast<Get>(module_symbol(name, symbol, what))());
}
}  // namespace egoflow::tool
