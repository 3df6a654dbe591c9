// `egoflow sim` as a module: the simulator links libx264/libavcodec and OpenCV (see modules.hpp).
#include "modules.hpp"
#include "sim_module.hpp"

extern "C" __attribute__((visibility("default"))) const void* egoflow_sim_module_v2(const char* tool_version) {
  static const egoflow::tool::SimModule m{&egoflow::sim::simulate, &egoflow::sim::presets};
  return egoflow::tool::same_version(tool_version) ? &m : nullptr;
}
