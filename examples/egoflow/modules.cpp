#include "modules.hpp"

#include <dlfcn.h>
#include <unistd.h>

#include <stdexcept>

namespace egoflow::tool {

void* module_symbol(const std::string& name, const std::string& symbol, const std::string& what) {
  const std::string file = "egoflow_" + name + "_plugin.so";
  std::string candidates[2];
  char exe[4096];
  const ssize_t n = readlink("/proc/self/exe", exe, sizeof(exe) - 1);
  if (n > 0) {
    std::string dir(exe, std::size_t(n));
    candidates[0] = dir.substr(0, dir.rfind('/')) + "/" + file;
  }
#ifdef EGOFLOW_PLUGIN_BUILD_DIR
  candidates[1] = std::string(EGOFLOW_PLUGIN_BUILD_DIR) + "/" + file;
#endif
  std::string errors;
  for (const auto& path : candidates) {
    if (path.empty()) continue;
    void* h = dlopen(path.c_str(), RTLD_NOW | RTLD_LOCAL);
    if (!h) {
      errors += std::string(" ") + dlerror() + ";";
      continue;
    }
    if (void* s = dlsym(h, symbol.c_str())) return s;
    errors += " " + path + ": no " + symbol + ";";
  }
  throw std::runtime_error(what + ": the module is not available (this build lacks its component, or " + file +
                           " is missing):" + errors);
}

}  // namespace egoflow::tool
