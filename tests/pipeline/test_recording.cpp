// The recording format: every bad input is a clear error naming the file and the line or byte
// offset; a missing gyro runs with a warning and a flag; and the whole chain on recordings.
#include <algorithm>
#include <catch2/catch.hpp>
#include <cstdio>
#include <fstream>
#include <functional>
#include <string>
#include <type_traits>

#include "egoflow/runtime/estimate_csv.hpp"
#include "egoflow/runtime/recording_sources.hpp"
#include "scoring.hpp"
#include "support/recording_writer.hpp"
#include "support/replay_score.hpp"

using namespace egoflow;
using namespace egoflow::testing;
using Catch::Matchers::Contains;

namespace {

const Trajectory kFlight = [](double t) {
  Pose p;
  p.centre_w = Eigen::Vector3d(0.5 * t, 0.2 * std::sin(t), -1.0);
  p.yaw = 0.3 * t;
  p.roll = 0.04 * std::sin(2 * M_PI * t);
  return p;
};

std::string fresh(const std::string& name, double seconds = 1.0) {
  const std::string dir = make_temp_dir(name);
  write_recording(dir, kFlight, seconds);
  return dir;
}

runtime::RunSummary run(const std::string& dir, runtime::ReplayOptions opt = runtime::ReplayOptions(),
                        std::vector<EgoMotionEstimate>* out = nullptr) {
  return runtime::replay(dir, opt, [&](const EgoMotionEstimate& e) {
    if (out) out->push_back(e);
  });
}

void write_file(const std::string& path, const std::string& text) { std::ofstream(path, std::ios::binary) << text; }

std::string read_file(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(f), {});
}

// Drops a file's last `bytes`, as a cut does.
void cut_tail(const std::string& path, std::size_t bytes) {
  const std::string s = read_file(path);
  write_file(path, s.substr(0, s.size() - bytes));
}

// Replaces line n (1-based) of a text file.
void replace_line(const std::string& path, int n, const std::string& line) {
  std::string s = read_file(path), out;
  int k = 1;
  std::size_t pos = 0;
  while (pos < s.size()) {
    const std::size_t e = s.find('\n', pos);
    const std::string cur = s.substr(pos, e == std::string::npos ? std::string::npos : e - pos);
    out += (k == n ? line : cur) + "\n";
    ++k;
    if (e == std::string::npos) break;
    pos = e + 1;
  }
  write_file(path, out);
}

}  // namespace

TEST_CASE("A synthetic recording replays end to end", "[recording]") {
  const std::string dir = fresh("ok", 2.0);
  std::vector<EgoMotionEstimate> est;
  const auto sum = run(dir, {}, &est);
  CHECK(sum.frames == 61);
  CHECK(sum.pairs == 60);
  CHECK(sum.valid == 60);
  CHECK(sum.warnings.empty());
  // Written and read back, then scored against truth.csv.
  const std::string csv = dir + "/est.csv";
  std::FILE* f = std::fopen(csv.c_str(), "wb");
  runtime::write_estimate_header(f);
  for (const auto& e : est) runtime::write_estimate_row(f, e);
  std::fclose(f);
  const auto s = scoring::score(recorded::read_truth(dir + "/truth.csv"), scoring::read_estimates(csv));
  CHECK(s.pairs == 60);
  CHECK(s.valid == 60);
  // 2-px records at 0.5 m/s and 1 m, fitted as intervals: measured 0.0011 m/s, 0.016 deg/s and
  // 0.6 mm; each bound fails a 2× regression.
  CHECK(s.mean_velocity_error_mps < 0.002);
  CHECK(s.yaw_rate_rms_dps < 0.03);
  CHECK(s.final_position_error_m < 0.0011);
}

TEST_CASE("score() by hand: truth in the interval's middle heading, yaw RMS, final position", "[recording][score]") {
  // Three truth frames, two intervals; the estimate of frame 0 is the first frame (not scored).
  const std::vector<recorded::TruthRow> truth{
      {0.0, 0.00, 0.00, 1, 0, 0, 0.0},
      {0.1, 0.10, 0.00, 1, 0, 0, 0.2},
      {0.2, 0.15, 0.05, 1, 0, 0, 0.6},
  };
  // Interval 1: chord (1, 0) m/s, middle heading 0.1 → (cos 0.1, −sin 0.1) = (0.995004, −0.099833);
  //   the estimate is off by (0.03, 0.04): error 0.05. True yaw rate 2 rad/s, estimate 2.1.
  // Interval 2: chord (0.5, 0.5) m/s, middle heading 0.4 → (0.655240, 0.265821); off by
  //   (0, −0.01): error 0.01. True yaw rate 4 rad/s, estimate 3.9.
  // Mean error 0.03, std √((0.05² + 0.01²)/2 − 0.03²) = 0.02; yaw RMS 0.1 rad/s = 5.729578 deg/s.
  // Final position: truth (0.15, 0.05) from a start at yaw 0, estimate (0.18, 0.01): 0.05 m of a
  // path of 0.1 + 0.05·√2 = 0.170711 m, 29.2893 %.
  const std::vector<scoring::EstimateRow> est{
      {0.0, 0, 0, 0, 0, 0, 0, false},
      {0.1, 1.025004, -0.059833, 2.1, 0.10, 0.0, 0.21, true},
      {0.2, 0.655240, 0.255821, 3.9, 0.18, 0.01, 0.60, true},
  };
  const auto s = scoring::score(truth, est);
  CHECK(s.pairs == 3);
  CHECK(s.matched == 2);
  CHECK(s.valid == 2);
  CHECK(s.mean_velocity_error_mps == Approx(0.03).margin(2e-6));
  CHECK(s.std_velocity_error_mps == Approx(0.02).margin(2e-5));
  CHECK(s.yaw_rate_rms_dps == Approx(5.729578).margin(1e-5));
  CHECK(s.final_position_error_m == Approx(0.05).margin(1e-9));
  CHECK(s.path_length_m == Approx(0.170711).margin(1e-6));
  CHECK(s.final_position_error_pct() == Approx(29.2893).margin(1e-3));
  CHECK(s.invalid_share() == Approx(1.0 / 3.0));

  // Across ±π the middle heading is the mean of the unwrapped yaws (3.1 and 3.1 + 0.083185 = π),
  // not of the wrapped ones (0): the chord (1, 0) reads (−1, 0) there.
  const std::vector<recorded::TruthRow> across{{0.0, 0, 0, 1, 0, 0, 3.1}, {0.1, 0.1, 0, 1, 0, 0, -3.1}};
  const auto w = scoring::score(across, {{0.1, -1.0, 0.0, 0.831853, 0, 0, 0, true}});
  CHECK(w.mean_velocity_error_mps < 1e-6);
  CHECK(w.yaw_rate_rms_dps < 1e-4);  // Δψ = 2π − 6.2 = 0.0831853 rad over 0.1 s
}

TEST_CASE("The inspection hook shows each pair's field and the fit's inliers", "[recording]") {
  const std::string dir = fresh("inspect", 1.0);
  // Corrupt a block region of frame 10's vectors: they must come back as outliers.
  std::string v = read_file(dir + "/vectors.bin");
  const InlineVectorLayout layout = InlineVectorLayout::h264(480, 480);
  const std::size_t frame10 = 9 * layout.bytes_per_frame();  // block k belongs to frame k + 1
  for (int r = 0; r < 5; ++r)
    for (int c = 0; c < 5; ++c) {
      const std::size_t at = frame10 + (std::size_t(r) * std::size_t(layout.stride_records()) + std::size_t(c)) * 4;
      v[at] = char(40);
      v[at + 1] = char(-40);
    }
  write_file(dir + "/vectors.bin", v);
  runtime::ReplayOptions opt;
  std::size_t calls = 0;
  opt.inspect = [&](const runtime::FieldInspection& fi) {
    ++calls;
    REQUIRE(fi.vectors->size() == 900);
    REQUIRE(fi.inliers->size() == 900);
    std::size_t n = 0;
    for (auto b : *fi.inliers) n += b;
    CHECK(n == fi.estimate->inliers);
    CHECK(fi.frame == calls);
    if (fi.frame == 10) {
      CHECK((*fi.vectors)[0].displacement_px.x() == 40.0f);
      for (int r = 0; r < 5; ++r)
        for (int c = 0; c < 5; ++c) CHECK((*fi.inliers)[std::size_t(r * 30 + c)] == 0);
      CHECK(n > 800);
    }
  };
  run(dir, opt);
  CHECK(calls == 30);
}

TEST_CASE("A recording cut at its end replays as far as its files agree, with one warning", "[recording][cut]") {
  // What a power loss or a SIGKILL while recording leaves: files ending mid-record, or a flush apart.
  std::vector<EgoMotionEstimate> whole;
  CHECK(run(fresh("cut_ref"), {}, &whole).frames == 31);
  struct Case {
    const char* name;
    std::function<void(const std::string&)> cut;
    std::size_t frames;
    std::vector<std::string> says;
  };
  const std::vector<Case> cases = {
      {"vectors.bin ends inside a frame",
       [](const std::string& d) { cut_tail(d + "/vectors.bin", 7); },
       30,
       {"vectors.bin: byte offset", "truncated frame", "frames.pts: lists 1 frame more than vectors.bin holds"}},
      {"frames.pts lists a frame more",
       [](const std::string& d) { write_file(d + "/frames.pts", read_file(d + "/frames.pts") + "1033.333\n"); },
       31,
       {"frames.pts: lists 1 frame more"}},
      {"frames.pts behind vectors.bin by two frames, its last line half written",
       [](const std::string& d) {
         const std::string p = read_file(d + "/frames.pts");
         std::size_t e = p.size() - 1;
         for (int k = 0; k < 2; ++k) e = p.rfind('\n', e - 1);
         write_file(d + "/frames.pts", p.substr(0, e + 1) + "9");  // "9" ms: half a time, not increasing
       },
       29,
       {"frames.pts:31: the last line is cut ('9')", "vectors.bin: holds 2 frames more than frames.pts lists"}},
      {"gyro.csv ends mid-line",
       [](const std::string& d) { cut_tail(d + "/gyro.csv", 12); },
       31,
       {"gyro.csv: byte offset", "the last line is cut"}},
      {"range.csv ends in NUL bytes (blocks allocated, never written)",
       [](const std::string& d) { write_file(d + "/range.csv", read_file(d + "/range.csv") + std::string(300, '\0')); },
       31,
       {"range.csv: byte offset", "NUL bytes"}},
  };
  for (const Case& c : cases) {
    DYNAMIC_SECTION(c.name) {
      const std::string dir = fresh("cut");
      c.cut(dir);
      std::vector<EgoMotionEstimate> est;
      const auto sum = run(dir, {}, &est);
      CHECK(sum.frames == c.frames);
      REQUIRE(!sum.warnings.empty());
      const std::string& w = sum.warnings.front();
      CHECK_THAT(w, Catch::Matchers::StartsWith("recording cut: " + dir + ": replaying " + std::to_string(c.frames) +
                                                " frames, the last whole one at "));
      for (const auto& part : c.says) CHECK_THAT(w, Contains(part));
      CHECK(std::count_if(sum.warnings.begin(), sum.warnings.end(),
                          [](const std::string& x) { return x.find("recording cut") != std::string::npos; }) == 1);
      // What is replayed is what the whole recording gives for those frames.
      REQUIRE(est.size() == c.frames - 1);
      for (std::size_t k = 0; k + 1 < est.size(); ++k) CHECK(est[k].velocity_mps == whole[k].velocity_mps);
    }
  }
}

TEST_CASE("Damage before the end of a recording is still an error", "[recording][errors]") {
  SECTION("vectors.bin and frames.pts apart by more than a cut") {
    const std::string dir = fresh("count", 3.0);  // 91 frames at 30 fps: a cut differs by at most 60
    std::string v = read_file(dir + "/vectors.bin");
    write_file(dir + "/vectors.bin", v.substr(0, v.size() / 90 * 20));
    CHECK_THROWS_WITH(run(dir), Contains("vectors.bin: holds 20 frames of vectors but frames.pts lists 91 frames") &&
                                    Contains("differs by at most 60"));
  }
  SECTION("a half-written line before the last one") {
    const std::string dir = fresh("middle");
    replace_line(dir + "/frames.pts", 10, "30");
    CHECK_THROWS_WITH(run(dir), Contains("frames.pts:10:") && Contains("does not increase"));
    const std::string d2 = fresh("middle_gyro");
    replace_line(d2 + "/gyro.csv", 10, "0.04,0.1");
    CHECK_THROWS_WITH(run(d2), Contains("gyro.csv:10:") && Contains("expected 4 fields, found 2"));
  }
  SECTION("the strict readers, given no Cut, refuse a cut file as before") {
    const std::string dir = fresh("strict");
    cut_tail(dir + "/vectors.bin", 7);
    CHECK_THROWS_WITH(recorded::InlineVectorReader(dir + "/vectors.bin", InlineVectorLayout::h264(480, 480)),
                      Contains("truncated frame"));
  }
}

TEST_CASE("Times that go backwards", "[recording][errors]") {
  const std::string dir = fresh("backwards");
  replace_line(dir + "/frames.pts", 5, "10.0");
  CHECK_THROWS_WITH(run(dir), Contains("frames.pts:5:") && Contains("does not increase"));
  const std::string d2 = fresh("backwards_gyro");
  replace_line(d2 + "/gyro.csv", 8, "-1.0,0,0,0");
  CHECK_THROWS_WITH(run(d2), Contains("gyro.csv:8:") && Contains("goes backwards"));
}

TEST_CASE("CSV lines with missing or non-numeric fields and NaN values", "[recording][errors]") {
  const std::string dir = fresh("csv");
  replace_line(dir + "/gyro.csv", 6, "-0.48,0.1,0.2");
  CHECK_THROWS_WITH(run(dir), Contains("gyro.csv:6:") && Contains("expected 4 fields, found 3"));
  replace_line(dir + "/gyro.csv", 6, "-0.48,0.1,abc,0.2");
  CHECK_THROWS_WITH(run(dir), Contains("gyro.csv:6:") && Contains("field 3") && Contains("'abc'"));
  replace_line(dir + "/gyro.csv", 6, "-0.48,0.1,nan,0.2");
  CHECK_THROWS_WITH(run(dir), Contains("gyro.csv:6:") && Contains("finite number"));
  replace_line(dir + "/gyro.csv", 6, "-0.48,0.1,0.2,0.3,0.4");
  CHECK_THROWS_WITH(run(dir), Contains("gyro.csv:6:") && Contains("found more"));
  const std::string d2 = fresh("csv_range");
  replace_line(d2 + "/range.csv", 3, "-0.3,");
  CHECK_THROWS_WITH(run(d2), Contains("range.csv:3:") && Contains("field 2"));
  const std::string d3 = fresh("csv_header");
  replace_line(d3 + "/attitude.csv", 1, "t,roll,pitch");
  CHECK_THROWS_WITH(run(d3), Contains("attitude.csv:1:") && Contains("t_s,roll_rad,pitch_rad"));
}

TEST_CASE("Range limits are the sensor's: a sonar that reads below 0.30 m", "[recording]") {
  // Every reading 0.25 m: below the HRLV-EZ4's minimum, so by default no frame has a height; a
  // sensor whose minimum is 0.10 m (ReplayOptions, replay --range-min, egoflow.yaml range.min_m)
  // gives every frame one.
  const std::string dir = fresh("range_limits");
  std::string text = "t_s,range_m\n";
  for (int i = 0; i < 20; ++i) text += std::to_string(-0.5 + 0.1 * i) + ",0.250\n";
  write_file(dir + "/range.csv", text);
  CHECK(run(dir).valid == 0);
  runtime::ReplayOptions opt;
  opt.estimator.range.min_range_m = 0.10;
  CHECK(run(dir, opt).valid == 30);
  // And the maximum: at 0.25 m a 0.20-m sensor has no echo.
  opt.estimator.range.max_range_m = 0.20;
  CHECK(run(dir, opt).valid == 0);
}

TEST_CASE("An unreadable camera.yaml", "[recording][errors]") {
  const std::string dir = fresh("yaml");
  write_file(dir + "/camera.yaml", "%YAML:1.0\n---\nimage_width: 480\nimage_height: 480\n");
  CHECK_THROWS_WITH(run(dir), Contains("camera.yaml") && Contains("camera_matrix"));
  write_file(dir + "/camera.yaml",
             "%YAML:1.0\nimage_width: 480\nimage_height: 480\ncamera_matrix: !!opencv-matrix\n"
             "   rows: 3\n   cols: 3\n   dt: d\n   data: [ 530., 0., 239.5, 0., oops, 239.5, 0., 0., 1. ]\n");
  CHECK_THROWS_WITH(run(dir), Contains("camera.yaml:8:") && Contains("'oops'"));
  write_file(dir + "/camera.yaml",
             "%YAML:1.0\nimage_width: 480\ncamera_matrix: !!opencv-matrix\n   rows: 3\n   data: [ 530., 0.\n");
  CHECK_THROWS_WITH(run(dir), Contains("camera.yaml:6:") && Contains("expected YAML"));  // the list never ends
  write_file(dir + "/camera.yaml", "this is not yaml at all\n");
  CHECK_THROWS_WITH(run(dir), Contains("camera.yaml:1:") && Contains("key: value"));
  write_file(dir + "/camera.yaml", std::string("\x00\x01\x02", 3));
  CHECK_THROWS_AS(run(dir), recorded::FormatError);
  std::remove((dir + "/camera.yaml").c_str());
  CHECK_THROWS_WITH(run(dir), Contains("camera.yaml: cannot open"));
}

TEST_CASE("A missing gyro.csv runs uncompensated with a warning, a missing range.csv needs --height", "[recording]") {
  const std::string dir = fresh("nogyro");
  std::remove((dir + "/gyro.csv").c_str());
  std::vector<EgoMotionEstimate> est;
  const auto sum = run(dir, {}, &est);
  REQUIRE(sum.warnings.size() == 1);
  CHECK_THAT(sum.warnings[0], Contains("gyro.csv"));
  CHECK(std::all_of(est.begin(), est.end(), [](const EgoMotionEstimate& e) { return (e.flags & flag_gyro_uncompensated) != 0; }));

  const std::string d2 = fresh("norange");
  std::remove((d2 + "/range.csv").c_str());
  CHECK_THROWS_WITH(run(d2), Contains("range.csv") && Contains("--height"));
  runtime::ReplayOptions opt;
  opt.estimator.fixed_height_m = 1.0;  // the one place a fixed height is set
  est.clear();
  CHECK(run(d2, opt, &est).valid == 30);
  CHECK((est[0].flags & flag_fixed_height) != 0);
}

TEMPLATE_TEST_CASE("The bundled sample's estimates equal the committed reference on every architecture", "[recording][e2e]",
                   float, double) {
  testing::check_sample_against_reference(runtime::ReplayOptions{}, "vectors", std::is_same_v<TestType, float>);
}

TEST_CASE("The bundled sample recording meets the accuracy targets", "[recording][e2e]") {
  const std::string dir = std::string(EGOFLOW_TEST_DATA_DIR) + "/sample";
  for (const bool single : {false, true}) {
    runtime::ReplayOptions opt;
    opt.single_precision = single;
    std::vector<scoring::EstimateRow> rows;
    const auto sum = runtime::replay(dir, opt, [&](const EgoMotionEstimate& e) {
      rows.push_back({e.t_s, e.velocity_mps.x(), e.velocity_mps.y(), e.yaw_rate_rps, e.x_m, e.y_m, e.yaw_rad, e.valid});
    });
    const auto s = scoring::score(recorded::read_truth(dir + "/truth.csv"), rows);
    INFO((single ? "float" : "double") << ": mean " << s.mean_velocity_error_mps << " yaw " << s.yaw_rate_rms_dps << " pos "
                                       << s.final_position_error_pct() << " %");
    CHECK(sum.pairs == 599);
    // aero_flight: the 2-px floor is 0.0117 m/s; the target is within 0.0035 of it.
    CHECK(s.mean_velocity_error_mps <= 0.0117 + 0.0035);
    CHECK(s.yaw_rate_rms_dps <= 0.1);  // the target is 0.3; measured 0.069 in both precisions
    CHECK(s.invalid_share() <= 0.02);
    // The target: ≤ max(1 % of the path, 0.03 m) (measured 0.59 %, 0.148 m of 25 m).
    CHECK((s.final_position_error_pct() <= 1.0 || s.final_position_error_m <= 0.03));
  }
}
