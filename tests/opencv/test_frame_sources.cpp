// Frame sources (image sequences, video files) and `--source frames` replay end to end.
#include <unistd.h>

#include <catch2/catch.hpp>
#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>

#include "egoflow/egoflow.hpp"
#include "egoflow/opencv/frame_source.hpp"
#include "egoflow/runtime/recording_sources.hpp"
#include "support/render.hpp"
#include "support/replay_score.hpp"

using namespace egoflow;
namespace fs = std::filesystem;

namespace {
std::string temp_dir(const std::string& name) {
  const fs::path p = fs::temp_directory_path() / ("egoflow_test_" + name + "_" + std::to_string(::getpid()));
  fs::remove_all(p);
  fs::create_directories(p);
  return p.string();
}
cv::Mat frame(int k, int w = 96, int h = 64) {
  const auto img = testing::render_luma(w, h, Sim2d::from_complex({1.0, 0.0}, {3.0 * k, 1.5 * k}));
  return cv::Mat(h, w, CV_8UC1, const_cast<std::uint8_t*>(img.data())).clone();
}
}  // namespace

TEST_CASE("Image sequences: directory in name order, printf pattern, times", "[opencv][frames]") {
  const std::string dir = temp_dir("seq");
  for (int k = 0; k < 4; ++k) {
    char name[64];
    std::snprintf(name, sizeof name, "/f_%03d.png", k + 1);
    REQUIRE(cv::imwrite(dir + name, frame(k)));
  }
  {  // the pattern starts at 1 when 0 does not exist; fps gives the times
    opencv::FrameSourceOptions o;
    o.fps = 10;
    auto src = opencv::open_image_sequence(dir + "/f_%03d.png", o);
    cv::Mat g;
    double t = -1;
    int n = 0;
    while (src->next(g, t)) {
      CHECK(t == Approx(0.1 * n));
      CHECK(cv::norm(g, frame(n), cv::NORM_INF) == 0);  // PNG is lossless
      ++n;
    }
    CHECK(n == 4);
  }
  {  // a directory, with the recording's own times
    opencv::FrameSourceOptions o;
    o.frame_times_s = {1.0, 1.04, 1.07, 1.1};
    auto src = opencv::open_image_sequence(dir, o);
    cv::Mat g;
    double t = 0;
    std::vector<double> ts;
    while (src->next(g, t)) ts.push_back(t);
    CHECK(ts == o.frame_times_s);
  }
}

TEST_CASE("Frame source errors name the file and what was expected", "[opencv][frames][errors]") {
  const std::string dir = temp_dir("seq_bad");
  CHECK_THROWS_WITH(opencv::open_image_sequence(dir), Catch::Contains("no images found"));
  CHECK_THROWS_WITH(opencv::open_image_sequence(dir + "/plain.png"), Catch::Contains("neither a directory"));
  CHECK_THROWS_WITH(opencv::open_video(dir + "/missing.mp4"), Catch::Contains("missing.mp4: no such file"));
  { std::ofstream(dir + "/garbage.mp4") << "not a video at all"; }
  CHECK_THROWS_WITH(opencv::open_video(dir + "/garbage.mp4"), Catch::Contains("garbage.mp4"));
  REQUIRE(cv::imwrite(dir + "/a.png", frame(0)));
  REQUIRE(cv::imwrite(dir + "/b.png", frame(1, 64, 64)));
  { std::ofstream(dir + "/c.png") << "broken"; }
  auto src = opencv::open_image_sequence(dir);
  cv::Mat g;
  double t;
  REQUIRE(src->next(g, t));
  CHECK_THROWS_WITH(src->next(g, t), Catch::Contains("b.png: 64x64, the sequence's first image is 96x64"));
  fs::remove(dir + "/b.png");
  auto src2 = opencv::open_image_sequence(dir);
  REQUIRE(src2->next(g, t));
  CHECK_THROWS_WITH(src2->next(g, t), Catch::Contains("c.png: cannot be read as an image"));
}

TEST_CASE("A recording's video through --source frames meets the agile-flight targets", "[opencv][e2e]") {
  runtime::ReplayOptions opt;
  opt.source = "frames";
  opt.sources = runtime::registry_with({opencv::add_sources});
  testing::check_agile_targets(testing::replay_and_score(std::string(EGOFLOW_TEST_DATA_DIR) + "/sample", opt));
}

TEST_CASE("A recording whose video.h264 is not a video is refused with the file named", "[opencv][errors]") {
  const std::string src = std::string(EGOFLOW_TEST_DATA_DIR) + "/sample";
  const std::string dir = temp_dir("wrong_size");
  for (const char* f : {"camera.yaml", "frames.pts", "gyro.csv", "range.csv"}) fs::copy(src + "/" + f, dir + "/" + f);
  { std::ofstream(dir + "/video.h264") << std::string(4096, '\x55'); }
  runtime::ReplayOptions opt;
  opt.source = "frames";
  opt.sources = runtime::registry_with({opencv::add_sources});
  CHECK_THROWS_WITH(runtime::replay(dir, opt, [](const EgoMotionEstimate&) {}), Catch::Contains("video.h264"));
}
