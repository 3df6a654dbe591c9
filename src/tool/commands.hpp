#pragma once
// Subcommands of the `egoflow` tool; each registers itself on the CLI11 app.
#include <CLI/CLI.hpp>

namespace egoflow::tool {
void add_replay(CLI::App& app);
void add_score(CLI::App& app);
void add_limits(CLI::App& app);
void add_sim(CLI::App& app);
void add_show(CLI::App& app);
void add_live(CLI::App& app);  // live, record, sensors
}  // namespace egoflow::tool
