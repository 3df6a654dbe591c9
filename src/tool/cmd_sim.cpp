// egoflow sim --preset NAME --texture IMAGE --texel-m M --seconds S --seed N --out DIR [...]
// egoflow sim --list
#include <unistd.h>

#include <cstdio>
#include <memory>

#include "commands.hpp"
#include "modules.hpp"
#include "sim_module.hpp"

namespace egoflow::tool {

void add_sim(CLI::App& app) {
  auto* cmd = app.add_subcommand(
      "sim", "Render a flight over textured ground into a recording (video, Pi-style vectors, sensors, truth)");
  struct Args {
    sim::SimOptions o;
    std::string tilt = "multirotor", tile = "mirror", encoder = "x264";
    double exposure_ms = 4, jitter_ms = 0, gyro_bias_dps = 0, gyro_noise_dps = 0, range_noise_mm = 3;
    double readout_ms = 0, gyro_offset_ms = 0, gyro_walk_dps = 0, gyro_drift_dps = 0, vibration_deg = 0;
    std::vector<double> principal_px, misalignment_deg, slope_deg;
    bool list = false, quiet = false, no_attitude = false;
  };
  auto a = std::make_shared<Args>();
  sim::SimOptions& opt = a->o;
  a->gyro_bias_dps = opt.sensors.gyro_bias_sigma_rps * 180 / M_PI;
  a->gyro_noise_dps = opt.sensors.gyro_noise_rps * 180 / M_PI;
  cmd->add_flag("--list", a->list, "List the trajectory presets and exit");
  cmd->add_option("--out,-o", opt.out_dir, "Recording directory to write (created if missing)");
  cmd->add_option("--preset", opt.preset, "Trajectory preset (see --list)")->capture_default_str();
  cmd->add_option("--trajectory", opt.trajectory_path,
                  "Waypoint/trajectory CSV: t_s,x_m,y_m,height_m,yaw_rad[,roll_rad,pitch_rad] (a truth.csv works)");
  cmd->add_option("--tilt", a->tilt, "Attitude for a trajectory file without roll/pitch: multirotor (from acceleration) or level")
      ->check(CLI::IsMember({"multirotor", "level"}))
      ->capture_default_str();
  cmd->add_option("--seconds", opt.seconds, "Length of a preset flight")->capture_default_str();
  cmd->add_option("--seed", opt.seed, "Random seed (noise, sensors, dropped frames); same seed, same recording")
      ->capture_default_str();
  cmd->add_option("--camera", opt.camera_path, "camera.yaml with intrinsics and distortion (default 480x480, f = 530 px)");
  cmd->add_option("--fps", opt.fps, "Frame rate (default: the camera file's, else 30)");
  cmd->add_option("--texture", opt.ground.texture_path, "Ground image (grey is used); default a procedural texture");
  cmd->add_option("--texel-m", opt.ground.texel_m, "Ground size of one texture pixel, metres")->capture_default_str();
  cmd->add_option("--tile", a->tile, "How the image covers the ground: mirror or repeat")
      ->check(CLI::IsMember({"mirror", "repeat"}))
      ->capture_default_str();
  cmd->add_option("--contrast", opt.ground.contrast, "Texture contrast around mid-grey")->capture_default_str();
  auto* noise =
      cmd->add_option("--noise", opt.render.noise_dn, "Image noise, sigma in grey levels (--encoder pi: 5 unless given)")
          ->capture_default_str();
  cmd->add_option("--exposure-ms", a->exposure_ms, "Exposure time (motion blur); 0 for none")->capture_default_str();
  cmd->add_option("--supersample", opt.render.supersample, "Samples per pixel along each axis (1-4)")->capture_default_str();
  cmd->add_option("--brightness", opt.brightness_amplitude, "Brightness change: relative amplitude of a slow sinusoid")
      ->capture_default_str();
  cmd->add_option("--brightness-period", opt.brightness_period_s, "Period of the brightness change, s")->capture_default_str();
  cmd->add_option("--objects", opt.moving_objects, "Moving objects on the ground near the vehicle")->capture_default_str();
  cmd->add_option("--object-radius-m", opt.object_radius_m, "Radius of each moving object")->capture_default_str();
  cmd->add_option("--drop", opt.drop_probability, "Probability that a frame is lost")->capture_default_str();
  cmd->add_option("--jitter-ms", a->jitter_ms, "Capture-time jitter, sigma in ms")->capture_default_str();
  cmd->add_option("--x264-preset", opt.x264_preset, "libx264 speed preset")->capture_default_str();
  cmd->add_option("--crf", opt.crf, "libx264 constant quality")->capture_default_str();
  cmd->add_option("--encoder", a->encoder,
                  "Encoder model: x264 (its vectors rounded to the Pi's 2 px) or pi (plus what the Pi's encoder does: one-step "
                  "errors on static texture, a tail around moving objects, an I-frame every 60 frames, a cheap search; "
                  "the figures measured on a real Pi, issue 17)")
      ->check(CLI::IsMember({"x264", "pi"}))
      ->capture_default_str();
  cmd->add_option("--off-step-share", opt.pi.off_step_share, "--encoder pi: share of vector components one 2-px step off")
      ->check(CLI::Range(0.0, 1.0))
      ->capture_default_str();
  cmd->add_option("--intra-period", opt.pi.intra_period, "--encoder pi: an I-frame every this many frames (0: none)")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  cmd->add_option("--gyro-bias-dps", a->gyro_bias_dps, "Gyro bias: sigma of each axis' constant, deg/s")->capture_default_str();
  cmd->add_option("--gyro-noise-dps", a->gyro_noise_dps, "Gyro white noise per sample, deg/s")->capture_default_str();
  cmd->add_option("--range-noise-mm", a->range_noise_mm, "Range noise floor, mm (plus 0.5 % of the range)")
      ->capture_default_str();
  cmd->add_option("--no-echo", opt.sensors.range_no_echo_probability, "Share of range readings without echo")
      ->capture_default_str();
  cmd->add_flag("--no-attitude", a->no_attitude, "Do not write attitude.csv (no autopilot attitude)");
  // The real world's effects (issue 27); all off by default.
  cmd->add_option("--readout-ms", a->readout_ms, "Rolling shutter: time from the first row to the last, ms (0: global shutter)")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  cmd->add_flag("--bottom-up", opt.render.bottom_up, "Rolling shutter: the last row is read first");
  cmd->add_option("--gyro-offset-ms", a->gyro_offset_ms,
                  "Camera clock = gyro clock + this, ms (replay's gyro time offset): the gyro's stamps are this late")
      ->capture_default_str();
  cmd->add_option("--focal-error", opt.calibration_error.focal_rel,
                  "camera.yaml's focal length is (1 + this) times the one the frames were rendered with")
      ->capture_default_str();
  cmd->add_option("--principal-error-px", a->principal_px, "camera.yaml's principal point is off by X,Y px")
      ->delimiter(',')
      ->expected(2);
  cmd->add_option("--k1-error", opt.calibration_error.k1, "Added to camera.yaml's k1 (radial distortion)")->capture_default_str();
  cmd->add_option("--gyro-misalignment-deg", a->misalignment_deg,
                  "Gyro axes turned from the camera's: rotation vector X,Y,Z, deg")
      ->delimiter(',')
      ->expected(3);
  cmd->add_option("--gyro-scale-error", opt.sensors.gyro_scale_error, "The gyro reads (1 + this) times the rate")
      ->capture_default_str();
  cmd->add_option("--gyro-bias-walk-dps", a->gyro_walk_dps, "Random walk of the gyro bias, deg/s per sqrt(s), each axis")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  cmd->add_option("--gyro-bias-drift-dps", a->gyro_drift_dps, "Steady drift of the gyro bias, deg/s per s, every axis")
      ->capture_default_str();
  cmd->add_option("--vibration-deg", a->vibration_deg, "Vibration: roll/pitch amplitude, deg")->capture_default_str();
  cmd->add_option("--vibration-hz", opt.vibration.frequency_hz, "Vibration frequency, Hz")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  cmd->add_option("--slope-deg", a->slope_deg, "Ground sloping by X,Y deg along world x and y (not flat ground)")
      ->delimiter(',')
      ->expected(2);
  cmd->add_flag("--quiet,-q", a->quiet, "No progress bar");
  cmd->callback([a, noise]() {
    const auto* m = module<SimModule>("sim", "egoflow sim");
    if (a->list) {
      for (const auto& p : m->presets()) std::printf("%-8s %s\n", p.name.c_str(), p.description.c_str());
      return;
    }
    sim::SimOptions o = a->o;
    if (o.out_dir.empty()) throw CLI::RequiredError("--out");
    o.file_attitude = a->tilt == "level" ? sim::Attitude::level : sim::Attitude::multirotor;
    o.ground.mirror = a->tile == "mirror";
    o.render.exposure_s = a->exposure_ms * 1e-3;
    o.jitter_s = a->jitter_ms * 1e-3;
    o.sensors.gyro_bias_sigma_rps = a->gyro_bias_dps * M_PI / 180;
    o.sensors.gyro_noise_rps = a->gyro_noise_dps * M_PI / 180;
    o.sensors.range_noise_m = a->range_noise_mm * 1e-3;
    o.write_attitude = !a->no_attitude;
    const double deg = M_PI / 180;
    o.render.readout_s = a->readout_ms * 1e-3;
    o.sensors.gyro_time_offset_s = a->gyro_offset_ms * 1e-3;
    o.sensors.gyro_bias_walk_rps_per_sqrt_s = a->gyro_walk_dps * deg;
    o.sensors.gyro_bias_drift_rps_per_s = a->gyro_drift_dps * deg;
    o.vibration.amplitude_rad = a->vibration_deg * deg;
    if (a->principal_px.size() == 2) o.calibration_error.principal_px = {a->principal_px[0], a->principal_px[1]};
    if (a->misalignment_deg.size() == 3)
      o.sensors.gyro_misalignment_rad =
          deg * Eigen::Vector3d(a->misalignment_deg[0], a->misalignment_deg[1], a->misalignment_deg[2]);
    if (a->slope_deg.size() == 2) o.ground.slope_rad = deg * Eigen::Vector2d(a->slope_deg[0], a->slope_deg[1]);
    o.encoder = a->encoder == "pi" ? sim::EncoderModel::pi : sim::EncoderModel::x264;
    if (noise->count() > 0) o.pi.image_noise_dn = o.render.noise_dn;
    const bool tty = !a->quiet && isatty(STDERR_FILENO);
    const sim::SimSummary s = m->simulate(o, [&](std::size_t done, std::size_t total) {
      if (!tty || (done % 8 != 0 && done != total)) return;
      std::fprintf(stderr, "\rrendering %zu/%zu frames", done, total);
      if (done == total) std::fprintf(stderr, "\n");
    });
    std::printf("wrote %s: %zu frames (%zu dropped), path %.2f m, %s %s, in %.1f s\n", o.out_dir.c_str(), s.frames, s.dropped,
                s.path_length_m, s.encoder.c_str(), o.x264_preset.c_str(), s.seconds_wall);
    std::printf("encoder vectors against the true flow: median error %.2f px, %.1f %% of blocks off by > 4 px or intra\n",
                s.median_vector_error_px, 100.0 * s.outlier_share);
    // The truth a bias estimate is scored against (gyro.csv holds the biased readings only).
    const Eigen::Vector3d b0 = s.gyro_bias_rps / deg, b1 = s.gyro_bias_end_rps / deg;
    std::printf("gyro bias in its own axes: %.4f,%.4f,%.4f deg/s at the start, %.4f,%.4f,%.4f at the end\n", b0.x(), b0.y(),
                b0.z(), b1.x(), b1.y(), b1.z());
  });
}

}  // namespace egoflow::tool
