// The H.264 extractor against streams this test encodes with libx264 from rendered frames of
// known motion, and against damaged input. Quarter-pel vectors of a well-textured scene are within
// a fraction of a pixel of the truth; the tolerances below leave room for x264's rate-distortion
// choices (a vector may be pulled towards its predictor by up to ~1/4 px).
#include <unistd.h>

#include <algorithm>
#include <catch2/catch.hpp>
#include <cmath>
#include <fstream>
#include <thread>
#include <type_traits>

#include "egoflow/egoflow.hpp"
#include "egoflow/ffmpeg/h264_vectors.hpp"
#include "egoflow/ffmpeg/replay_source.hpp"
#include "ffmpeg/x264_writer.hpp"
#include "support/recording_writer.hpp"
#include "support/replay_score.hpp"

using namespace egoflow;
using namespace egoflow::testing;
using Catch::Matchers::Contains;

namespace {
constexpr int W = 320, H = 240;

struct Decoded {
  std::vector<ffmpeg::VectorFrame> frames;
  std::vector<std::string> warnings;
};

Decoded decode(const std::string& path, const ffmpeg::H264Options& o = {}) {
  ffmpeg::H264VectorSource src(path, o);
  Decoded d;
  ffmpeg::VectorFrame f;
  while (src.next(f)) d.frames.push_back(f);
  d.warnings = src.warnings();
  return d;
}

std::string encode(const std::string& name, int frames, const std::function<Sim2d(int)>& motion,
                   const std::string& params = "partitions=none:keyint=100000:min-keyint=100000:scenecut=0:me=umh:merange=64") {
  const std::string dir = make_temp_dir(name);
  const std::string path = dir + "/video.h264";
  write_h264(path, W, H, frames, motion, params);
  return path;
}

// Median per-vector error against the true motion of frame k.
double median_error(const ffmpeg::VectorFrame& f, const std::function<Sim2d(int)>& motion, int k) {
  const Sim2d prev_T_cur = motion(k - 1).inverse() * motion(k);
  std::vector<double> e;
  for (const auto& v : f.vectors) {
    const Eigen::Vector2d c = v.centre_px.cast<double>();
    const Eigen::Vector2d truth = prev_T_cur * c - c;
    e.push_back((v.displacement_px.cast<double>() - truth).norm());
  }
  std::nth_element(e.begin(), e.begin() + long(e.size() / 2), e.end());
  return e[e.size() / 2];
}
}  // namespace

TEST_CASE("Translation: sign, block centres, quarter-pel accuracy, first frame", "[ffmpeg]") {
  const auto motion = [](int k) { return Sim2d(1.0, 0.0, Eigen::Vector2d(3.25 * k, -1.75 * k)); };
  const auto d = decode(encode("translation", 8, motion));
  REQUIRE(d.frames.size() == 8);
  CHECK(d.frames[0].status == Status::first_frame);
  CHECK(d.frames[0].picture_type == 'I');
  CHECK(d.warnings.empty());
  for (int k = 1; k < 8; ++k) {
    const auto& f = d.frames[std::size_t(k)];
    REQUIRE(f.status == Status::ok);
    CHECK(f.picture_type == 'P');
    CHECK(f.vectors.size() > 200);  // 20×15 macroblocks, a few may be skipped or intra
    for (const auto& v : f.vectors) {
      CHECK(v.width_px == 16);
      CHECK(std::fmod(v.centre_px.x() - 7.5f, 16.0f) == 0.0f);  // pixel-centre coordinates of 16×16 blocks
      CHECK(v.weight == 1.0f);
    }
    // Content moves by −(3.25, −1.75) px in the image, so the vector to the previous frame is +.
    CHECK(median_error(f, motion, k) < 0.3);
    const auto fit = fit_field_se2(MotionFieldView<float>(f.vectors.data(), f.vectors.size(), 0.0), RansacOptions{},
                                   *std::make_unique<FieldFitWorkspace<float>>(f.vectors.size()));
    REQUIRE(fit.ok());
    CHECK(fit.model.translation().x() == Approx(3.25).margin(0.08));
    CHECK(fit.model.translation().y() == Approx(-1.75).margin(0.08));
  }
}

TEST_CASE("Containers (MKV, MP4) give their own timestamps, pipes work", "[ffmpeg]") {
  const auto motion = [](int k) { return Sim2d(1.0, 0.0, Eigen::Vector2d(-2.5 * k, 1.5 * k)); };
  const std::string dir = make_temp_dir("container");
  for (const char* ext : {".mkv", ".mp4"}) {
    const std::string path = dir + "/flight" + ext;
    write_h264(path, W, H, 6, motion);
    ffmpeg::H264VectorSource src(path);
    CHECK(src.info().container != "h264");
    ffmpeg::VectorFrame f;
    int k = 0;
    while (src.next(f)) {
      CHECK(f.t_s == Approx(k / 30.0).margin(1e-3));  // from the container, not invented
      if (k > 0) {
        REQUIRE(f.status == Status::ok);
        CHECK(median_error(f, motion, k) < 0.3);
      }
      ++k;
    }
    CHECK(k == 6);
  }
  // A pipe (as from a camera program): pipe:N, fed by another thread.
  const std::string raw = encode("pipe", 6, motion);
  std::ifstream in(raw, std::ios::binary);
  const std::string bytes((std::istreambuf_iterator<char>(in)), {});
  int fds[2];
  REQUIRE(pipe(fds) == 0);
  std::thread writer([&] {
    std::size_t off = 0;
    while (off < bytes.size()) {
      const ssize_t w = write(fds[1], bytes.data() + off, std::min<std::size_t>(4096, bytes.size() - off));
      if (w <= 0) break;
      off += std::size_t(w);
    }
    close(fds[1]);
  });
  const auto d = decode("pipe:" + std::to_string(fds[0]));
  writer.join();
  close(fds[0]);
  CHECK(d.frames.size() == 6);
  CHECK(median_error(d.frames[3], motion, 3) < 0.3);
}

TEST_CASE("Rotation and scale are recovered from the decoded vectors", "[ffmpeg]") {
  const Eigen::Vector2d c(W / 2.0 - 0.5, H / 2.0 - 0.5);
  auto about_centre = [c](double s, double th) {
    return Sim2d(1.0, 0.0, c) * Sim2d(s, th, Eigen::Vector2d::Zero()) * Sim2d(1.0, 0.0, -c);
  };
  const auto rot = [&](int k) { return about_centre(1.0, 0.015 * k); };
  const auto dr = decode(encode("rotation", 6, rot));
  const auto scl = [&](int k) { return about_centre(std::pow(1.012, k), 0.0); };
  const auto ds = decode(encode("scale", 6, scl));
  for (int k = 1; k < 6; ++k) {
    const auto& f = dr.frames[std::size_t(k)];
    FieldFitWorkspace<float> ws(f.vectors.size());
    const auto r = fit_field_se2(MotionFieldView<float>(f.vectors.data(), f.vectors.size(), 0.0), RansacOptions{}, ws);
    REQUIRE(r.ok());
    CHECK(double(r.model.angle()) == Approx(0.015).margin(6e-4));
    const auto& g = ds.frames[std::size_t(k)];
    FieldFitWorkspace<float> ws2(g.vectors.size());
    const auto s = fit_field_sim2(MotionFieldView<float>(g.vectors.data(), g.vectors.size(), 0.0), RansacOptions{}, ws2);
    REQUIRE(s.ok());
    CHECK(double(s.model.scale()) == Approx(1.012).margin(1e-3));
  }
}

TEST_CASE("Partitions smaller than 16x16 keep their centres, area weights and accuracy", "[ffmpeg]") {
  // A rotation with translation and all partition sizes allowed: x264 splits many macroblocks.
  const auto motion = [](int k) { return Sim2d(1.0, 0.004 * k, Eigen::Vector2d(2.5 * k, 0.75 * k)); };
  const auto d =
      decode(encode("partitions", 6, motion, "partitions=all:keyint=100000:min-keyint=100000:scenecut=0:me=umh:subme=7"));
  REQUIRE(d.frames.size() == 6);
  std::vector<double> small_err;
  for (std::size_t k = 1; k < d.frames.size(); ++k) {
    const Sim2d prev_T_cur = motion(int(k) - 1).inverse() * motion(int(k));
    for (const auto& v : d.frames[k].vectors) {
      CHECK((v.width_px == 4 || v.width_px == 8 || v.width_px == 16));
      CHECK(v.weight == Approx(v.width_px * v.height_px / 256.0f));
      // centre = top-left + half size, on the partition grid (pixel-centre coordinates)
      CHECK(std::fmod(v.centre_px.x() + 0.5f - v.width_px / 2.0f, float(v.width_px)) == 0.0f);
      CHECK(std::fmod(v.centre_px.y() + 0.5f - v.height_px / 2.0f, float(v.height_px)) == 0.0f);
      if (v.width_px < 16 || v.height_px < 16) {
        const Eigen::Vector2d c = v.centre_px.cast<double>();
        small_err.push_back((v.displacement_px.cast<double>() - (prev_T_cur * c - c)).norm());
      }
    }
  }
  INFO("partitions below 16x16: " << small_err.size());
  REQUIRE(small_err.size() > 50);
  std::nth_element(small_err.begin(), small_err.begin() + long(small_err.size() / 2), small_err.end());
  CHECK(small_err[small_err.size() / 2] < 0.5);  // their own vectors, at their own centres
}

TEST_CASE("Intra frames carry no vectors and say so", "[ffmpeg]") {
  const auto motion = [](int k) { return Sim2d(1.0, 0.0, Eigen::Vector2d(2.0 * k, 0.0)); };
  const auto d = decode(encode("intra", 12, motion, "partitions=none:keyint=5:min-keyint=5:scenecut=0"));
  REQUIRE(d.frames.size() == 12);
  std::size_t intra = 0;
  for (std::size_t k = 1; k < d.frames.size(); ++k)
    if (d.frames[k].picture_type == 'I') {
      ++intra;
      CHECK(d.frames[k].status == Status::intra_frame);
      CHECK(d.frames[k].vectors.empty());
    }
  CHECK(intra >= 2);
}

TEST_CASE("Multi-reference and B-frame streams are detected", "[ffmpeg]") {
  const auto motion = [](int k) { return Sim2d(1.0, 0.0, Eigen::Vector2d(2.0 * k, 0.0)); };
  const std::string dir = make_temp_dir("bframes");
  write_h264(dir + "/v.h264", W, H, 10, motion, "partitions=none:ref=3:bframes=2:b-adapt=0:keyint=100000");
  const auto d = decode(dir + "/v.h264");
  REQUIRE_FALSE(d.warnings.empty());
  bool refs = false, bframes = false;
  for (const auto& w : d.warnings)
    refs = refs || w.find("reference frames") != std::string::npos, bframes = bframes || w.find("B-frames") != std::string::npos;
  CHECK((refs || bframes));
}

TEST_CASE("Bad input: missing, not H.264, garbage, truncated", "[ffmpeg][errors]") {
  CHECK_THROWS_WITH(ffmpeg::H264VectorSource("/nonexistent/video.h264"),
                    Contains("/nonexistent/video.h264") && Contains("cannot open"));
  const std::string dir = make_temp_dir("bad");
  { std::ofstream(dir + "/text.h264") << "%YAML:1.0\nimage_width: 480\n"; }
  CHECK_THROWS_AS(decode(dir + "/text.h264"), ffmpeg::Error);
  {
    std::ofstream g(dir + "/garbage.h264", std::ios::binary);
    for (int i = 0; i < 20000; ++i) g.put(char((i * 2654435761u) >> 24));
  }
  try {
    const auto d = decode(dir + "/garbage.h264");
    CHECK(d.frames.size() <= 1);  // nothing decodable, no crash
  } catch (const ffmpeg::Error& e) {
    CHECK_THAT(std::string(e.what()), Contains("garbage.h264"));
  }
  // Truncated in the middle: the frames before the cut are delivered.
  const auto motion = [](int k) { return Sim2d(1.0, 0.0, Eigen::Vector2d(2.0 * k, 1.0 * k)); };
  const std::string full = encode("trunc", 10, motion);
  std::ifstream in(full, std::ios::binary);
  std::string bytes((std::istreambuf_iterator<char>(in)), {});
  // Cut inside the 5th P slice (NAL type 1 after a 00 00 01 start code).
  std::size_t cut = 0;
  for (std::size_t i = 0, slices = 0; i + 3 < bytes.size(); ++i)
    if (bytes[i] == 0 && bytes[i + 1] == 0 && bytes[i + 2] == 1 && (bytes[i + 3] & 0x1f) == 1 && ++slices == 5) {
      cut = i + 40;
      break;
    }
  REQUIRE(cut > 0);
  { std::ofstream(dir + "/cut.h264", std::ios::binary) << bytes.substr(0, cut); }
  const auto d = decode(dir + "/cut.h264");
  CHECK(d.frames.size() >= 5);  // the I frame and the 4 whole P frames
  CHECK(d.frames.size() < 10);
  for (std::size_t k = 1; k + 1 < d.frames.size(); ++k) CHECK(d.frames[k].status == Status::ok);
  // Garbage in the middle of a stream: skipped with a warning, frames on both sides delivered.
  std::string damaged = bytes;
  for (std::size_t i = bytes.size() / 2; i < bytes.size() / 2 + 200; ++i) damaged[i] = char(i * 7);
  { std::ofstream(dir + "/damaged.h264", std::ios::binary) << damaged; }
  const auto dd = decode(dir + "/damaged.h264");
  CHECK(dd.frames.size() >= 5);
  INFO("warnings: " << dd.warnings.size());
  REQUIRE_FALSE(dd.warnings.empty());
  CHECK_THAT(dd.warnings.front(), Catch::Contains("damaged.h264") && Catch::Contains("concealed"));
  // The concealed picture is not taken as a measurement.
  CHECK(std::count_if(dd.frames.begin(), dd.frames.end(), [](const auto& f) { return f.status == Status::bad_frame; }) >= 1);
}

TEMPLATE_TEST_CASE("The bundled sample through the h264 source equals the committed reference on every architecture",
                   "[ffmpeg][e2e]", float, double) {
  runtime::ReplayOptions opt;
  opt.source = "h264";
  opt.sources = runtime::registry_with({ffmpeg::add_sources});
  testing::check_sample_against_reference(opt, "h264", std::is_same_v<TestType, float>);
}

TEST_CASE("The bundled sample through the h264 source meets the agile-flight targets", "[ffmpeg][e2e]") {
  runtime::ReplayOptions opt;
  opt.source = "h264";
  opt.sources = runtime::registry_with({ffmpeg::add_sources});
  testing::check_agile_targets(testing::replay_and_score(std::string(EGOFLOW_TEST_DATA_DIR) + "/sample", opt));
}
