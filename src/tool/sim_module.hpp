#pragma once
// What the simulator module (egoflow_sim_plugin.so) gives the tool.
#include "egoflow/sim/simulator.hpp"

namespace egoflow::tool {
struct SimModule {
  decltype(&sim::simulate) simulate;
  decltype(&sim::presets) presets;
};
}  // namespace egoflow::tool
