#include "plotting.hpp"

#include <cstdlib>
#include <stdexcept>

#include "modules.hpp"

namespace egoflow::tool {

namespace {
std::string quoted(const std::string& s) {
  std::string q = "'";
  for (char c : s) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return q + "'";
}
}  // namespace

void run_plot_script(const std::string& script, const std::vector<std::string>& args) {
  std::string cmd = quoted(EGOFLOW_PYTHON3) + " " + quoted(shipped_file(EGOFLOW_SCRIPT_RELDIR, script));
  for (const auto& a : args) cmd += " " + quoted(a);
  if (std::system(cmd.c_str()) != 0) throw std::runtime_error("plotting failed (needs python3-matplotlib): " + cmd);
}

}  // namespace egoflow::tool
