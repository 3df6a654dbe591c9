// The live encoding source: rendered grey frames of known motion in, fields out, frame by frame;
// the recorded stream decodes to the same frames.
#include <catch2/catch.hpp>
#include <cmath>

#include "egoflow/egoflow.hpp"
#include "egoflow/ffmpeg/live_encoder.hpp"
#include "ffmpeg/x264_writer.hpp"
#include "support/recording_writer.hpp"

using namespace egoflow;
using namespace egoflow::testing;
using Catch::Matchers::Contains;

TEST_CASE("Live encoding: each pushed frame's field comes back at once, and is right", "[ffmpeg][live]") {
  const int w = 256, h = 192;
  ffmpeg::LiveEncoderOptions o;
  o.width_px = w;
  o.height_px = h;
  o.record_path = make_temp_dir("live") + "/flight.h264";
  ffmpeg::LiveEncoder enc(o);
  CHECK((enc.encoder() == "libx264" || enc.encoder() == "h264_v4l2m2m"));
  ffmpeg::VectorFrame f;
  const int frames = 8;
  for (int k = 0; k < frames; ++k) {
    const Sim2d T(1.0, 0.0, Eigen::Vector2d(2.75 * k, -1.25 * k));
    const auto img = render_luma(w, h, T);
    REQUIRE(enc.push(img.data(), w, k / 30.0, f));  // no delay: the field of this very frame
    CHECK(f.index == k);
    CHECK(f.t_s == Approx(k / 30.0));
    if (k == 0) {
      CHECK(f.status == Status::first_frame);
      continue;
    }
    REQUIRE(f.status == Status::ok);
    FieldFitWorkspace<float> ws(f.vectors.size());
    const auto r = fit_field_se2(MotionFieldView<float>(f.vectors.data(), f.vectors.size(), f.t_s), RansacOptions{}, ws);
    REQUIRE(r.ok());
    CHECK(r.model.translation().x() == Approx(2.75).margin(0.15));
    CHECK(r.model.translation().y() == Approx(-1.25).margin(0.15));
  }
  // The recorded stream is a normal H.264 file with the same frames.
  ffmpeg::H264Options ho;
  ho.format = "h264";
  ffmpeg::H264VectorSource back(o.record_path, ho);
  int n = 0;
  while (back.next(f)) ++n;
  CHECK(n == frames);
}

TEST_CASE("Live encoding: clear errors", "[ffmpeg][live][errors]") {
  ffmpeg::LiveEncoderOptions o;
  o.width_px = 255;
  o.height_px = 192;
  CHECK_THROWS_WITH(ffmpeg::LiveEncoder(o), Contains("even"));
  o.width_px = 256;
  o.encoder = "mpeg2";
  CHECK_THROWS_WITH(ffmpeg::LiveEncoder(o), Contains("unknown encoder"));
  o.encoder = "libx264";
  o.record_path = "/nonexistent/dir/x.h264";
  CHECK_THROWS_WITH(ffmpeg::LiveEncoder(o), Contains("/nonexistent/dir/x.h264"));
}

TEST_CASE("An encoder that holds frames back: every field still comes with its own frame's time", "[ffmpeg][live]") {
  // Each frame moves by its own amount (2 + 0.25·k px), so a field shows which frame it belongs to.
  const int w = 256, h = 192, frames = 12;
  auto run = [&](int hold, bool lookahead) {
    ffmpeg::LiveEncoderOptions o;
    o.width_px = w;
    o.height_px = h;
    o.hold_frames = hold;
    o.zerolatency = !lookahead;
    if (lookahead) o.encoder = "libx264";
    ffmpeg::LiveEncoder enc(o);
    std::vector<ffmpeg::VectorFrame> got;
    ffmpeg::VectorFrame f;
    double x = 0;
    std::size_t held = 0;
    for (int k = 0; k < frames; ++k) {
      x += 2.0 + 0.25 * k;
      const auto img = render_luma(w, h, Sim2d(1.0, 0.0, Eigen::Vector2d(x, 0.0)));
      if (!enc.push(img.data(), w, 0.5 + k / 30.0, f))
        ++held;
      else
        got.push_back(f);
      while (enc.pop(f)) got.push_back(f);
    }
    enc.flush();
    while (enc.pop(f)) got.push_back(f);
    return std::make_pair(got, held);
  };
  const auto [direct, direct_held] = run(0, false);
  const auto [delayed, delayed_held] = run(3, false);
  CHECK(direct_held == 0);
  CHECK(delayed_held == 3);  // the first three pushes gave nothing back
  REQUIRE(direct.size() == std::size_t(frames));
  REQUIRE(delayed.size() == std::size_t(frames));
  for (int k = 0; k < frames; ++k) {
    INFO("frame " << k);
    CHECK(delayed[std::size_t(k)].index == k);
    CHECK(delayed[std::size_t(k)].t_s == 0.5 + k / 30.0);  // shifted by nothing
    CHECK(delayed[std::size_t(k)].vectors.size() == direct[std::size_t(k)].vectors.size());
    for (std::size_t i = 0; i < std::min(delayed[std::size_t(k)].vectors.size(), direct[std::size_t(k)].vectors.size()); ++i)
      CHECK(delayed[std::size_t(k)].vectors[i].displacement_px == direct[std::size_t(k)].vectors[i].displacement_px);
  }
  // libx264 with its lookahead really holds frames; each field still shows its frame's motion.
  const auto [look, look_held] = run(0, true);
  CHECK(look_held > 0);
  REQUIRE(look.size() == std::size_t(frames));
  for (int k = 1; k < frames; ++k) {
    INFO("frame " << k);
    const auto& f = look[std::size_t(k)];
    CHECK(f.t_s == 0.5 + k / 30.0);
    if (f.vectors.empty()) continue;
    FieldFitWorkspace<float> ws(f.vectors.size());
    const auto r = fit_field_se2(MotionFieldView<float>(f.vectors.data(), f.vectors.size(), f.t_s), RansacOptions{}, ws);
    REQUIRE(r.ok());
    CHECK(r.model.translation().x() == Approx(2.0 + 0.25 * k).margin(0.3));
  }
}
