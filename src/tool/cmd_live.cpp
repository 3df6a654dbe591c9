// egoflow live --config egoflow.yaml [--record DIR]
// egoflow record DIR --config egoflow.yaml
// egoflow sensors --gyro i2c:/dev/i2c-1:0x6b --count N | --range serial:/dev/ttyAMA0 --count N
#include <signal.h>

#include <atomic>
#include <cstdio>
#include <memory>

#include "camera_module.hpp"
#include "commands.hpp"
#include "egoflow/live/live.hpp"
#include "modules.hpp"
#include "source_module.hpp"

namespace egoflow::tool {

namespace {

std::atomic<bool> g_stop{false};
extern "C" void on_signal(int) { g_stop = true; }

// Ctrl-C / SIGTERM end the run cleanly: no SA_RESTART, so a blocking read returns EINTR.
void install_signal_handlers() {
  struct sigaction sa {};
  sa.sa_handler = on_signal;
  sigemptyset(&sa.sa_mask);
  sa.sa_flags = 0;
  sigaction(SIGINT, &sa, nullptr);
  sigaction(SIGTERM, &sa, nullptr);
  signal(SIGPIPE, SIG_IGN);  // a closed stdout reader must not kill the recording
}

// `camera:` sources come from the camera module, loaded only when one is configured.
// `rpicam:` (and the recording's h264:, frames:) from the FFmpeg and OpenCV modules, loaded when opened.
void add_camera_factory(live::LiveConfig& cfg) {
  cfg.add_sources = [](runtime::SourceRegistry& reg) { add_module_source(reg, "rpicam", "rpicam:VIDEO:PTS", "h264"); };
  if (cfg.motion.rfind("camera:", 0) != 0) return;
  const auto* m = module<CameraModule>("camera", "motion source camera:");
  cfg.camera_factory = [m](const std::string& dev, const CameraModel<double>& cam, double origin, const std::string& video) {
    return m->open(dev, cam, origin, video, &g_stop);
  };
}

void report(const live::LiveSummary& s, const std::string& record_dir) {
  std::fprintf(stderr,
               "egoflow live: %zu frames, %zu pairs, %zu valid; gyro %zu samples (%s); range %zu readings, %zu rejected (%s)%s\n",
               s.pipeline.frames, s.pipeline.pairs, s.pipeline.valid, s.gyro_samples, s.gyro_status.c_str(), s.range_readings,
               s.range_rejected, s.range_status.c_str(), g_stop ? "; stopped by signal" : "");
  for (const auto& w : s.pipeline.warnings) std::fprintf(stderr, "egoflow: warning: %s\n", w.c_str());
  if (s.udp_errors) std::fprintf(stderr, "egoflow: warning: %zu UDP datagrams could not be sent\n", s.udp_errors);
  if (s.mavlink_status != "none") std::fprintf(stderr, "egoflow live: mavlink %s\n", s.mavlink_status.c_str());
  if (s.latency.count)
    std::fprintf(stderr, "egoflow live: latency frame to output: median %.2f ms, p99 %.2f ms, max %.2f ms (%zu frames)\n",
                 1e3 * s.latency.median_s, 1e3 * s.latency.p99_s, 1e3 * s.latency.max_s, s.latency.count);
  if (s.wall_s > 0)
    std::fprintf(stderr, "egoflow live: CPU %.2f s in %.2f s (%.1f %% of one core)\n", s.cpu_s, s.wall_s,
                 100 * s.cpu_s / s.wall_s);
  if (!s.recording_error.empty())
    std::fprintf(stderr, "egoflow: warning: the recording in %s is incomplete: %s\n", record_dir.c_str(),
                 s.recording_error.c_str());
  else if (!record_dir.empty())
    std::fprintf(stderr, "recording written to %s\n", record_dir.c_str());
}

}  // namespace

void add_live(CLI::App& app) {
  struct Args {
    std::string config, record, csv, udp, status, mavlink, mavlink_profile, motion;
    MavlinkTrustArgs trust;
  };
  auto a = std::make_shared<Args>();
  auto* cmd = app.add_subcommand("live", "Run the sensor: motion source + gyro + range through the pipeline at frame rate");
  cmd->add_option("--config,-c", a->config, "egoflow.yaml (see config/egoflow.yaml; installed in share/egoflow/config)")
      ->required();
  cmd->add_option("--record", a->record, "Also write a recording of the run into this directory");
  cmd->add_option("--motion", a->motion,
                  "Motion source (overrides motion.source): rpicam:VIDEO:PTS, raspivid:VECTORS[:PTS], camera:DEVICE, "
                  "recording:DIR (docs/live.md)");
  cmd->add_option("--csv", a->csv, "Estimate CSV: stdout, none or a file (overrides output.csv)");
  cmd->add_option("--udp", a->udp, "Send each row to host:port (overrides output.udp)");
  cmd->add_option("--status", a->status, "Status line on stderr: auto, on, off")->check(CLI::IsMember({"auto", "on", "off"}));
  cmd->add_option(
      "--mavlink", a->mavlink,
      "MAVLink to the autopilot: udp:HOST:PORT, udpin:HOST:PORT, serial:DEV:BAUD or file:PATH (overrides output.mavlink)");
  cmd->add_option("--mavlink-profile", a->mavlink_profile,
                  "Messages for px4, ardupilot or all (overrides output.mavlink_profile)")
      ->check(CLI::IsMember({"px4", "ardupilot", "all"}));
  add_mavlink_trust_options(cmd, a->trust);
  cmd->callback([a]() {
    live::LiveConfig cfg = live::read_config(a->config);
    if (!a->record.empty()) cfg.record_dir = a->record;
    if (!a->motion.empty()) cfg.motion = a->motion;
    if (!a->csv.empty()) cfg.csv = a->csv;
    if (!a->udp.empty()) cfg.udp = a->udp;
    if (!a->mavlink.empty()) cfg.mavlink = a->mavlink;
    if (!a->mavlink_profile.empty()) cfg.mavlink_profile = a->mavlink_profile;
    if (!a->trust.signing_key.empty()) cfg.mavlink_signing_key = a->trust.signing_key;
    if (a->trust.signing_link_id >= 0) cfg.mavlink_signing_link_id = a->trust.signing_link_id;
    if (a->trust.autopilot_system_id > 0) cfg.autopilot_system_id = a->trust.autopilot_system_id;
    if (a->trust.autopilot_component_id > 0) cfg.autopilot_component_id = a->trust.autopilot_component_id;
    if (!a->status.empty()) cfg.status = a->status;
    add_camera_factory(cfg);
    install_signal_handlers();
    report(live::run(cfg, g_stop), cfg.record_dir);
  });

  auto r = std::make_shared<Args>();
  auto* rec = app.add_subcommand("record", "Write a recording (egoflow live without estimate output)");
  rec->add_option("dir", r->record, "Recording directory to write")->required();
  rec->add_option("--config,-c", r->config, "egoflow.yaml")->required();
  rec->callback([r]() {
    live::LiveConfig cfg = live::read_config(r->config);
    cfg.record_dir = r->record;
    cfg.csv = "none";
    cfg.udp = "none";
    add_camera_factory(cfg);
    install_signal_handlers();
    const live::LiveSummary sum = live::run(cfg, g_stop);
    report(sum, cfg.record_dir);
    if (!sum.recording_error.empty()) throw CLI::RuntimeError(1);  // recording was the whole job
  });

  struct SensorArgs {
    std::string gyro, range;
    std::size_t count = 10;
    live::SensorPrintOptions opt;
  };
  auto s = std::make_shared<SensorArgs>();
  auto* sen = app.add_subcommand("sensors", "Bring-up: print readings of one sensor as CSV");
  auto* go = sen->add_option("--gyro", s->gyro, "i2c:/dev/i2c-1[:0x6b] or file:gyro.csv");
  auto* ro = sen->add_option("--range", s->range, "serial:/dev/ttyAMA0, pwm:gpiochip0:LINE or file:range.csv");
  go->excludes(ro);
  sen->add_option("--count,-n", s->count, "Readings to print")->capture_default_str();
  sen->add_option("--rate", s->opt.gyro.rate_hz, "Gyro output rate: 100, 200, 400, 800 Hz")->capture_default_str();
  sen->add_option("--full-scale", s->opt.gyro.full_scale_dps, "Gyro full scale: 245, 500, 2000 dps")->capture_default_str();
  sen->callback([s]() {
    if (s->gyro.empty() && s->range.empty()) throw CLI::ValidationError("sensors", "give --gyro URI or --range URI");
    install_signal_handlers();
    const bool gyro = !s->gyro.empty();
    const std::size_t n =
        live::print_sensor(gyro ? "gyro" : "range", gyro ? s->gyro : s->range, s->count, stdout, g_stop, s->opt);
    if (n < s->count) std::fprintf(stderr, "egoflow sensors: %zu of %zu readings%s\n", n, s->count, g_stop ? " (stopped)" : "");
  });
}

}  // namespace egoflow::tool
