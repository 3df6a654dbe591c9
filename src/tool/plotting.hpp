#pragma once
// Plots are drawn by small matplotlib scripts (Debian's python3-matplotlib) next to this file.
#include <string>
#include <vector>

namespace egoflow::tool {
/// Runs `python3 <script dir>/<script> args...`; throws std::runtime_error if it fails.
void run_plot_script(const std::string& script, const std::vector<std::string>& args);
}  // namespace egoflow::tool
