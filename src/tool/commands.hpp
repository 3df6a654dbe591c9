#pragma once
// Subcommands of the `egoflow` tool; each registers itself on the CLI11 app.
#include <CLI/CLI.hpp>
#include <map>
#include <memory>
#include <string>

#include "egoflow/runtime/options.hpp"

namespace egoflow::tool {
/// Who may talk on the MAVLink link, as replay's and live's flags give it (docs/mavlink.md):
/// --mavlink-signing-key FILE, --mavlink-signing-link-id N, --mavlink-autopilot SYSID[:COMPID].
struct MavlinkTrustArgs {
  std::string signing_key;
  int signing_link_id = -1;                                   ///< −1: not given
  int autopilot_system_id = -1, autopilot_component_id = -1;  ///< −1: not given
};
void add_mavlink_trust_options(CLI::App* cmd, MavlinkTrustArgs& a);

/// The estimator options given on the command line, by name (runtime::estimator_options()).
using GivenOptions = std::map<std::string, runtime::OptionValue>;
/// One flag per option of the table (and its older names); each fills `given` when used.
void add_estimator_flags(CLI::App* cmd, const std::shared_ptr<GivenOptions>& given);
/// The given options, checked (CLI::ValidationError naming the flag), applied in the table's order.
void apply_estimator_flags(const GivenOptions& given, runtime::ReplayOptions& opt);

void add_replay(CLI::App& app);
void add_score(CLI::App& app);
void add_limits(CLI::App& app);
void add_sim(CLI::App& app);
void add_show(CLI::App& app);
void add_live(CLI::App& app);  // live, record, sensors
}  // namespace egoflow::tool
