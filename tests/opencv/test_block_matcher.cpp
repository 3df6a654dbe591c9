// BlockMatcher on rendered frames with known motion. Tolerances come from the image noise: a
// window of N pixels with smallest structure-tensor eigenvalue λ (per pixel) measures a shift with
// σ ≈ σ_noise·√2 / √(N·λ) (noise in both frames), plus the renderer's interpolation error.
#include <catch2/catch.hpp>
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <random>
#include <vector>

#include "egoflow/opencv/block_matcher.hpp"
#include "support/count_allocations.hpp"
#include "support/render.hpp"

using namespace egoflow;
using opencv::BlockMatcher;
using opencv::BlockStatus;

namespace {

constexpr int kW = 320, kH = 240;
constexpr double kNoise = 2.0;

cv::Mat render(const Sim2d& world_T_frame, int w = kW, int h = kH) {
  const auto img = testing::render_luma(w, h, world_T_frame);
  return cv::Mat(h, w, CV_8UC1, const_cast<std::uint8_t*>(img.data())).clone();
}

cv::Mat noisy(const cv::Mat& in, std::uint32_t seed, double sigma = kNoise) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> n(0.0, sigma);
  cv::Mat out = in.clone();
  for (auto it = out.begin<std::uint8_t>(); it != out.end<std::uint8_t>(); ++it)
    *it = cv::saturate_cast<std::uint8_t>(*it + n(rng));
  return out;
}

// The per-block noise σ of a shift measured over a 24×24 window of `img` (smallest eigenvalue of
// the mean-free structure tensor of central differences), the worst block of the image.
double worst_block_sigma(const cv::Mat& img, const BlockMatcher& m) {
  cv::Mat f, gx, gy;
  img.convertTo(f, CV_32F);
  cv::Sobel(f, gx, CV_32F, 1, 0, 1, 0.5, 0, cv::BORDER_REPLICATE);
  cv::Sobel(f, gy, CV_32F, 0, 1, 1, 0.5, 0, cv::BORDER_REPLICATE);
  double worst = 0;
  const int b = 24;
  for (int r = 0; r < m.rows(); ++r)
    for (int c = 0; c < m.cols(); ++c) {
      const int tx = std::clamp(c * 16 - 4, 0, img.cols - b), ty = std::clamp(r * 16 - 4, 0, img.rows - b);
      double sxx = 0, syy = 0, sxy = 0, sx = 0, sy = 0;
      for (int y = ty; y < ty + b; ++y)
        for (int x = tx; x < tx + b; ++x) {
          const double a = gx.at<float>(y, x), d = gy.at<float>(y, x);
          sxx += a * a, syy += d * d, sxy += a * d, sx += a, sy += d;
        }
      const double N = b * b;
      const double A = sxx - sx * sx / N, C = syy - sy * sy / N, B = sxy - sx * sy / N;
      const double lmin = 0.5 * (A + C) - std::sqrt(0.25 * (A - C) * (A - C) + B * B);
      worst = std::max(worst, kNoise * std::sqrt(2.0) / std::sqrt(lmin));
    }
  return worst;
}

struct Outcome {
  std::size_t valid = 0, wrong = 0;
  std::size_t in_view = 0;  ///< blocks whose 24-px window is inside the previous frame at the true motion
  double max_error = 0;
  Eigen::Vector2d mean_error = Eigen::Vector2d::Zero();
  std::vector<BlockStatus> status;
};

// Matches curr against prev and compares each valid block with prev_T_curr at its centre.
Outcome check(BlockMatcher& m, const cv::Mat& prev, const cv::Mat& curr, const Sim2d& prev_T_curr, double tol_px,
              const opencv::MatchPrediction& pred = {}) {
  std::vector<MotionVector<float>> out(m.blocks() ? m.blocks() : 4096);
  Outcome o;
  o.status.resize(out.size());
  REQUIRE(m.match(opencv::view(prev), opencv::view(curr), Span<MotionVector<float>>(out), Span<BlockStatus>(o.status), pred) ==
          Status::ok);
  for (std::size_t i = 0; i < m.blocks(); ++i) {
    const auto& mv = out[i];
    CHECK(mv.valid == (o.status[i] == BlockStatus::ok));
    const Eigen::Vector2d c = mv.centre_px.cast<double>(), p = prev_T_curr * c;
    if (p.x() >= 13 && p.y() >= 13 && p.x() <= prev.cols - 14 && p.y() <= prev.rows - 14) ++o.in_view;
    if (!mv.valid) continue;
    const Eigen::Vector2d e = mv.displacement_px.cast<double>() - (prev_T_curr * c - c);
    ++o.valid;
    o.mean_error += e;
    o.max_error = std::max(o.max_error, e.norm());
    if (e.norm() > tol_px) ++o.wrong;
  }
  if (o.valid) o.mean_error /= double(o.valid);
  return o;
}

Sim2d about_centre(double angle, double scale, Eigen::Vector2d shift, int w = kW, int h = kH) {
  const Eigen::Vector2d c(0.5 * (w - 1), 0.5 * (h - 1));
  const Sim2d r = Sim2d::from_complex(std::polar(scale, angle), Eigen::Vector2d::Zero());
  return Sim2d::from_complex(r.complex(), c - r * c + shift);
}

}  // namespace

TEST_CASE("SAD kernels agree with the reference for every width", "[opencv]") {
  std::mt19937 rng(5);
  std::vector<std::uint8_t> a(80 * 40), b(80 * 40);
  for (auto& v : a) v = std::uint8_t(rng());
  for (auto& v : b) v = std::uint8_t(rng());
  for (int w : {1, 7, 8, 15, 16, 17, 24, 32, 40})
    for (int h : {1, 8, 16, 32}) {
      INFO("w " << w << " h " << h);
      CHECK(opencv::sad_simd(a.data() + 3, 80, b.data() + 1, 80, w, h) ==
            opencv::sad_scalar(a.data() + 3, 80, b.data() + 1, 80, w, h));
    }
}

TEST_CASE("Known translations, whole and sub-pixel, are measured within the noise", "[opencv]") {
  const Sim2d world_T_prev = Sim2d::from_complex(std::polar(1.0, 0.4), Eigen::Vector2d(100, 40));
  const cv::Mat prev_clean = render(world_T_prev);
  BlockMatcher m;
  REQUIRE(m.configure(kW, kH) == Status::ok);
  const double sigma = worst_block_sigma(prev_clean, m);
  INFO("worst-block sigma " << sigma << " px");
  REQUIRE(sigma < 0.1);  // the test texture is textured everywhere
  const cv::Mat prev = noisy(prev_clean, 1);
  int seed = 2;
  for (const Eigen::Vector2d& t : {Eigen::Vector2d(0, 0), Eigen::Vector2d(3, 0), Eigen::Vector2d(0, -5),
                                   Eigen::Vector2d(7.25, -2.5), Eigen::Vector2d(-12.6, 9.4), Eigen::Vector2d(31.5, 20.75)}) {
    const Sim2d prev_T_curr = Sim2d::from_complex({1.0, 0.0}, t);
    const cv::Mat curr = noisy(render(world_T_prev * prev_T_curr), std::uint32_t(seed++));
    m.reset();
    // 5σ per block, plus 0.05 px for the renderer's interpolation (2×2 supersampling).
    const Outcome o = check(m, prev, curr, prev_T_curr, 5 * sigma + 0.05);
    INFO("t = " << t.transpose() << ", valid " << o.valid << ", max error " << o.max_error);
    // Blocks whose content left the image are out of range; the rest are measured.
    CHECK(o.valid >= o.in_view * 95 / 100);
    CHECK(o.wrong == 0);
    CHECK(o.mean_error.norm() < 0.02);  // no pull towards whole pixels
  }
}

TEST_CASE("Rotation and scale change are measured at every block centre", "[opencv]") {
  const Sim2d world_T_prev = Sim2d::from_complex(std::polar(1.0, -0.2), Eigen::Vector2d(-60, 15));
  const cv::Mat prev = noisy(render(world_T_prev), 11);
  BlockMatcher m;
  int seed = 12;
  for (const auto& [angle_deg, scale] : {std::pair{3.0, 1.0}, std::pair{-4.0, 1.0}, std::pair{0.0, 1.04}, std::pair{2.0, 0.97}}) {
    const Sim2d prev_T_curr = about_centre(angle_deg * M_PI / 180, scale, {4.0, -3.0});
    const cv::Mat curr = noisy(render(world_T_prev * prev_T_curr), std::uint32_t(seed++));
    m.reset();
    // A translation-only window measures a displacement inside the range the rotation and scale
    // spread over it: at most |A − I|·(half diagonal of the 24-px window) from the centre's.
    const double spread = std::max(std::abs(angle_deg * M_PI / 180), std::abs(scale - 1)) * 12 * std::sqrt(2.0);
    const Outcome o = check(m, prev, curr, prev_T_curr, spread + 0.3);
    INFO("angle " << angle_deg << " scale " << scale << " valid " << o.valid << " max error " << o.max_error);
    CHECK(o.valid >= o.in_view * 9 / 10);
    CHECK(o.wrong == 0);
    REQUIRE(m.stats().global_valid);
    CHECK(std::abs(m.stats().global_prev_T_curr_px.angle() - angle_deg * M_PI / 180) < 0.01);
    CHECK(std::abs(m.stats().global_prev_T_curr_px.scale() - scale) < 0.01);
  }
}

// The rotation a spin's field reads: a least-squares rotation about the image centre through
// every valid vector. A per-vector error that depends on the vector's sub-pixel fraction or on
// where the border moved the refinement window does not average out here: a spin's
// displacements grow from the centre out, so such errors read as a rotation scale (issue 27:
// with the border blocks' vectors reported at their block centre, not at the centre of the
// window that measured them, this read 0.8–1.4 % slow at every rate).
TEST_CASE("A spin's field reads the spin's rotation at every rate", "[opencv]") {
  const Sim2d world_T_prev = Sim2d::from_complex(std::polar(1.0, 0.3), Eigen::Vector2d(40, -25));
  const cv::Mat prev = render(world_T_prev);
  BlockMatcher m;
  std::vector<MotionVector<float>> out(4096);
  std::vector<BlockStatus> status(4096);
  const Eigen::Vector2d c(0.5 * (kW - 1), 0.5 * (kH - 1));
  for (double angle_deg : {0.25, 0.4, 0.5, 0.75, 1.0, 1.5}) {
    const double angle = angle_deg * M_PI / 180;
    const Sim2d prev_T_curr = about_centre(angle, 1.0, Eigen::Vector2d::Zero());
    const cv::Mat curr = render(world_T_prev * prev_T_curr);
    m.reset();
    REQUIRE(m.match(opencv::view(prev), opencv::view(curr), Span<MotionVector<float>>(out), Span<BlockStatus>(status)) ==
            Status::ok);
    double cross = 0, dot = 0;
    std::size_t n = 0;
    for (std::size_t i = 0; i < m.blocks(); ++i) {
      if (!out[i].valid) continue;
      const Eigen::Vector2d p = out[i].centre_px.cast<double>() - c, q = p + out[i].displacement_px.cast<double>();
      cross += p.x() * q.y() - p.y() * q.x();
      dot += p.dot(q);
      ++n;
    }
    const double read = std::atan2(cross, dot);
    INFO("spin " << angle_deg << " deg per frame: read " << read * 180 / M_PI << " deg from " << n << " blocks");
    REQUIRE(n > m.blocks() * 8 / 10);
    // Noise-free frames. What is left (measured: ≤ 0.32 % at 0.25–0.4°, ≤ 0.09 % above) is the
    // bilinear refinement's error periodic in the sub-pixel fraction, which small spins do not
    // sweep through evenly. 0.5 % of a 30 °/s spin is 0.15 °/s.
    CHECK(std::abs(read / angle - 1) < 0.005);
  }
}

TEST_CASE("Large motions near the ±64 px search range, and beyond it with a prediction", "[opencv]") {
  const int w = 480, h = 480;
  const Sim2d world_T_prev = Sim2d::from_complex(std::polar(1.0, 1.0), Eigen::Vector2d(7, 300));
  const cv::Mat prev = noisy(render(world_T_prev, w, h), 21);
  BlockMatcher m;
  int seed = 22;
  for (const Eigen::Vector2d& t : {Eigen::Vector2d(62, 0), Eigen::Vector2d(-44, 60.5), Eigen::Vector2d(-63, -63)}) {
    const Sim2d prev_T_curr = Sim2d::from_complex({1.0, 0.0}, t);
    const cv::Mat curr = noisy(render(world_T_prev * prev_T_curr, w, h), std::uint32_t(seed++));
    m.reset();
    const Outcome o = check(m, prev, curr, prev_T_curr, 0.3);
    INFO("t = " << t.transpose() << " valid " << o.valid);
    CHECK(o.valid >= o.in_view * 9 / 10);
    CHECK(o.wrong == 0);
  }
  // 100 px is beyond the range: found with a prediction, never wrong without one.
  const Sim2d far = Sim2d::from_complex({1.0, 0.0}, {100, -20});
  const cv::Mat curr = noisy(render(world_T_prev * far, w, h), 30);
  m.reset();
  const Outcome blind = check(m, prev, curr, far, 0.3);
  CHECK(blind.wrong <= blind.valid / 20);  // at most a stray block, rejected later by the fit
  opencv::MatchPrediction pred;
  pred.valid = true;
  pred.prev_T_curr_px = Sim2d::from_complex({1.0, 0.0}, {95, -15});  // 7 px off, as a gyro would be
  m.reset();
  const Outcome seeded = check(m, prev, curr, far, 0.3, pred);
  CHECK(seeded.valid >= seeded.in_view * 9 / 10);
  CHECK(seeded.wrong == 0);
}

TEST_CASE("Flat and edge-only blocks are marked flat, not matched to noise", "[opencv]") {
  BlockMatcher m;
  REQUIRE(m.configure(kW, kH) == Status::ok);
  // Uniform grey with noise.
  cv::Mat flat(kH, kW, CV_8UC1, cv::Scalar(120));
  std::vector<MotionVector<float>> out(m.blocks());
  std::vector<BlockStatus> st(m.blocks());
  REQUIRE(m.match(opencv::view(noisy(flat, 1)), opencv::view(noisy(flat, 2)), Span<MotionVector<float>>(out),
                  Span<BlockStatus>(st)) == Status::ok);
  for (std::size_t i = 0; i < m.blocks(); ++i) CHECK_FALSE(out[i].valid);
  CHECK(m.stats().ok == 0);
  // Vertical stripes: x is measurable, y is not (aperture problem) — flat, not valid.
  cv::Mat stripes(kH, kW, CV_8UC1);
  for (int y = 0; y < kH; ++y)
    for (int x = 0; x < kW; ++x) stripes.at<std::uint8_t>(y, x) = std::uint8_t(128 + 80 * std::sin(x * 0.31 + 0.002 * x * x));
  cv::Mat shifted;
  const cv::Mat shift_m = (cv::Mat_<double>(2, 3) << 1, 0, 3, 0, 1, 2);
  cv::warpAffine(stripes, shifted, shift_m, stripes.size(), cv::INTER_LINEAR, cv::BORDER_REFLECT101);
  m.reset();
  REQUIRE(m.match(opencv::view(noisy(stripes, 3)), opencv::view(noisy(shifted, 4)), Span<MotionVector<float>>(out),
                  Span<BlockStatus>(st)) == Status::ok);
  CHECK(m.stats().ok == 0);
  // Half textured, half flat ground (the flat part moves with the ground): the textured half
  // measured, the flat half flat.
  const Sim2d world_T_prev = Sim2d::from_complex({1.0, 0.0}, {5, 5});
  const Sim2d prev_T_curr = Sim2d::from_complex({1.0, 0.0}, {3.0, -1.5});  // whole pixels across the edge
  auto half_flat = [](const Sim2d& T) {
    cv::Mat img = render(T);
    for (int y = 0; y < kH; ++y)
      for (int x = 0; x < kW; ++x)
        if ((T * Eigen::Vector2d(x, y)).x() >= 5 + kW / 2) img.at<std::uint8_t>(y, x) = 40;
    return img;
  };
  const cv::Mat a = half_flat(world_T_prev), b = half_flat(world_T_prev * prev_T_curr);
  m.reset();
  const Outcome o = check(m, noisy(a, 5), noisy(b, 6), prev_T_curr, 0.3);
  CHECK(o.wrong == 0);
  std::size_t flat_right = 0, right = 0;
  for (int r = 0; r < m.rows(); ++r)
    for (int c = m.cols() / 2 + 1; c + 1 < m.cols(); ++c, ++right)
      flat_right += o.status[std::size_t(r * m.cols() + c)] == BlockStatus::flat ||
                    o.status[std::size_t(r * m.cols() + c)] == BlockStatus::out_of_range;  // top row: left the view
  CHECK(flat_right == right);
  CHECK(o.valid >= right * 8 / 10);  // the left (textured) half has as many blocks as the right
}

TEST_CASE("Repetitive texture is marked ambiguous, never reported wrong", "[opencv]") {
  // A 2-D periodic pattern (period 12 px) moved by 17 px: 17 and 5 px (and −7) match equally.
  auto pattern = [](double ox, double oy) {
    cv::Mat img(kH, kW, CV_8UC1);
    for (int y = 0; y < kH; ++y)
      for (int x = 0; x < kW; ++x) {
        const double u = (x + ox) * 2 * M_PI / 12, v = (y + oy) * 2 * M_PI / 12;
        img.at<std::uint8_t>(y, x) = cv::saturate_cast<std::uint8_t>(128 + 50 * std::sin(u) * std::cos(v) + 30 * std::sin(u + v));
      }
    return img;
  };
  const cv::Mat prev = noisy(pattern(0, 0), 1), curr = noisy(pattern(17, 0), 2);
  const Sim2d truth = Sim2d::from_complex({1.0, 0.0}, {17, 0});
  BlockMatcher m;
  const Outcome o = check(m, prev, curr, truth, 0.5);
  INFO("valid " << o.valid << " ambiguous " << m.stats().ambiguous);
  CHECK(o.wrong == 0);
  CHECK(m.stats().ambiguous >= m.blocks() * 8 / 10);
  // A prediction within a pixel of the truth resolves the aliases.
  opencv::MatchPrediction pred;
  pred.valid = true;
  pred.prev_T_curr_px = Sim2d::from_complex({1.0, 0.0}, {16.4, 0.5});
  m.reset();
  const Outcome p = check(m, prev, curr, truth, 0.5, pred);
  CHECK(p.wrong == 0);
  CHECK(p.valid >= m.blocks() / 2);
}

TEST_CASE("A brightness and contrast change between frames does not bias the vectors", "[opencv]") {
  // (With normalisation off, SAD would see the contrast change as a mismatch everywhere.)
  const Sim2d world_T_prev = Sim2d::from_complex(std::polar(1.0, 0.1), {30, -70});
  const Sim2d prev_T_curr = about_centre(0.01, 1.0, {-6.3, 4.6});
  // −20 % contrast and +30 grey levels (an exposure change; no clipping: 16..235 → 43..218).
  const cv::Mat prev = noisy(render(world_T_prev), 1);
  cv::Mat curr;
  render(world_T_prev * prev_T_curr).convertTo(curr, CV_8U, 0.8, 30.0);
  curr = noisy(curr, 2);
  BlockMatcher m;  // normalise_brightness on (the default); the refinement fits a per-block offset
  const Outcome o = check(m, prev, curr, prev_T_curr, 0.3);
  INFO("valid " << o.valid);
  CHECK(o.valid >= m.blocks() * 8 / 10);
  CHECK(o.wrong == 0);
  CHECK(o.mean_error.norm() < 0.03);
}

TEST_CASE("Bad frames give an error, not a crash", "[opencv][errors]") {
  BlockMatcher m;
  std::vector<MotionVector<float>> out(2000);
  const Span<MotionVector<float>> span(out);
  const cv::Mat a(kH, kW, CV_8UC1, cv::Scalar(0)), other(kH + 16, kW, CV_8UC1, cv::Scalar(0));
  CHECK(m.match(opencv::view(a), opencv::view(cv::Mat()), span) == Status::bad_frame);
  CHECK(m.match(opencv::GreyImage{}, opencv::view(a), span) == Status::bad_frame);
  CHECK(m.match(opencv::view(a), opencv::view(other), span) == Status::bad_frame);
  const cv::Mat colour(kH, kW, CV_8UC3, cv::Scalar(0, 0, 0));
  CHECK(opencv::view(colour).empty());
  CHECK(m.match(opencv::view(a), opencv::view(colour), span) == Status::bad_frame);
  const cv::Mat tiny(8, 8, CV_8UC1, cv::Scalar(0));
  BlockMatcher fresh;
  CHECK(fresh.match(opencv::view(tiny), opencv::view(tiny), span) == Status::bad_frame);
  CHECK(m.match(opencv::view(a), opencv::view(a), Span<MotionVector<float>>(out.data(), 3)) == Status::workspace_too_small);
  opencv::BlockMatcherOptions bad;
  bad.block_px = 12;
  CHECK(BlockMatcher(bad).configure(kW, kH) == Status::bad_frame);
  // A stride shorter than the row is refused.
  opencv::GreyImage v = opencv::view(a);
  v.stride_bytes = 10;
  CHECK(m.match(v, opencv::view(a), span) == Status::bad_frame);
}

TEST_CASE("Streaming: first frame, prediction from the previous pair, no allocation per frame", "[opencv]") {
  const Sim2d step = Sim2d::from_complex(std::polar(1.0, 0.004), {5.5, -2.25});
  BlockMatcher m;
  REQUIRE(m.configure(kW, kH) == Status::ok);
  std::vector<MotionVector<float>> out(m.blocks());
  std::vector<BlockStatus> st(m.blocks());
  std::vector<cv::Mat> frames;
  Sim2d world_T_frame = Sim2d::from_complex({1.0, 0.0}, {0, 0});
  for (int k = 0; k < 6; ++k, world_T_frame = world_T_frame * step)
    frames.push_back(noisy(render(world_T_frame), std::uint32_t(k)));
  CHECK(m.push(opencv::view(frames[0]), Span<MotionVector<float>>(out)) == Status::first_frame);
  CHECK(m.push(opencv::view(frames[1]), Span<MotionVector<float>>(out)) == Status::ok);
  const long before = testing::g_allocations.load();
  for (int k = 2; k < 6; ++k) {
    REQUIRE(m.push(opencv::view(frames[std::size_t(k)]), Span<MotionVector<float>>(out), Span<BlockStatus>(st)) == Status::ok);
    REQUIRE(m.stats().global_valid);
    CHECK(std::abs(m.stats().global_prev_T_curr_px.angle() - 0.004) < 0.002);
    std::size_t wrong = 0;
    for (const auto& mv : out) {
      const Eigen::Vector2d c = mv.centre_px.cast<double>();
      if (mv.valid && (mv.displacement_px.cast<double>() - (step * c - c)).norm() > 0.35) ++wrong;
    }
    CHECK(wrong == 0);
  }
  CHECK(testing::g_allocations.load() == before);  // (OpenCV's own cv::fastMalloc is not counted)
  m.reset();
  CHECK(m.push(opencv::view(frames[0]), Span<MotionVector<float>>(out)) == Status::first_frame);
}
