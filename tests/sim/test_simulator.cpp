// egoflow sim end to end: a rendered flight through the vectors, h264 and frames sources, scored
// against thresholds derived from the simulated noise; the files it writes; determinism; effects.
#include <sys/stat.h>

#include <catch2/catch.hpp>
#include <cmath>
#include <fstream>
#include <iterator>

#include "egoflow/ffmpeg/replay_source.hpp"
#include "egoflow/opencv/frame_source.hpp"
#include "egoflow/recorded/recording.hpp"
#include "egoflow/sim/simulator.hpp"
#include "support/recording_writer.hpp"
#include "support/replay_score.hpp"

using namespace egoflow;

namespace {

std::string slurp(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(f), {});
}

// A w×h camera at 30 fps, focal f, centred, with radial distortion k1; written as dir/cam.yaml.
std::string camera_yaml(const std::string& dir, int w, int h, double f, double k1) {
  recorded::write_camera_yaml(dir + "/cam.yaml", testing::pinhole_camera(w, h, f, k1));
  return dir + "/cam.yaml";
}

// A small camera keeps the tests in seconds: 320×240, f = 300 px (a 56° field like the Pi's), a
// little barrel distortion, undistorted by the pipeline.
std::string small_camera_yaml(const std::string& dir) { return camera_yaml(dir, 320, 240, 300, -0.05); }

sim::SimOptions flight_options(const std::string& name, double seconds) {
  const std::string base = testing::make_temp_dir(name);
  sim::SimOptions o;
  o.out_dir = base + "/rec";
  o.camera_path = small_camera_yaml(base);
  o.preset = "flight";
  o.seconds = seconds;
  o.seed = 11;
  o.x264_preset = "fast";
  o.ground.texel_m = 0.003;
  return o;
}

// What the simulated errors allow (per frame pair, at the flight's mean height h):
//   vision:   σ · h · fps / f / √(N/4)   — the per-vector error σ over a quarter of the blocks
//             (inliers, and their errors are not independent); σ is the encoder's (from the
//             simulator's own comparison with the true flow) and, for vectors.bin, its 2-px
//             rounding in quadrature (q/√12 per axis: the interval fit leaves no rounding bias,
//             only the rounding's noise);
//   gyro:     σ_g · h · √(fps / rate)     — rotation noise left over one interval.
// The per-frame velocity error then has σ_v = hypot(vision, gyro) per axis; its mean norm is
// ≈ 1.25·σ_v (Rayleigh), and the bound is twice that, 2.5·σ_v, so that a 2× regression fails.
// The blocks count as N/2 independent ones (inliers, errors shared between neighbours; N/4 for
// 2-px records). The
// gyro bias no longer enters: the stationary start gives it (tests/pipeline). Yaw RMS and final
// position are bounded by their measured values with the margin stated at each call.
struct Tolerance {
  double velocity_mps, yaw_dps;
};
Tolerance tolerance(const sim::SimOptions& o, const sim::SimSummary& s, double h, bool rounded) {
  const CameraModel<double> cam = recorded::read_camera_yaml(o.camera_path);
  const double fps = cam.fps, f = cam.focal();
  const double blocks = double((cam.width_px / 16) * (cam.height_px / 16));
  const double sigma_px = std::hypot(1.4826 * s.median_vector_error_px, rounded ? 2.0 / std::sqrt(12.0) : 0.0);
  // Rounding errors are shared by more neighbours (a smooth field rounds alike): N/4 there.
  const double vision = sigma_px * h * fps / f / std::sqrt(blocks / (rounded ? 4 : 2));
  const double gyro = o.sensors.gyro_noise_rps * std::sqrt(fps / o.sensors.gyro_rate_hz);
  (void)s;
  Tolerance t;
  t.velocity_mps = 2.5 * std::hypot(vision, gyro * h);
  return t;
}

// yaw_dps and position_m: the measured values with a margin below 2× (given at each call).
void check_score(const testing::ReplayScore& r, Tolerance tol, double yaw_dps, double position_m, double max_invalid = 0.02) {
  tol.yaw_dps = yaw_dps;
  const scoring::Score& s = r.score;
  INFO("mean " << s.mean_velocity_error_mps << " (tol " << tol.velocity_mps << ") yaw " << s.yaw_rate_rms_dps << " (tol "
               << tol.yaw_dps << ") pos " << s.final_position_error_m << " of " << s.path_length_m << " invalid "
               << s.invalid_share());
  CHECK(s.invalid_share() <= max_invalid);
  CHECK(s.mean_velocity_error_mps <= tol.velocity_mps);
  CHECK(s.yaw_rate_rms_dps <= tol.yaw_dps);
  CHECK(s.final_position_error_m <= position_m);
}

}  // namespace

// One 6-s flight, rendered once for all sections.
struct Flight {
  sim::SimOptions o = flight_options("sim_flight", 6);
  sim::SimSummary s = sim::simulate(o);
};
const Flight& flight() {
  static const Flight f;
  return f;
}

TEST_CASE("a simulated flight replays through all three motion sources within its noise", "[sim][e2e]") {
  const sim::SimOptions& o = flight().o;
  const sim::SimSummary& s = flight().s;
  const std::string dir = o.out_dir;
  REQUIRE(s.frames == 181);
  CHECK(s.dropped == 0);
  CHECK(s.encoder == "libx264");
  CHECK(s.median_vector_error_px < 0.5);
  const auto truth = recorded::read_truth(dir + "/truth.csv");
  double h_mean = 0;
  for (const auto& t : truth) h_mean += t.height_m / double(truth.size());

  SECTION("the files of the recording format") {
    const auto times = recorded::read_frames_pts(dir + "/frames.pts");
    CHECK(times.size() == s.frames);
    CHECK(truth.size() == s.frames);
    const CameraModel<double> cam = recorded::read_camera_yaml(dir + "/camera.yaml");
    CHECK(cam.k1 == Approx(-0.05));
    const InlineVectorLayout layout = InlineVectorLayout::h264(cam.width_px, cam.height_px);
    const std::string vec = slurp(dir + "/vectors.bin");
    REQUIRE(vec.size() == (s.frames - 1) * layout.bytes_per_frame());
    std::size_t odd = 0, big = 0;
    for (std::size_t k = 0; k < vec.size(); k += 4) {
      const int x = std::int8_t(vec[k]), y = std::int8_t(vec[k + 1]);
      odd += (x & 1) || (y & 1);
      big += std::abs(x) > 64 || std::abs(y) > 64;
    }
    CHECK(odd == 0);  // the Pi's 2-px resolution
    CHECK(big == 0);
    CHECK(slurp(dir + "/video.h264").substr(0, 4) == std::string("\0\0\0\1", 4));
    // Gyro: the exact body rate plus the drawn bias plus white noise of the given σ.
    const sim::Trajectory traj = sim::make_preset("flight", 6);
    recorded::CsvReader g(dir + "/gyro.csv", recorded::gyro_header());
    std::vector<double> v;
    Eigen::Vector3d sum = Eigen::Vector3d::Zero(), sum2 = Eigen::Vector3d::Zero();
    double n = 0;
    while (g.next(v)) {
      const Eigen::Vector3d e = Eigen::Vector3d(v[1], v[2], v[3]) - traj.body_rate_rps(v[0]);
      sum += e;
      sum2 += e.cwiseProduct(e);
      ++n;
    }
    CHECK(n == Approx(7 * 200).margin(2));
    const Eigen::Vector3d mean = sum / n;
    const double se = o.sensors.gyro_noise_rps / std::sqrt(n);
    CHECK((mean - s.gyro_bias_rps).cwiseAbs().maxCoeff() < 5 * se + 1e-7);
    for (int i = 0; i < 3; ++i)
      CHECK(std::sqrt(sum2[i] / n - mean[i] * mean[i]) == Approx(o.sensors.gyro_noise_rps).epsilon(0.1));
    // Range: inside the sonar's limits, 1 mm steps, noise of the given size, some no-echo readings.
    recorded::CsvReader r(dir + "/range.csv", recorded::range_header());
    double nr = 0, err2 = 0;
    int no_echo = 0;
    while (r.next(v)) {
      ++nr;
      CHECK(v[1] >= 0.3);
      CHECK(v[1] <= 5.0);
      CHECK(std::abs(v[1] * 1000 - std::round(v[1] * 1000)) < 1e-6);
      if (v[1] == 5.0) {
        ++no_echo;
        continue;
      }
      const sim::Pose p = traj.pose(v[0]);
      const double e = (v[1] - p.height_m() / p.world_R_cam()(2, 2)) / (0.003 + 0.005 * p.height_m());
      err2 += e * e;
    }
    CHECK(nr == Approx(70).margin(2));
    CHECK(std::sqrt(err2 / (nr - no_echo)) == Approx(1.0).margin(0.35));  // normalised noise; 70 samples
    CHECK(no_echo <= 5);
  }

  SECTION("vectors.bin (the Pi encoder's 2-px vectors)") {
    runtime::ReplayOptions ro;
    // measured 0.0179 m/s, 0.123 deg/s, 0.009 m
    check_score(testing::replay_and_score(dir, ro), tolerance(o, s, h_mean, true), 0.2, 0.015);
  }
  SECTION("video.h264 through FFmpeg") {
    runtime::ReplayOptions ro;
    ro.source = "h264";
    ro.sources = runtime::registry_with({ffmpeg::add_sources});
    // measured 0.0043 m/s, 0.124 deg/s, 0.009 m
    check_score(testing::replay_and_score(dir, ro), tolerance(o, s, h_mean, false), 0.2, 0.015);
  }
  SECTION("decoded frames through egoflow's block matching") {
    runtime::ReplayOptions ro;
    ro.source = "frames";
    ro.sources = runtime::registry_with({opencv::add_sources});
    // measured 0.0044 m/s, 0.137 deg/s, 0.005 m
    check_score(testing::replay_and_score(dir, ro), tolerance(o, s, h_mean, false), 0.22, 0.009);
  }
}

TEST_CASE("the simulator is deterministic for a seed", "[sim]") {
  sim::SimOptions a = flight_options("sim_det_a", 1);
  sim::SimOptions b = a;
  b.out_dir = testing::make_temp_dir("sim_det_b");
  sim::SimOptions c = a;
  c.out_dir = testing::make_temp_dir("sim_det_c");
  c.seed = 12;
  sim::simulate(a);
  sim::simulate(b);
  sim::simulate(c);
  for (const char* f :
       {"camera.yaml", "frames.pts", "video.h264", "vectors.bin", "gyro.csv", "range.csv", "attitude.csv", "truth.csv"}) {
    INFO(f);
    CHECK(slurp(a.out_dir + "/" + f) == slurp(b.out_dir + "/" + f));
  }
  CHECK(slurp(a.out_dir + "/gyro.csv") != slurp(c.out_dir + "/gyro.csv"));
  CHECK(slurp(a.out_dir + "/video.h264") != slurp(c.out_dir + "/video.h264"));  // image noise
}

TEST_CASE("dropped frames, jitter, brightness change and moving objects", "[sim][e2e]") {
  sim::SimOptions o = flight_options("sim_effects", 5);
  o.preset = "circles";
  o.drop_probability = 0.08;
  o.jitter_s = 0.002;
  o.brightness_amplitude = 0.15;
  o.brightness_period_s = 2;
  o.moving_objects = 2;
  o.object_radius_m = 0.08;
  o.write_attitude = false;
  const sim::SimSummary s = sim::simulate(o);
  CHECK(s.dropped > 0);
  CHECK(s.frames + s.dropped == 151);
  const auto times = recorded::read_frames_pts(o.out_dir + "/frames.pts");
  REQUIRE(times.size() == s.frames);
  double max_gap = 0, min_gap = 1;
  for (std::size_t k = 1; k < times.size(); ++k) {
    max_gap = std::max(max_gap, times[k] - times[k - 1]);
    min_gap = std::min(min_gap, times[k] - times[k - 1]);
  }
  CHECK(max_gap > 1.5 / 30);  // a lost frame shows in the times
  CHECK(min_gap > 0.3 / 30);  // jitter never reorders
  CHECK(min_gap < 0.99 / 30);
  struct stat st;
  CHECK(stat((o.out_dir + "/attitude.csv").c_str(), &st) != 0);
  // The objects' blocks disagree with the ground's motion.
  CHECK(s.outlier_share > 0.005);
  runtime::ReplayOptions ro;
  ro.source = "h264";
  ro.sources = runtime::registry_with({ffmpeg::add_sources});
  const auto r = testing::replay_and_score(o.out_dir, ro);
  CHECK(r.summary.pairs == s.frames - 1);
  check_score(r, tolerance(o, s, 0.8, false), 0.08, 0.012);  // measured 0.0032 m/s, 0.045 deg/s, 0.007 m
}

TEST_CASE("the fast agile flight: the Pi vectors' final position within max(1 %, 0.03 m)", "[sim][e2e]") {
  // 2.5 m/s with the heading along the path, S-turns of 45 deg/s, ~11 deg of bank, 1 -> 3 m: the
  // flight on which vectors.bin once drifted 1.3-1.5 % of the path. Two causes, both fixed: the
  // simulator's rounding put x264's ties (exactly odd pixels) away from zero, a +0.1 px bias on
  // every vector's magnitude that read as rotation; and a hovering start that rocks about x/y
  // hid the z bias from the stationary start, so it had to be learnt from the 2-px vision yaw
  // while the heading drifted (1° over the first 8 s).
  sim::SimOptions o = flight_options("sim_agile", 15);
  o.preset = "agile";
  o.seed = 3;
  const sim::SimSummary s = sim::simulate(o);
  REQUIRE(s.frames == 451);
  runtime::ReplayOptions ro;
  const auto r = testing::replay_and_score(o.out_dir, ro);
  const scoring::Score& sc = r.score;
  INFO("mean " << sc.mean_velocity_error_mps << " yaw " << sc.yaw_rate_rms_dps << " pos " << sc.final_position_error_m << " m of "
               << sc.path_length_m << " m (" << sc.final_position_error_pct() << " %)");
  CHECK(sc.invalid_share() == 0);
  CHECK(sc.final_position_error_m <= std::max(0.01 * sc.path_length_m, 0.03));
}

TEST_CASE("the Pi encoder model: a still scene's vectors carry the Pi's statistics", "[sim][pi]") {
  // Measured on a real Pi (issue 17): 3.3 % of a static scene's components one 2-px step off, a
  // tail around a moving person, an all-zero vectors block (vectors and SADs) every 60th frame.
  // x264 alone gives exact zeros there. The model: 2.8 % off-step plus x264's own at image noise 5.
  sim::SimOptions o = flight_options("sim_pi_still", 10);
  o.preset = "static";
  o.moving_objects = 1;
  o.object_radius_m = 0.08;  // 320×240 at f = 300 px sees 1.07 × 0.80 m: a person-sized share
  o.seed = 5;
  auto stats = [](const sim::SimOptions& opt, std::size_t& intra, double& off_share, double& zero_blocks) {
    const auto bytes = slurp(opt.out_dir + "/vectors.bin");
    const InlineVectorLayout layout = InlineVectorLayout::h264(320, 240);
    REQUIRE(bytes.size() == 300 * layout.bytes_per_frame());
    std::size_t comps = 0, off = 0, blocks = 0, zero = 0;
    intra = 0;
    for (std::size_t k = 0; k < 300; ++k) {
      const auto* rec = reinterpret_cast<const std::uint8_t*>(bytes.data()) + k * layout.bytes_per_frame();
      bool all_zero = true;
      for (std::size_t b = 0; b < layout.bytes_per_frame(); ++b) all_zero = all_zero && rec[b] == 0;
      if (all_zero) {
        ++intra;
        CHECK((k + 1) % 60 == 0);  // block k belongs to frame k + 1
        continue;
      }
      for (int r = 0; r < layout.mb_rows(); ++r)
        for (int c = 0; c < layout.mb_cols(); ++c) {
          const std::uint8_t* p = rec + (std::size_t(r) * std::size_t(layout.stride_records()) + std::size_t(c)) * 4;
          const int vx = std::int8_t(p[0]), vy = std::int8_t(p[1]);
          comps += 2;
          off += (std::abs(vx) == 2) + (std::abs(vy) == 2);
          ++blocks;
          zero += vx == 0 && vy == 0;
        }
    }
    off_share = double(off) / double(comps);
    zero_blocks = double(zero) / double(blocks);
  };
  std::size_t intra = 0;
  double off = 0, zero = 0;
  SECTION("x264: exact zeros on the ground, no I-frames") {
    sim::simulate(o);
    stats(o, intra, off, zero);
    CHECK(intra == 0);
    CHECK(off < 0.025);  // measured 0.018: the moving object's own blocks
  }
  SECTION("pi") {
    o.encoder = sim::EncoderModel::pi;
    const sim::SimSummary s = sim::simulate(o);
    REQUIRE(s.frames == 301);
    stats(o, intra, off, zero);
    INFO("off-step share " << off << ", zero blocks " << zero);
    CHECK(intra == 5);
    // 2.8 % modelled + ~0.5 % x264's own + the halo: at least the model's, at most twice the Pi's.
    CHECK(off > 0.028);
    CHECK(off < 0.066);
    CHECK(zero > 0.80);
    CHECK(zero < 0.95);
    // The vectors source bridges the all-zero blocks as intra_frame, never a measured standstill.
    std::size_t vec_intra = 0;
    runtime::replay(o.out_dir, runtime::ReplayOptions{},
                    [&](const EgoMotionEstimate& e) { vec_intra += e.status == Status::intra_frame; });
    CHECK(vec_intra == 5);
  }
}

namespace {
// Mean |v|, the last valid z bias, the I-frames bridged and the share of stationary frames.
struct StillRun {
  double mean_speed_mps = 0, bias_z_rps = 0, stationary_share = 0;
  std::size_t intra = 0, rows = 0;
};
StillRun run_still(const std::string& dir, const runtime::ReplayOptions& ro) {
  StillRun s;
  double sum = 0;
  std::size_t valid = 0, still = 0;
  runtime::replay(dir, ro, [&](const EgoMotionEstimate& e) {
    if (e.status == Status::first_frame) return;
    ++s.rows;
    if (e.status == Status::intra_frame) ++s.intra;
    if (!e.valid) return;
    sum += e.velocity_mps.norm();
    ++valid;
    if (e.flags & flag_stationary) ++still;
    s.bias_z_rps = e.gyro_bias_rps.z();
  });
  s.mean_speed_mps = valid ? sum / double(valid) : HUGE_VAL;
  s.stationary_share = valid ? double(still) / double(valid) : 0;
  return s;
}
}  // namespace

TEST_CASE("a still camera with the Pi encoder, a person walking through: no motion read, no bias learnt", "[sim][e2e][pi]") {
  // docs/encoder-statistics.md: the Pi's vectors are one step off in 3.3 % of a static scene's
  // components, with a tail around moving things and an I-frame every 60 frames. The truth is no
  // motion at all: both Pi sources must read <= 0.003 m/s at 1 m and learn no z bias beyond
  // 0.06 deg/s from a gyro that has none. Measured (seed 5): vectors 0.0000 m/s, −0.011 deg/s
  // (0.0022 m/s, 0.033 deg/s without the stationary detection; 0.0062, 0.099 without it and the
  // plain-fit guard), h264 0.0007 m/s, −0.011 deg/s (0.0023, 0.042 without the detection).
  // The camera: 640×480 at 30 fps, f = 600 px (at 320×240, f = 300 px, the plain fit
  // itself reads 0.005 m/s: half the blocks, half the focal length).
  sim::SimOptions o = flight_options("sim_pi_still_estimate", 10);
  o.camera_path = camera_yaml(o.out_dir.substr(0, o.out_dir.rfind('/')), 640, 480, 600, 0.0);
  o.preset = "static";
  o.encoder = sim::EncoderModel::pi;
  o.moving_objects = 1;
  o.object_radius_m = 0.15;
  o.seed = 5;
  o.sensors.gyro_bias_sigma_rps = 0;
  const sim::SimSummary s = sim::simulate(o);
  REQUIRE(s.frames == 301);
  for (const char* source : {"vectors", "h264"}) {
    DYNAMIC_SECTION(source) {
      runtime::ReplayOptions ro;
      ro.source = source;
      if (ro.source == "h264") ro.sources = runtime::registry_with({ffmpeg::add_sources});
      const StillRun r = run_still(o.out_dir, ro);
      INFO("mean " << r.mean_speed_mps << " m/s, bias " << r.bias_z_rps * 180 / M_PI << " deg/s, stationary "
                   << r.stationary_share);
      if (ro.source == "vectors") CHECK(r.intra == 5);  // the I-frames are bridged, never a measured standstill
      CHECK(r.mean_speed_mps <= 0.003);
      CHECK(std::abs(r.bias_z_rps) <= 0.06 * M_PI / 180);
      CHECK(r.stationary_share > 0.5);
      ro.estimator.stationary.enabled = false;  // the fit alone: at the plain fit's level
      const StillRun f = run_still(o.out_dir, ro);
      INFO("without the stationary detection: " << f.mean_speed_mps << " m/s, bias " << f.bias_z_rps * 180 / M_PI);
      CHECK(f.mean_speed_mps <= 0.003);
      CHECK(std::abs(f.bias_z_rps) <= 0.06 * M_PI / 180);
    }
  }
}

TEST_CASE("a bias-free gyro stays bias-free: heading within 1.5 deg over 30 s of agile flight", "[sim][e2e][pi]") {
  // On a real flight a gyro without bias drifted −3.8 … −6.2° in 31 s: the yaw-bias filter learnt a
  // bias from a vision yaw whose variance was under-stated. Measured here (Pi encoder model, this
  // file's 320×240 camera): max heading error 0.85 deg (vectors) / 1.35 (h264; its z bias wanders
  // within ±0.17 deg/s); 0.50 / 0.97 at 480×480 (README); bound 1.5 (the issue's).
  sim::SimOptions o = flight_options("sim_agile_nobias", 30);
  o.preset = "agile";
  o.seed = 3;
  o.encoder = sim::EncoderModel::pi;
  o.sensors.gyro_bias_sigma_rps = 0;
  sim::simulate(o);
  const auto truth = recorded::read_truth(o.out_dir + "/truth.csv");
  for (const char* source : {"vectors", "h264"}) {
    DYNAMIC_SECTION(source) {
      runtime::ReplayOptions ro;
      ro.source = source;
      if (ro.source == "h264") ro.sources = runtime::registry_with({ffmpeg::add_sources});
      double worst = 0;
      std::size_t k = 0;
      runtime::replay(o.out_dir, ro, [&](const EgoMotionEstimate& e) {
        while (k < truth.size() && truth[k].t_s < e.t_s - 1e-6) ++k;
        if (k >= truth.size() || std::abs(truth[k].t_s - e.t_s) > 1e-6) return;
        worst = std::max(worst, std::abs(std::remainder(e.yaw_rad - (truth[k].yaw_rad - truth.front().yaw_rad), 2 * M_PI)));
      });
      INFO("max heading error " << worst * 180 / M_PI << " deg");
      CHECK(worst * 180 / M_PI <= 1.5);
    }
  }
}
