// egoflow's block matcher against OpenCV's optical flow on the same 480×480 frame pairs, one process.
// Frames: two textures (procedural value noise; the bundled sample's aerial photo magnified 2×)
// under a known similarity per pair (translation up to ±24 px, rotation ±3°, scale ±2 %), with
// Gaussian image noise σ = 2 grey levels. Every method reports the vector of each 16×16 block
// centre (30×30 grid) from the current frame to the previous one:
//  - egoflow BlockMatcher (its own invalid blocks excluded from the error, share reported),
//  - cv::DISOpticalFlow ULTRAFAST and FAST, dense flow sampled at the block centres,
//  - cv::calcOpticalFlowPyrLK on the block centres (21×21 window, 3 levels; status-0 points excluded).
// Error: mean end-point error (px) against the true motion. Time: median over 5 runs of the mean
// per pair. Last line: ratio_vs_dis_ultrafast=<DIS ULTRAFAST time / egoflow time>.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <functional>
#include <opencv2/imgproc.hpp>
#include <opencv2/video/tracking.hpp>
#include <opencv2/videoio.hpp>
#include <random>
#include <string>
#include <vector>

#include "egoflow/opencv/block_matcher.hpp"
#include "support/render.hpp"

using namespace egoflow;

namespace {

constexpr int kSize = 480, kBlock = 16, kPairs = 40;

struct Pair {
  cv::Mat prev, curr;
  Sim2d prev_T_curr;
};

cv::Mat add_noise(const cv::Mat& in, std::mt19937& rng) {
  cv::Mat out(in.size(), CV_8UC1);
  std::normal_distribution<double> n(0.0, 2.0);
  for (int y = 0; y < in.rows; ++y)
    for (int x = 0; x < in.cols; ++x)
      out.at<std::uint8_t>(y, x) = cv::saturate_cast<std::uint8_t>(in.at<std::uint8_t>(y, x) + n(rng));
  return out;
}

// world_T_prev of pair i: a random placement (the procedural ground is unbounded), or a rotation
// about the image centre only (the photo is not).
std::vector<Pair> make_pairs(const std::function<cv::Mat(const Sim2d&)>& render, std::uint32_t seed, bool bounded) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> t(-24, 24), r(-3 * M_PI / 180, 3 * M_PI / 180), s(-0.02, 0.02);
  std::vector<Pair> pairs;
  const Eigen::Vector2d c(0.5 * (kSize - 1), 0.5 * (kSize - 1));
  for (int i = 0; i < kPairs; ++i) {
    // world_T_prev is a random placement; prev_T_curr a random motion about the image centre.
    const Sim2d spin = Sim2d::from_complex(std::polar(1.0, 0.3 * i), Eigen::Vector2d::Zero());
    const Sim2d world_T_prev = bounded ? Sim2d::from_complex(spin.complex(), c - spin * c)
                                       : Sim2d::from_complex(spin.complex(), Eigen::Vector2d(37.0 * i, -21.0 * i));
    const Sim2d about = Sim2d::from_complex(std::polar(1.0 + s(rng), r(rng)), Eigen::Vector2d::Zero());
    const Eigen::Vector2d shift(t(rng), t(rng));
    const Sim2d prev_T_curr = Sim2d::from_complex(about.complex(), c - about * c + shift);
    pairs.push_back({add_noise(render(world_T_prev), rng), add_noise(render(world_T_prev * prev_T_curr), rng), prev_T_curr});
  }
  return pairs;
}

Eigen::Vector2d centre(int i) { return {(i % 30) * kBlock + 7.5, (i / 30) * kBlock + 7.5}; }

struct Result {
  double ms = 0, epe = 0, coverage = 0;
  double epe_on_reference = 0;  ///< over the blocks the reference method (egoflow) reported
};

// One method: fills `d` (curr → prev displacement per block) and `ok`.
using Method = std::function<void(const Pair&, std::vector<Eigen::Vector2d>& d, std::vector<char>& ok)>;

// `reference`: per pair, the blocks egoflow reported; filled when empty.
Result run(const std::vector<Pair>& pairs, const Method& m, std::vector<std::vector<char>>& reference) {
  std::vector<Eigen::Vector2d> d(900);
  std::vector<char> ok(900);
  std::vector<double> times;
  double err = 0, n = 0, total = 0, err_ref = 0, n_ref = 0;
  const bool fill = reference.empty();
  for (int rep = 0; rep < 5; ++rep) {
    double t = 0;
    for (const Pair& p : pairs) {
      const auto t0 = std::chrono::steady_clock::now();
      m(p, d, ok);
      t += std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
      if (rep > 0) continue;
      if (fill) reference.push_back(ok);
      const std::vector<char>& ref = reference[std::size_t(&p - pairs.data())];
      for (int i = 0; i < 900; ++i) {
        total += 1;
        const Eigen::Vector2d truth = p.prev_T_curr * centre(i) - centre(i);
        const double e = (d[std::size_t(i)] - truth).norm();
        if (ok[std::size_t(i)]) {
          err += e;
          n += 1;
        }
        if (ref[std::size_t(i)] && ok[std::size_t(i)]) {
          err_ref += e;
          n_ref += 1;
        }
      }
    }
    times.push_back(t / double(pairs.size()));
  }
  std::sort(times.begin(), times.end());
  return {times[2], n > 0 ? err / n : 0, n / total, n_ref > 0 ? err_ref / n_ref : 0};
}

Eigen::Vector2d sample(const cv::Mat& flow, const Eigen::Vector2d& p) {
  // Bilinear sample of a CV_32FC2 flow field at a sub-pixel point.
  const int x = int(p.x()), y = int(p.y());
  const double fx = p.x() - x, fy = p.y() - y;
  auto at = [&](int yy, int xx) {
    const cv::Vec2f v = flow.at<cv::Vec2f>(std::min(yy, flow.rows - 1), std::min(xx, flow.cols - 1));
    return Eigen::Vector2d(v[0], v[1]);
  };
  return (1 - fy) * ((1 - fx) * at(y, x) + fx * at(y, x + 1)) + fy * ((1 - fx) * at(y + 1, x) + fx * at(y + 1, x + 1));
}

}  // namespace

int main() {
  cv::setNumThreads(1);  // every method on one core, as the sensor would run
  std::vector<std::pair<std::string, std::vector<Pair>>> sets;
  sets.emplace_back("procedural", make_pairs(
                                      [](const Sim2d& T) {
                                        const auto img = testing::render_luma(kSize, kSize, T);
                                        return cv::Mat(kSize, kSize, CV_8UC1, const_cast<std::uint8_t*>(img.data())).clone();
                                      },
                                      1, false));
  cv::Mat photo;
  {
    cv::VideoCapture cap(std::string(EGOFLOW_SAMPLE_DIR) + "/video.h264", cv::CAP_FFMPEG);
    cv::Mat bgr;
    if (cap.read(bgr)) cv::cvtColor(bgr, photo, cv::COLOR_BGR2GRAY);
  }
  if (!photo.empty()) {
    // The frame shows a 240×240 part of the photo magnified 2× (inside it for every motion used).
    sets.emplace_back("sample photo",
                      make_pairs(
                          [&](const Sim2d& T) {
                            const Sim2d photo_T_frame = Sim2d::from_complex(std::polar(0.5, 0.0), Eigen::Vector2d(120, 120)) * T;
                            const auto M = photo_T_frame.matrix();
                            cv::Mat A = (cv::Mat_<double>(2, 3) << M(0, 0), M(0, 1), M(0, 2), M(1, 0), M(1, 1), M(1, 2));
                            cv::Mat out;
                            cv::warpAffine(photo, out, A, cv::Size(kSize, kSize), cv::INTER_LINEAR | cv::WARP_INVERSE_MAP,
                                           cv::BORDER_REFLECT101);
                            return out;
                          },
                          2, true));
  }

  opencv::BlockMatcher matcher;
  std::vector<MotionVector<float>> field(900);
  const Method egoflow_m = [&](const Pair& p, std::vector<Eigen::Vector2d>& d, std::vector<char>& ok) {
    matcher.reset();  // no prediction from the previous pair: pairs are independent
    matcher.match(opencv::view(p.prev), opencv::view(p.curr), Span<MotionVector<float>>(field));
    for (int i = 0; i < 900; ++i) {
      d[std::size_t(i)] = field[std::size_t(i)].displacement_px.cast<double>();
      ok[std::size_t(i)] = field[std::size_t(i)].valid;
    }
  };
  auto dis_method = [](int preset) {
    auto dis = cv::DISOpticalFlow::create(preset);
    auto flow = std::make_shared<cv::Mat>();
    return Method([dis, flow](const Pair& p, std::vector<Eigen::Vector2d>& d, std::vector<char>& ok) {
      dis->calc(p.curr, p.prev, *flow);  // flow at current pixels towards the previous frame
      for (int i = 0; i < 900; ++i) {
        d[std::size_t(i)] = sample(*flow, centre(i));
        ok[std::size_t(i)] = 1;
      }
    });
  };
  std::vector<cv::Point2f> pts(900), found;
  for (int i = 0; i < 900; ++i) pts[std::size_t(i)] = cv::Point2f(float(centre(i).x()), float(centre(i).y()));
  std::vector<std::uint8_t> status;
  std::vector<float> errs;
  const Method lk = [&](const Pair& p, std::vector<Eigen::Vector2d>& d, std::vector<char>& ok) {
    cv::calcOpticalFlowPyrLK(p.curr, p.prev, pts, found, status, errs, cv::Size(21, 21), 3);
    for (int i = 0; i < 900; ++i) {
      d[std::size_t(i)] = {found[std::size_t(i)].x - pts[std::size_t(i)].x, found[std::size_t(i)].y - pts[std::size_t(i)].y};
      ok[std::size_t(i)] = status[std::size_t(i)] != 0;
    }
  };

  std::printf("480x480, 30x30 blocks, %d pairs per texture, noise sigma 2, one thread\n\n", kPairs);
  std::printf(
      "| texture | method | time per pair (ms) | mean end-point error (px) | on egoflow's valid blocks (px) | blocks reported "
      "|\n");
  std::printf("|---|---|---:|---:|---:|---:|\n");
  double ego_ms = 0, dis_ms = 0;
  for (const auto& [name, pairs] : sets) {
    const std::pair<const char*, Method> methods[] = {{"egoflow BlockMatcher", egoflow_m},
                                                      {"DIS ULTRAFAST", dis_method(cv::DISOpticalFlow::PRESET_ULTRAFAST)},
                                                      {"DIS FAST", dis_method(cv::DISOpticalFlow::PRESET_FAST)},
                                                      {"PyrLK 21x21, 3 levels", lk}};
    std::vector<std::vector<char>> reference;  // egoflow runs first
    for (const auto& [mname, m] : methods) {
      const Result r = run(pairs, m, reference);
      std::printf("| %s | %s | %.3f | %.4f | %.4f | %.1f %% |\n", name.c_str(), mname, r.ms, r.epe, r.epe_on_reference,
                  100 * r.coverage);
      if (std::string(mname) == "egoflow BlockMatcher") ego_ms += r.ms;
      if (std::string(mname) == "DIS ULTRAFAST") dis_ms += r.ms;
    }
  }
  // SAD kernel: universal-intrinsics/psadbw path against the scalar reference, 16×16.
  {
    std::vector<std::uint8_t> a(64 * 64), b(64 * 64);
    std::mt19937 rng(3);
    for (auto& v : a) v = std::uint8_t(rng());
    for (auto& v : b) v = std::uint8_t(rng());
    volatile std::uint32_t sink = 0;
    auto time_it = [&](auto f) {
      const auto t0 = std::chrono::steady_clock::now();
      for (int k = 0; k < 200000; ++k) sink = sink + f(a.data() + (k & 15), 64, b.data() + ((k >> 4) & 15), 64, 16, 16);
      return std::chrono::duration<double, std::nano>(std::chrono::steady_clock::now() - t0).count() / 200000;
    };
    const double simd = time_it(opencv::sad_simd), scalar = time_it(opencv::sad_scalar);
    std::printf("\nSAD 16x16: explicit SIMD %.1f ns, plain loop %.1f ns as the compiler vectorised it (x%.2f)\n", simd, scalar,
                scalar / simd);
  }
  {
    // For reference: DIS with OpenCV's default thread pool (egoflow stays on one thread).
    cv::setNumThreads(-1);
    std::vector<std::vector<char>> reference;
    const Result r = run(sets[0].second, dis_method(cv::DISOpticalFlow::PRESET_ULTRAFAST), reference);
    std::printf("DIS ULTRAFAST with OpenCV's default threads (%d): %.3f ms per pair\n", cv::getNumThreads(), r.ms);
  }
  std::printf("ratio_vs_dis_ultrafast=%.2f\n", dis_ms / ego_ms);
}
