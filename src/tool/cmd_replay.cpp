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

void print_score(const std::string& name, const tool::Score& s) {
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
    std::string dir, output, plot, source = "vectors", model = "se2", mavlink, mavlink_profile = "all";
    std::vector<std::string> sinks;
    double height = 0;
    bool no_gyro = false, no_attitude = false, single = false, quiet = false, no_dequantise = false, no_ground_tilt = false;
    double vector_sigma = -1, slope_sigma = -1, yaw_sigma_floor = -1;
    bool fixed_sigma = false, no_guard = false, no_stationary = false;
    double range_min = RangeOptions{}.min_range_m, range_max = RangeOptions{}.max_range_m;
    std::vector<double> gyro_bias_dps;
    double gyro_bias_sigma_dps = 0, gyro_time_offset_ms = 0, vision_scale_sigma = YawFusionOptions{}.vision_scale_sigma;
    double vision_coupling_sigma_s = YawFusionOptions{}.vision_coupling_sigma_s;
    bool no_heading_correction = false;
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
  cmd->add_option("--model", a->model, "Motion model: se2 (scale from range) or similarity")
      ->check(CLI::IsMember({"se2", "similarity"}));
  cmd->add_option("--height", a->height, "Fixed height in metres (no range.csv needed)");
  cmd->add_flag("--no-gyro", a->no_gyro, "Ignore gyro.csv (uncompensated)");
  cmd->add_flag("--no-attitude", a->no_attitude, "Ignore attitude.csv (gyro-integrated tilt)");
  cmd->add_flag("--float", a->single, "Run the core in single precision (as on the Pi)");
  cmd->add_flag("--no-dequantise", a->no_dequantise,
                "Fit vectors.bin's rounded vectors as plain values (not as their 2-px intervals)");
  cmd->add_flag("--no-ground-tilt", a->no_ground_tilt,
                "Fit a plain similarity: no ground tilt in the level frame (attitude error, slope) fitted with the motion");
  cmd->add_option("--slope-sigma", a->slope_sigma,
                  "Prior sigma of the ground slope, deg (default 0.29; the attitude filter adds its own tilt sigma)")
      ->check(CLI::NonNegativeNumber);
  cmd->add_option(
         "--vector-sigma", a->vector_sigma,
         "The encoder's vector error before rounding, px: the initial value of the one learnt from the data (default 0.25)")
      ->check(CLI::PositiveNumber);
  cmd->add_option("--range-min", a->range_min, "The range sensor's minimum, m: shorter readings are not heights (HRLV-EZ4: 0.30)")
      ->capture_default_str();
  cmd->add_option("--range-max", a->range_max,
                  "The range sensor's maximum, m: readings at or beyond it mean no echo (HRLV-EZ4: 5.00)")
      ->capture_default_str();
  cmd->add_option(
      "--yaw-sigma-floor", a->yaw_sigma_floor,
      "Floor on the per-frame sigma of the vision yaw increment, rad (default none: from the residuals, clustered by tile)");
  cmd->add_flag("--fixed-vector-sigma", a->fixed_sigma,
                "Keep the encoder's vector error at --vector-sigma (do not learn it from the data)");
  cmd->add_flag("--no-plain-fit-guard", a->no_guard,
                "Keep the interval/tilt fit even where the data do not support it (the guard: the interval fit's "
                "departure from plain least squares beyond z 3.09, one-sided 99.9 %; a tilt while the flight's "
                "evidence stays below chi2(2) 5.99)");
  cmd->add_flag("--no-stationary", a->no_stationary, "No stationary detection (velocity held at 0, gyro bias from the gyro)");
  cmd->add_option(
      "--mavlink", a->mavlink,
      "Also send the estimates as MAVLink: udp:HOST:PORT, udpin:HOST:PORT, serial:DEV:BAUD or file:PATH (docs/mavlink.md)");
  cmd->add_option("--mavlink-profile", a->mavlink_profile, "MAVLink messages for px4, ardupilot or all")
      ->check(CLI::IsMember({"px4", "ardupilot", "all"}))
      ->capture_default_str();
  add_mavlink_trust_options(cmd, a->trust);
  cmd->add_option(
         "--gyro-bias-dps", a->gyro_bias_dps,
         "A known gyro calibration: what the gyro reads at rest, X,Y,Z deg/s in its own axes (needs --gyro-bias-sigma-dps)")
      ->delimiter(',')
      ->expected(3);
  cmd->add_option("--gyro-bias-sigma-dps", a->gyro_bias_sigma_dps, "The calibration's sigma, deg/s: the bias filters' prior")
      ->check(CLI::PositiveNumber);
  cmd->add_option("--gyro-time-offset-ms", a->gyro_time_offset_ms, "Camera clock = gyro clock + this, ms")->capture_default_str();
  cmd->add_option("--vision-scale-sigma", a->vision_scale_sigma,
                  "Prior sigma of the vision yaw's scale error, estimated against the gyro (0: not modelled)")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  cmd->add_option("--vision-coupling-sigma-s", a->vision_coupling_sigma_s,
                  "Prior sigma of the vision yaw's motion-coupled error k, s (the field reads omega*(1 + s + k.v/h)); 0: not "
                  "modelled")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  cmd->add_flag("--no-heading-correction", a->no_heading_correction,
                "Keep the heading the plain integral of the fused increments (do not correct it by what the bias learnt later "
                "says of it)");
  cmd->add_flag("--quiet,-q", a->quiet, "No progress bar");
  cmd->callback([a]() {
    runtime::ReplayOptions opt;
    if (a->gyro_bias_dps.empty() != (a->gyro_bias_sigma_dps <= 0))
      throw CLI::ValidationError("--gyro-bias-dps/--gyro-bias-sigma-dps", "a gyro calibration needs both");
    if (!a->gyro_bias_dps.empty()) {
      opt.estimator.gyro_calibration.bias_rps =
          Eigen::Vector3d(a->gyro_bias_dps[0], a->gyro_bias_dps[1], a->gyro_bias_dps[2]) * (M_PI / 180);
      opt.estimator.gyro_calibration.bias_sigma_rps = a->gyro_bias_sigma_dps * M_PI / 180;
    }
    opt.estimator.gyro_time_offset_s = a->gyro_time_offset_ms * 1e-3;
    opt.estimator.yaw.vision_scale_sigma = a->vision_scale_sigma;
    opt.estimator.yaw.vision_coupling_sigma_s = a->vision_coupling_sigma_s;
    opt.estimator.yaw.correct_heading = !a->no_heading_correction;
    opt.source = a->source;
    opt.sources = replay_sources();
    opt.estimator.dequantise.enabled = !a->no_dequantise;
    opt.estimator.ground_tilt.enabled = !a->no_ground_tilt;
    if (a->slope_sigma >= 0) opt.estimator.ground_tilt.slope_sigma_rad = a->slope_sigma * M_PI / 180;
    if (a->vector_sigma > 0) opt.estimator.dequantise.noise_sigma_px = a->vector_sigma;
    if (a->yaw_sigma_floor >= 0) opt.estimator.yaw.vision_sigma_floor_rad = a->yaw_sigma_floor;
    opt.estimator.encoder_noise.estimate = !a->fixed_sigma;
    opt.estimator.plain_fit_guard.enabled = !a->no_guard;
    opt.estimator.stationary.enabled = !a->no_stationary;
    if (!(a->range_min >= 0 && a->range_max > a->range_min))
      throw CLI::ValidationError("--range-min/--range-max", "expected 0 <= min < max, got " + std::to_string(a->range_min) +
                                                                " and " + std::to_string(a->range_max));
    opt.estimator.range.min_range_m = a->range_min;
    opt.estimator.range.max_range_m = a->range_max;
    opt.use_gyro = !a->no_gyro;
    opt.use_attitude = !a->no_attitude;
    opt.single_precision = a->single;
    opt.estimator.fixed_height_m = a->height;
    opt.estimator.model = a->model == "similarity" ? MotionModel::similarity : MotionModel::se2;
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
      mo.range_min_m = a->range_min;
      mo.range_max_m = a->range_max;
      mavlink::ConnectionOptions co;
      co.clock_origin_s = monotonic_s();
      if (a->trust.autopilot_system_id > 0) co.autopilot_system_id = a->trust.autopilot_system_id;
      if (a->trust.autopilot_component_id > 0) co.autopilot_component_id = a->trust.autopilot_component_id;
      if (a->trust.signing_link_id >= 0) co.signing_link_id = std::uint8_t(a->trust.signing_link_id);
      if (!a->trust.signing_key.empty()) mavlink::set_signing_key_file(co, a->trust.signing_key);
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
    std::vector<tool::EstimateRow> rows;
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
    if (recorded::file_exists(truth)) print_score(base_name(a->dir), tool::score(recorded::read_truth(truth), rows));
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
    const auto s = tool::score(recorded::read_truth(*dir + "/truth.csv"), tool::read_estimates(*est));
    print_score(base_name(*dir), s);
  });
}

}  // namespace egoflow::tool
