// egoflow replay DIR [--output est.csv] [--plot out.png] [--source vectors]
// egoflow score DIR est.csv
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "commands.hpp"
#include "egoflow/runtime/recording_sources.hpp"
#include "egoflow/runtime/sink.hpp"
#ifdef EGOFLOW_TOOL_MAVLINK
#include "egoflow/clock.hpp"
#include "egoflow/mavlink/connection.hpp"
#include "egoflow/mavlink/sink.hpp"
#endif
#include "modules.hpp"
#include "plotting.hpp"
#include "scoring.hpp"
#include "source_module.hpp"

namespace egoflow::tool {

namespace {

void print_score(const std::string& name, const scoring::Score& s) {
  std::printf(
      "\n| recording | pairs | valid | mean velocity error (m/s) | std (m/s) | yaw-rate RMS (deg/s) | final position error | "
      "path |\n");
  std::printf("|---|---:|---:|---:|---:|---:|---:|---:|\n");
  std::printf("| %s | %zu | %zu | %.4f | %.4f | %.3f | %.3f m (%.2f %%) | %.2f m |\n", name.c_str(), s.pairs, s.valid,
              s.mean_velocity_error_mps, s.std_velocity_error_mps, s.yaw_rate_rms_dps, s.final_position_error_m,
              s.final_position_error_pct(), s.path_length_m);
  std::printf("frames without a valid estimate: %.2f %%\n", 100.0 * s.invalid_share());
}

std::string base_name(std::string dir) {
  while (dir.size() > 1 && dir.back() == '/') dir.pop_back();
  const auto slash = dir.rfind('/');
  return slash == std::string::npos ? dir : dir.substr(slash + 1);
}

}  // namespace

void add_replay(CLI::App& app) {
  auto* cmd = app.add_subcommand("replay", "Run the pipeline over a recording directory");
  struct Args {
    std::string dir, output, plot, source = "vectors", mavlink, mavlink_profile = "all";
    std::vector<std::string> sinks;
    bool quiet = false;
    MavlinkTrustArgs trust;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("dir", a->dir, "Recording directory")->required();
  cmd->add_option("--output,-o", a->output, "Estimate CSV (one row per frame pair)");
  cmd->add_option("--sink", a->sinks,
                  "Another output by URI (repeatable): csv:PATH, stdout, udp:HOST:PORT, mavlink (with --mavlink)")
      ->type_name("URI");
  cmd->add_option("--plot", a->plot, "Draw trajectory and velocities to this PNG (needs python3-matplotlib)");
  cmd->add_option("--source", a->source,
                  "Motion source: vectors (vectors.bin), h264 (video.h264's own vectors through FFmpeg), "
                  "frames (video.h264 decoded, egoflow's block matching); SCHEME:FILE reads another file "
                  "(h264:other.h264) with the recording's frames.pts")
      ->capture_default_str();
  // The estimator's options: one flag per entry of runtime::estimator_options() (--help lists them).
  auto given = std::make_shared<GivenOptions>();
  add_estimator_flags(cmd, given);
  cmd->add_option(
      "--mavlink", a->mavlink,
      "Also send the estimates as MAVLink: udp:HOST:PORT, udpin:HOST:PORT, serial:DEV:BAUD or file:PATH (docs/mavlink.md)");
  cmd->add_option("--mavlink-profile", a->mavlink_profile, "MAVLink messages for px4, ardupilot or all")
      ->check(CLI::IsMember({"px4", "ardupilot", "all"}))
      ->capture_default_str();
  add_mavlink_trust_options(cmd, a->trust);
  cmd->add_flag("--quiet,-q", a->quiet, "No progress bar");
  cmd->callback([a, given]() {
    runtime::ReplayOptions opt;
    apply_estimator_flags(*given, opt);
    opt.source = a->source;
    opt.sources = replay_sources();
    // Outputs: the runtime's sinks by URI (runtime::open_sinks, as live), all given every estimate
    // in order: --output's CSV, --mavlink's messages, then every --sink.
    runtime::SinkRegistry outputs;
    runtime::add_standard_sinks(outputs, false);
    std::vector<std::string> sink_uris;
    std::string csv = a->output;
    if (csv.empty() && !a->plot.empty()) csv = a->plot + ".csv";
    if (!csv.empty()) sink_uris.push_back("csv:" + csv);
#ifdef EGOFLOW_TOOL_MAVLINK
    std::shared_ptr<mavlink::Connection> link;  // kept to report what the link said and withheld
#endif
    if (!a->mavlink.empty()) {
#ifdef EGOFLOW_TOOL_MAVLINK
      mavlink::SinkOptions mo;
      mo.profile = mavlink::parse_profile(a->mavlink_profile);
      mo.range_min_m = opt.estimator.range.min_range_m;
      mo.range_max_m = opt.estimator.range.max_range_m;
      mavlink::ConnectionOptions co;
      co.clock_origin_s = monotonic_s();
      mavlink::set_trust(co, a->trust.autopilot_system_id, a->trust.autopilot_component_id, a->trust.signing_link_id,
                         a->trust.signing_key);
      link = std::make_shared<mavlink::Connection>(mavlink::open_link(a->mavlink), co);
      mavlink::add_sink(outputs, link, mo);
      sink_uris.push_back("mavlink");
#else
      throw runtime::SourceError("--mavlink: this build has no mavlink component");
#endif
    }
#ifndef EGOFLOW_TOOL_MAVLINK
    outputs.outputs.add_missing("mavlink", "mavlink", "this build has no mavlink component");
#else
    if (!link) outputs.outputs.add_missing("mavlink", "mavlink", "needs the link: --mavlink URI");
#endif
    sink_uris.insert(sink_uris.end(), a->sinks.begin(), a->sinks.end());
    runtime::SinkSet sinks = runtime::open_sinks(outputs, sink_uris);
    std::vector<scoring::EstimateRow> rows;
    const bool tty = !a->quiet && isatty(STDERR_FILENO);
    const auto summary = runtime::replay(
        a->dir, opt,
        [&](const EgoMotionEstimate& e) {
          sinks.write(e);
          rows.push_back({e.t_s, e.velocity_mps.x(), e.velocity_mps.y(), e.yaw_rate_rps, e.x_m, e.y_m, e.yaw_rad, e.valid});
        },
        [&](std::size_t done, std::size_t total) {
          if (!tty) return;
          const int width = 40, filled = int(double(width) * double(done) / double(total));
          std::fprintf(stderr, "\r[%.*s%*s] %zu/%zu frames", filled, "========================================", width - filled,
                       "", done, total);
          if (done == total) std::fprintf(stderr, "\n");
        });
    for (const auto& w : summary.warnings) std::fprintf(stderr, "egoflow: warning: %s\n", w.c_str());
    std::printf("replayed %s: %zu frames, %zu pairs, %zu valid (source %s)\n", a->dir.c_str(), summary.frames, summary.pairs,
                summary.valid, a->source.c_str());
    sinks.close();
    if (sinks.errors()) std::fprintf(stderr, "egoflow: warning: %zu estimates could not be delivered\n", sinks.errors());
#ifdef EGOFLOW_TOOL_MAVLINK
    if (link && link->health().ned_withheld)
      std::fprintf(stderr,
                   "egoflow: warning: mavlink: VISION_SPEED_ESTIMATE withheld %zu times: no autopilot yaw (ATTITUDE) on the link "
                   "to turn it into NED\n",
                   link->health().ned_withheld);
    if (link && (link->health().signing || link->health().autopilot_sysid >= 0))
      std::fprintf(stderr, "egoflow: mavlink %s\n", mavlink::describe(link->health(), link->now_s()).c_str());
#endif
    const std::string truth = a->dir + "/truth.csv";
    if (recorded::file_exists(truth)) print_score(base_name(a->dir), scoring::score(recorded::read_truth(truth), rows));
    if (!a->plot.empty()) {
      std::vector<std::string> args{csv, a->plot};
      if (recorded::file_exists(truth)) args.insert(args.end(), {"--truth", truth});
      run_plot_script("plot.py", args);
      std::printf("plot written to %s\n", a->plot.c_str());
    }
  });
}

void add_mavlink_trust_options(CLI::App* cmd, MavlinkTrustArgs& a) {
  cmd->add_option("--mavlink-signing-key", a.signing_key,
                  "Sign every MAVLink packet and take only signed ones: a file (mode 600) holding a passphrase or hex: "
                  "and 64 hex digits (docs/mavlink.md)");
  cmd->add_option("--mavlink-signing-link-id", a.signing_link_id, "The link id egoflow signs with (default 0)")
      ->check(CLI::Range(0, 255));
  cmd->add_option_function<std::string>(
         "--mavlink-autopilot",
         [&a](const std::string& v) {
           const auto c = v.find(':');
           try {
             std::size_t used = 0;
             a.autopilot_system_id = std::stoi(v.substr(0, c), &used);
             if (used != (c == std::string::npos ? v.size() : c)) throw std::invalid_argument(v);
             a.autopilot_component_id = c == std::string::npos ? 1 : std::stoi(v.substr(c + 1), &used);
             if (c != std::string::npos && used != v.size() - c - 1) throw std::invalid_argument(v);
           } catch (const std::logic_error&) {
             throw CLI::ValidationError("--mavlink-autopilot", "expected SYSID or SYSID:COMPID, found '" + v + "'");
           }
           if (a.autopilot_system_id < 1 || a.autopilot_system_id > 255 || a.autopilot_component_id < 1 ||
               a.autopilot_component_id > 255)
             throw CLI::ValidationError("--mavlink-autopilot", "expected ids from 1 to 255, found '" + v + "'");
         },
         "Take the autopilot's messages from this system (and component, default 1) only (default: the first "
         "autopilot HEARTBEAT's)")
      ->type_name("SYSID[:COMPID]");
}

void add_score(CLI::App& app) {
  auto* cmd = app.add_subcommand("score", "Score an estimate CSV against a recording's truth.csv");
  auto dir = std::make_shared<std::string>();
  auto est = std::make_shared<std::string>();
  cmd->add_option("dir", *dir, "Recording directory (with truth.csv)")->required();
  cmd->add_option("estimates", *est, "Estimate CSV from egoflow replay --output")->required();
  cmd->callback([dir, est]() {
    const auto s = scoring::score(recorded::read_truth(*dir + "/truth.csv"), scoring::read_estimates(*est));
    print_score(base_name(*dir), s);
  });
}

}  // namespace egoflow::tool
