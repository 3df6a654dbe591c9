#include "modules.hpp"

#include <dlfcn.h>
#include <unistd.h>

#include <stdexcept>

namespace egoflow::tool {

std::string shipped_file(const std::string& reldir, const std::string& file) {
  char exe[4096];
  const ssize_t n = readlink("/proc/self/exe", exe, sizeof(exe) - 1);
  if (n <= 0) throw std::runtime_error("cannot find the tool's own directory (/proc/self/exe) to look for " + file);
  const std::string path(exe, std::size_t(n));
  return path.substr(0, path.rfind('/')) + "/" + reldir + "/" + file;
}

const void* module_entry(const std::string& name, const std::string& what) {
  const std::string path = shipped_file(EGOFLOW_MODULE_RELDIR, "egoflow_" + name + "_plugin.so");
  const std::string entry = "egoflow_" + name + "_module_v2";
  void* h = dlopen(path.c_str(), RTLD_NOW | RTLD_LOCAL);
  if (!h)
    throw std::runtime_error(
        what + ": the module is not available (this build lacks its component, or it is not installed): " + dlerror());
  using Entry = const void* (*)(const char*);
  void* sym = dlsym(h, entry.c_str());
  if (!sym) throw std::runtime_error(what + ": " + path + " has no " + entry + " (a module of another egoflow version?)");
  const void* m = reinterpret_cast<Entry>(sym)(egoflow::version_string());
  if (!m)
    throw std::runtime_error(what + ": " + path + " was built for another egoflow version than this tool's " +
                             egoflow::version_string() + ": install the tool and its modules together");
  return m;
}

}  // namespace egoflow::tool
