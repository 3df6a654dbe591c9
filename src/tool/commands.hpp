#pragma once
// Subcommands of the `egoflow` tool; each registers itself on the CLI11 app.
#include <CLI/CLI.hpp>
#include <string>

namespace egoflow::tool {
/// Who may talk on the MAVLink link, as replay's and live's flags give it (docs/mavlink.md):
/// --mavlink-signing-key FILE, --mavlink-signing-link-id N, --mavlink-autopilot SYSID[:COMPID].
struct MavlinkTrustArgs {
  std::string signing_key;
  int signing_link_id = -1;                                   ///< −1: not given
  int autopilot_system_id = -1, autopilot_component_id = -1;  ///< −1: not given
};
void add_mavlink_trust_options(CLI::App* cmd, MavlinkTrustArgs& a);

void add_replay(CLI::App& app);
void add_score(CLI::App& app);
void add_limits(CLI::App& app);
void add_sim(CLI::App& app);
void add_show(CLI::App& app);
void add_live(CLI::App& app);  // live, record, sensors
}  // namespace egoflow::tool
