// Coarse-to-fine SAD block matching with Lucas-Kanade sub-pixel refinement (see block_matcher.hpp).
// Written here rather than taken from OpenCV: OpenCV's matchers are dense optical flow (DIS,
// Farnebäck) or sparse feature tracking (pyramidal LK); none returns the encoder's product — one
// vector per macroblock with its SAD and a per-block confidence — and the benchmark shows this is
// both faster and more accurate for that job.
#include "egoflow/opencv/block_matcher.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <opencv2/core/hal/intrin.hpp>
#include <opencv2/imgproc.hpp>

#include "egoflow/core/robust/estimators.hpp"
#include "egoflow/core/robust/ransac.hpp"

namespace egoflow::opencv {

GreyImage view(const cv::Mat& m) noexcept {
  if (m.empty() || m.type() != CV_8UC1) return {};
  return {m.ptr<std::uint8_t>(0), m.cols, m.rows, static_cast<std::ptrdiff_t>(m.step[0])};
}

const char* to_string(BlockStatus s) noexcept {
  switch (s) {
    case BlockStatus::ok:
      return "ok";
    case BlockStatus::flat:
      return "flat";
    case BlockStatus::ambiguous:
      return "ambiguous";
    case BlockStatus::out_of_range:
      return "out_of_range";
    case BlockStatus::diverged:
      return "diverged";
  }
  return "unknown";
}

std::uint32_t sad_scalar(const std::uint8_t* a, std::ptrdiff_t sa, const std::uint8_t* b, std::ptrdiff_t sb, int w,
                         int h) noexcept {
  std::uint32_t s = 0;
  for (int y = 0; y < h; ++y, a += sa, b += sb)
    for (int x = 0; x < w; ++x) s += static_cast<std::uint32_t>(std::abs(int(a[x]) - int(b[x])));
  return s;
}

std::uint32_t sad_simd(const std::uint8_t* a, std::ptrdiff_t sa, const std::uint8_t* b, std::ptrdiff_t sb, int w,
                       int h) noexcept {
  const int w16 = w & ~15;
  std::uint32_t s = 0;
#if CV_SSE2
  // x86: psadbw sums 16 absolute differences into two 64-bit lanes in one instruction.
  __m128i acc = _mm_setzero_si128();
  if (w == 16) {  // the macroblock case: one psadbw per row
    for (int y = 0; y < h; ++y, a += sa, b += sb)
      acc = _mm_add_epi64(acc, _mm_sad_epu8(_mm_loadu_si128(reinterpret_cast<const __m128i*>(a)),
                                            _mm_loadu_si128(reinterpret_cast<const __m128i*>(b))));
    return static_cast<std::uint32_t>(_mm_cvtsi128_si32(acc) + _mm_cvtsi128_si32(_mm_unpackhi_epi64(acc, acc)));
  }
  for (int y = 0; y < h; ++y, a += sa, b += sb) {
    for (int x = 0; x < w16; x += 16)
      acc = _mm_add_epi64(acc, _mm_sad_epu8(_mm_loadu_si128(reinterpret_cast<const __m128i*>(a + x)),
                                            _mm_loadu_si128(reinterpret_cast<const __m128i*>(b + x))));
    if (w - w16 >= 8)
      acc = _mm_add_epi64(acc, _mm_sad_epu8(_mm_loadl_epi64(reinterpret_cast<const __m128i*>(a + w16)),
                                            _mm_loadl_epi64(reinterpret_cast<const __m128i*>(b + w16))));
    for (int x = w16 + ((w - w16) & 8); x < w; ++x) s += static_cast<std::uint32_t>(std::abs(int(a[x]) - int(b[x])));
  }
  return s + static_cast<std::uint32_t>(_mm_cvtsi128_si32(acc) + _mm_cvtsi128_si32(_mm_unpackhi_epi64(acc, acc)));
#elif CV_SIMD128
  // Elsewhere (NEON on the Pi): OpenCV's universal intrinsics, |a−b| widened into 16-bit lanes.
  // A 32×32 patch adds at most 32 rows · 2 chunks · 2·255 = 32,640 per lane, inside uint16.
  cv::v_uint16x8 acc = cv::v_setzero_u16();
  for (int y = 0; y < h; ++y, a += sa, b += sb) {
    for (int x = 0; x < w16; x += 16) {
      const cv::v_uint8x16 d = cv::v_absdiff(cv::v_load(a + x), cv::v_load(b + x));
      cv::v_uint16x8 lo, hi;
      cv::v_expand(d, lo, hi);
      acc += lo + hi;
    }
    if (w - w16 >= 8) {
      const cv::v_uint8x16 d = cv::v_absdiff(cv::v_load_low(a + w16), cv::v_load_low(b + w16));
      cv::v_uint16x8 lo, hi;
      cv::v_expand(d, lo, hi);
      acc += lo;
    }
    for (int x = w16 + ((w - w16) & 8); x < w; ++x) s += static_cast<std::uint32_t>(std::abs(int(a[x]) - int(b[x])));
  }
  return s + cv::v_reduce_sum(acc);
#else
  (void)w16;
  (void)s;
  return sad_scalar(a, sa, b, sb, w, h);
#endif
}

namespace {

constexpr std::uint32_t kNoCost = std::numeric_limits<std::uint32_t>::max();
constexpr int kNodePatch = 16;  // patch side at the coarse levels (pixels of that level)

struct Node {
  int tl_x = 0, tl_y = 0;  // patch top-left in this level's current image
  int dx = 0, dy = 0;      // integer displacement at this level
  bool valid = false;
  bool ambiguous = false;
  bool out_of_range = false;
};

struct SearchResult {
  bool found = false;
  int dx = 0, dy = 0;
  std::uint32_t best = kNoCost;
  std::uint32_t rise = kNoCost;  ///< smaller second difference of the cost along x and y (texture)
  bool at_edge = false;          ///< minimum on the window border that the image did not clip
  float sub_x = 0, sub_y = 0;    ///< parabolic sub-pixel offset
  // Local minima nearly as good as the global one (the global one included): more than one
  // means repetitive texture.
  struct Minimum {
    int dx, dy;
    std::uint32_t cost;
  };
  std::array<Minimum, 8> minima{};
  int n_minima = 0;
};

struct Level {
  int width = 0, height = 0;
  int cols = 0, rows = 0;  // node grid
  int group = 1;           // full-resolution blocks per node side
  int patch = kNodePatch;
  std::vector<Node> nodes;
};

Sim2<double> scale_model(const Sim2<double>& m, double factor) {
  return Sim2<double>::from_complex(m.complex(), m.translation() * factor);
}

}  // namespace

struct BlockMatcher::Impl {
  BlockMatcherOptions opt;
  int width = 0, height = 0, cols = 0, rows = 0;
  int top = 0;  // index of the top level
  std::vector<Level> levels;
  std::vector<cv::Mat> pyr_prev, pyr_curr;
  cv::Mat f_prev, f_curr;  // full resolution as float, for the sub-pixel refinement
  cv::Mat grad_x, grad_y;  // central-difference gradients of f_curr
  bool have_prev = false;
  static constexpr int kNever = std::numeric_limits<int>::max();
  int frames_since_valid = kNever;  // pairs since the last valid global motion (kNever: none yet)
  int refine_px = 16;               // side of the refinement window
  int top_radius = 8;               // exhaustive search radius at the top level
  // Per block at full resolution: texture (smallest structure-tensor eigenvalue per pixel) and
  // the refinement's residual variance; the median residual gives the pair's noise level.
  std::vector<float> block_texture, block_residual, scratch;
  std::vector<BlockStatus> block_status;
  std::vector<std::uint16_t> row_sum;          // reduce()'s vertical sums, with a pixel of border each side
  static constexpr int kMaxPredictionAge = 5;  // frames a previous motion is trusted as prediction
  Sim2<double> last_global = Sim2<double>::identity();
  MatchStats stats;
  std::vector<std::uint32_t> costs;
  // Robust fit of a level's nodes.
  std::vector<double> src_x, src_y, dst_x, dst_y;
  RansacWorkspace ransac_ws;

  Status configure(int w, int h) {
    const int b = opt.block_px;
    if (!(b == 8 || b == 16 || b == 32) || opt.search_range_px < 1 || opt.top_radius_px < 1 || opt.level_radius_px < 1 ||
        opt.final_radius_px < 1 || opt.refine_iterations < 0)
      return Status::bad_frame;
    if (opt.refine_window_px < 0) return Status::bad_frame;
    if (w < b + 2 || h < b + 2) return Status::bad_frame;
    refine_px = std::min({std::max(b, (opt.refine_window_px + 3) / 4 * 4), w & ~3, h & ~3});
    width = w;
    height = h;
    cols = (w + b - 1) / b;
    rows = (h + b - 1) / b;
    // Depth: enough levels that the top radius covers the search range, while the top image
    // still holds a node patch with room to move.
    top = 0;
    while ((opt.top_radius_px << top) < opt.search_range_px && (w >> (top + 1)) >= 2 * kNodePatch &&
           (h >> (top + 1)) >= 2 * kNodePatch)
      ++top;
    levels.assign(static_cast<std::size_t>(top + 1), Level{});
    pyr_prev.assign(levels.size(), cv::Mat());
    pyr_curr.assign(levels.size(), cv::Mat());
    std::size_t max_nodes = 0;
    for (int l = 0; l <= top; ++l) {
      Level& L = levels[static_cast<std::size_t>(l)];
      L.width = l == 0 ? w : (levels[static_cast<std::size_t>(l - 1)].width + 1) / 2;
      L.height = l == 0 ? h : (levels[static_cast<std::size_t>(l - 1)].height + 1) / 2;
      L.group = 1 << l;
      L.cols = (cols + L.group - 1) / L.group;
      L.rows = (rows + L.group - 1) / L.group;
      L.patch = l == 0 ? b : std::min({kNodePatch, L.width, L.height});
      L.nodes.assign(static_cast<std::size_t>(L.cols * L.rows), Node{});
      for (int r = 0; r < L.rows; ++r)
        for (int c = 0; c < L.cols; ++c) {
          Node& n = L.nodes[static_cast<std::size_t>(r * L.cols + c)];
          if (l == 0) {
            n.tl_x = std::min(c * b, w - b);
            n.tl_y = std::min(r * b, h - b);
          } else {
            // Centre of the group of blocks, in this level's pixels (reduce(): x_l = x_0 / 2^l).
            const double cx0 = (c * L.group + 0.5 * L.group) * b - 0.5, cy0 = (r * L.group + 0.5 * L.group) * b - 0.5;
            const int tx = static_cast<int>(std::lround(cx0 / L.group - 0.5 * (L.patch - 1)));
            const int ty = static_cast<int>(std::lround(cy0 / L.group - 0.5 * (L.patch - 1)));
            n.tl_x = std::clamp(tx, 0, L.width - L.patch);
            n.tl_y = std::clamp(ty, 0, L.height - L.patch);
          }
        }
      pyr_prev[static_cast<std::size_t>(l)].create(L.height, L.width, CV_8UC1);
      pyr_curr[static_cast<std::size_t>(l)].create(L.height, L.width, CV_8UC1);
      if (l > 0) max_nodes = std::max(max_nodes, L.nodes.size());
    }
    // A shallow pyramid (small frames) searches the whole range at its top.
    // Two pixels of margin, so that a minimum at the range's end is not on the window's edge.
    top_radius = std::max(opt.top_radius_px, (opt.search_range_px + (1 << top) - 1) >> top) + 2;
    if (top == 0) top_radius = std::max(top_radius, opt.final_radius_px);
    const int rmax = std::max({top_radius, opt.level_radius_px, opt.final_radius_px});
    costs.assign(static_cast<std::size_t>((2 * rmax + 1) * (2 * rmax + 1)), kNoCost);
    src_x.assign(max_nodes, 0);
    src_y.assign(max_nodes, 0);
    dst_x.assign(max_nodes, 0);
    dst_y.assign(max_nodes, 0);
    ransac_ws.reserve(std::max<std::size_t>(max_nodes, 1));
    block_texture.assign(static_cast<std::size_t>(cols * rows), 0.f);
    block_residual.assign(block_texture.size(), 0.f);
    scratch.assign(block_texture.size(), 0.f);
    block_status.assign(block_texture.size(), BlockStatus::ok);
    row_sum.assign(static_cast<std::size_t>(w + 3), 0);
    f_prev.create(h, w, CV_32FC1);
    f_curr.create(h, w, CV_32FC1);
    grad_x.create(h, w, CV_32FC1);
    grad_y.create(h, w, CV_32FC1);
    have_prev = false;
    frames_since_valid = kNever;
    return Status::ok;
  }

  Status check(GreyImage img) {
    if (img.empty() || img.stride_bytes < img.width_px) return Status::bad_frame;
    if (width == 0) {
      const Status s = configure(img.width_px, img.height_px);
      if (s != Status::ok) return s;
    }
    if (img.width_px != width || img.height_px != height) return Status::bad_frame;
    return Status::ok;
  }

  void build(GreyImage img, std::vector<cv::Mat>& pyr, cv::Mat& f32) {
    const cv::Mat in(img.height_px, img.width_px, CV_8UC1, const_cast<std::uint8_t*>(img.data),
                     static_cast<std::size_t>(img.stride_bytes));
    cv::Mat& l0 = pyr[0];
    if (opt.normalise_brightness) {
      // A common mean and contrast for every frame, so that a global brightness change between
      // frames does not bias SAD (the refinement also fits a per-block offset).
      cv::Scalar mean, sd;
      cv::meanStdDev(in, mean, sd);
      // The gain is bounded: stretching a low-contrast frame further would clip its texture.
      const double alpha = sd[0] > 1.0 ? std::clamp(48.0 / sd[0], 0.25, 4.0) : 1.0;
      in.convertTo(l0, CV_8U, alpha, 128.0 - alpha * mean[0]);
    } else {
      in.copyTo(l0);
    }
    for (std::size_t l = 1; l < pyr.size(); ++l) reduce(pyr[l - 1], pyr[l]);
    l0.convertTo(f32, CV_32F);
  }

  // Cost of displacement (dx, dy) in the last search's window, kNoCost outside it.
  struct Window {
    int sx, sy, r, x_lo, x_hi, y_lo, y_hi;
  } win{};
  std::uint32_t cost(int dx, int dy) const {
    const int n = 2 * win.r + 1, i = dx - win.sx + win.r, j = dy - win.sy + win.r;
    if (i < 0 || j < 0 || i >= n || j >= n) return kNoCost;
    return costs[static_cast<std::size_t>(j * n + i)];
  }

  // Central differences of f_curr, halved, the border replicated: the texture test's and the
  // refinement's Jacobian. (cv::Sobel computes the same but allocates scratch on every call.)
  void gradients() {
    const int W = f_curr.cols, H = f_curr.rows;
    for (int y = 0; y < H; ++y) {
      const float* up = f_curr.ptr<float>(std::max(y - 1, 0));
      const float* row = f_curr.ptr<float>(y);
      const float* dn = f_curr.ptr<float>(std::min(y + 1, H - 1));
      float* gx = grad_x.ptr<float>(y);
      float* gy = grad_y.ptr<float>(y);
      for (int x = 1; x + 1 < W; ++x) gx[x] = 0.5f * (row[x + 1] - row[x - 1]);
      gx[0] = 0.5f * (row[1] - row[0]);
      gx[W - 1] = 0.5f * (row[W - 1] - row[W - 2]);
      for (int x = 0; x < W; ++x) gy[x] = 0.5f * (dn[x] - up[x]);
    }
  }

  // One pyramid level down: [1 2 1]⊗[1 2 1]/16 at every second pixel, so that level pixel x
  // lies at 2x below (as cv::pyrDown's). Written here because cv::pyrDown hands stripes to its
  // thread pool and allocates on every call; this is single-threaded, allocation-free, and the
  // loops vectorise.
  void reduce(const cv::Mat& in, cv::Mat& out) {
    const int W = in.cols, H = in.rows;
    std::uint16_t* v = row_sum.data();
    for (int y = 0; y < out.rows; ++y) {
      const std::uint8_t* a = in.ptr<std::uint8_t>(std::max(2 * y - 1, 0));
      const std::uint8_t* b = in.ptr<std::uint8_t>(std::min(2 * y, H - 1));
      const std::uint8_t* c = in.ptr<std::uint8_t>(std::min(2 * y + 1, H - 1));
      for (int x = 0; x < W; ++x) v[x + 1] = static_cast<std::uint16_t>(a[x] + 2 * b[x] + c[x]);
      v[0] = v[1];
      v[W + 1] = v[W];
      std::uint8_t* o = out.ptr<std::uint8_t>(y);
      for (int x = 0; x < out.cols; ++x) o[x] = static_cast<std::uint8_t>((v[2 * x] + 2 * v[2 * x + 1] + v[2 * x + 2] + 8) >> 4);
    }
  }

  // SAD of the current patch at (tx, ty) against `prev` displaced by (dx, dy); kNoCost where the
  // displaced patch leaves `prev`.
  static std::uint32_t sad_at(const cv::Mat& prev, const cv::Mat& curr, int tx, int ty, int p, int dx, int dy) {
    if (tx + dx < 0 || ty + dy < 0 || tx + dx + p > prev.cols || ty + dy + p > prev.rows) return kNoCost;
    return sad_simd(curr.ptr<std::uint8_t>(ty) + tx, static_cast<std::ptrdiff_t>(curr.step[0]),
                    prev.ptr<std::uint8_t>(ty + dy) + tx + dx, static_cast<std::ptrdiff_t>(prev.step[0]), p, p);
  }

  // SAD search of the current patch at (tx, ty) for displacements seed ± r inside `prev`.
  SearchResult search(const cv::Mat& prev, const cv::Mat& curr, int tx, int ty, int p, int sx, int sy, int r) {
    SearchResult res;
    const int n = 2 * r + 1;
    win = {sx,
           sy,
           r,
           std::max(sx - r, -tx),
           std::min(sx + r, prev.cols - p - tx),
           std::max(sy - r, -ty),
           std::min(sy + r, prev.rows - p - ty)};
    if (win.x_lo > win.x_hi || win.y_lo > win.y_hi) return res;
    std::fill(costs.begin(), costs.begin() + n * n, kNoCost);
    for (int dy = win.y_lo; dy <= win.y_hi; ++dy)
      for (int dx = win.x_lo; dx <= win.x_hi; ++dx) {
        const std::uint32_t v = sad_at(prev, curr, tx, ty, p, dx, dy);
        costs[static_cast<std::size_t>((dy - sy + r) * n + (dx - sx + r))] = v;
        if (v < res.best) {
          res.best = v;
          res.dx = dx;
          res.dy = dy;
        }
      }
    res.found = true;
    // Competing minima: local minima (among computed neighbours) whose cost is within the
    // ambiguity ratio of the best, two noise grey levels per pixel of slack.
    const double slack = 2.0 * p * p;
    for (int dy = win.y_lo; dy <= win.y_hi; ++dy)
      for (int dx = win.x_lo; dx <= win.x_hi; ++dx) {
        const std::uint32_t v = cost(dx, dy);
        if ((res.best + slack) < opt.max_ambiguity * (v + slack)) continue;
        bool local = true;
        for (int j = -1; j <= 1 && local; ++j)
          for (int i = -1; i <= 1; ++i)
            if ((i || j) && cost(dx + i, dy + j) < v) {
              local = false;
              break;
            }
        // Plateaus: keep one minimum per 3×3 neighbourhood.
        for (int k = 0; k < res.n_minima && local; ++k)
          if (std::max(std::abs(res.minima[std::size_t(k)].dx - dx), std::abs(res.minima[std::size_t(k)].dy - dy)) < 2)
            local = false;
        if (local && res.n_minima < int(res.minima.size())) res.minima[std::size_t(res.n_minima++)] = {dx, dy, v};
      }
    finish(res, res.dx, res.dy);
    return res;
  }

  // Makes (dx, dy) the search's answer: texture rise, sub-pixel offset, window-edge test.
  void finish(SearchResult& res, int dx, int dy) const {
    res.dx = dx;
    res.dy = dy;
    res.best = cost(dx, dy);
    res.at_edge = (dx == win.sx - win.r && win.x_lo == dx) || (dx == win.sx + win.r && win.x_hi == dx) ||
                  (dy == win.sy - win.r && win.y_lo == dy) || (dy == win.sy + win.r && win.y_hi == dy);
    const std::uint32_t l = cost(dx - 1, dy), rr = cost(dx + 1, dy), u = cost(dx, dy - 1), d = cost(dx, dy + 1);
    // Texture: the SAD surface's second difference along each axis (a minimum between two whole
    // pixels rises steeply on one side only, so a one-sided rise would call it flat).
    auto curvature = [&](std::uint32_t cm, std::uint32_t cp) -> std::uint32_t {
      if (cm == kNoCost && cp == kNoCost) return kNoCost;
      const double a = cm == kNoCost ? 2.0 * cp : double(cm), b = cp == kNoCost ? 2.0 * cm : double(cp);
      return static_cast<std::uint32_t>(std::max(0.0, a + b - 2.0 * res.best));
    };
    res.rise = std::min(curvature(l, rr), curvature(u, d));
    auto parabola = [](std::uint32_t cm, std::uint32_t c0, std::uint32_t cp) -> float {
      if (cm == kNoCost || cp == kNoCost) return 0.f;
      const double den = double(cm) + double(cp) - 2.0 * double(c0);
      return den > 0 ? static_cast<float>(std::clamp(0.5 * (double(cm) - double(cp)) / den, -0.5, 0.5)) : 0.f;
    };
    res.sub_x = parabola(l, res.best, rr);
    res.sub_y = parabola(u, res.best, d);
  }

  // Several near-equal minima: repetitive texture. A confident seed (a prediction, an unambiguous
  // parent, the global fit) resolves it when exactly one minimum lies within a pixel of the seed
  // and the others are at least three away; otherwise the node is ambiguous.
  bool resolve(SearchResult& s, int sx, int sy, bool confident) const {
    if (s.n_minima <= 1) return true;
    if (!confident) return false;
    int near = -1, within = 0;
    int other = std::numeric_limits<int>::max();
    for (int k = 0; k < s.n_minima; ++k) {
      const auto& m = s.minima[std::size_t(k)];
      const int d = std::max(std::abs(m.dx - sx), std::abs(m.dy - sy));
      if (d <= 1) {
        near = k;
        ++within;
      } else {
        other = std::min(other, d);
      }
    }
    if (within != 1 || other < 3) return false;
    finish(s, s.minima[std::size_t(near)].dx, s.minima[std::size_t(near)].dy);
    return true;
  }

  // Robust Sim(2) fit of a level's valid nodes; true and `out` (at full resolution) on success.
  bool fit_level(const Level& L, Sim2<double>& out) {
    std::size_t k = 0;
    const double half = 0.5 * (L.patch - 1);
    for (const Node& n : L.nodes) {
      if (!n.valid) continue;
      src_x[k] = n.tl_x + half;
      src_y[k] = n.tl_y + half;
      dst_x[k] = src_x[k] + n.dx;
      dst_y[k] = src_y[k] + n.dy;
      ++k;
    }
    if (k < 4) return false;
    const Correspondences<double> corr{src_x.data(), src_y.data(), dst_x.data(), dst_y.data(), nullptr, k};
    RansacOptions ro;
    ro.max_error_px = 1.5;
    ro.min_inliers = 4;
    ro.min_inlier_ratio = 0.3;
    const auto res = ransac(Sim2Estimator<double>(corr), ro, ransac_ws);
    if (res.status != Status::ok) return false;
    out = scale_model(res.model, double(L.group));
    return true;
  }

  // Integer seed for a node from a full-resolution model.
  static void predict(const Sim2<double>& m0, const Level& L, const Node& n, int& sx, int& sy) {
    const Sim2<double> m = scale_model(m0, 1.0 / L.group);
    const Eigen::Vector2d c(n.tl_x + 0.5 * (L.patch - 1), n.tl_y + 0.5 * (L.patch - 1));
    const Eigen::Vector2d d = m * c - c;
    sx = static_cast<int>(std::lround(d.x()));
    sy = static_cast<int>(std::lround(d.y()));
  }

  // Sub-pixel refinement and texture test of a full-resolution block; returns its status.
  // (Texture first: noise in a flat block also looks "ambiguous", but flat is the reason.)
  // `texture` gets λ_min per pixel, `residual` the final residual variance (−1 if not refined);
  // the flat test needs the whole field's noise level and is made by the caller. A refined
  // vector is its refinement window's, so (cx, cy) become that window's centre: at the image
  // border the window is moved inwards, and border vectors reported at their block centre read a
  // spin 0.4–1.2 % slow (480×480 / 320×240; issue 27).
  BlockStatus refine(const Node& n, const SearchResult& s, bool ambiguous, double& dx, double& dy, double& cx, double& cy,
                     float& texture, float& residual) const {
    using cv::v_float32x4;
    // The refinement window: the block, or a larger one centred on it (less noise, same grid).
    const int b = refine_px;  // a multiple of 4
    // One pixel in from the image border, so that small sub-pixel moves stay inside the previous
    // frame's bilinear support.
    const int tx = std::clamp(n.tl_x - (b - opt.block_px) / 2, 1, f_curr.cols - b - 1);
    const int ty = std::clamp(n.tl_y - (b - opt.block_px) / 2, 1, f_curr.rows - b - 1);
    v_float32x4 vxx = cv::v_setzero_f32(), vxy = vxx, vyy = vxx, vgx = vxx, vgy = vxx;
    for (int y = 0; y < b; ++y) {
      const float* g1 = grad_x.ptr<float>(ty + y) + tx;
      const float* g2 = grad_y.ptr<float>(ty + y) + tx;
      for (int x = 0; x < b; x += 4) {
        const v_float32x4 a = cv::v_load(g1 + x), c = cv::v_load(g2 + x);
        vxx = cv::v_muladd(a, a, vxx);
        vxy = cv::v_muladd(a, c, vxy);
        vyy = cv::v_muladd(c, c, vyy);
        vgx += a;
        vgy += c;
      }
    }
    const double sxx = cv::v_reduce_sum(vxx), sxy = cv::v_reduce_sum(vxy), syy = cv::v_reduce_sum(vyy);
    const double sgx = cv::v_reduce_sum(vgx), sgy = cv::v_reduce_sum(vgy);
    const double N = double(b) * b;
    // Structure tensor of the mean-free gradients (the offset parameter absorbs the mean).
    const double a = sxx - sgx * sgx / N, c = syy - sgy * sgy / N, bb = sxy - sgx * sgy / N;
    const double lmin = 0.5 * (a + c) - std::sqrt(0.25 * (a - c) * (a - c) + bb * bb);
    dx = double(s.dx) + double(s.sub_x);
    dy = double(s.dy) + double(s.sub_y);
    texture = static_cast<float>(lmin / N);
    residual = -1.f;
    if (lmin / N < opt.min_texture) return BlockStatus::flat;
    if (ambiguous) return BlockStatus::ambiguous;
    if (opt.refine_iterations == 0) return BlockStatus::ok;
    cx = tx + 0.5 * (b - 1);
    cy = ty + 0.5 * (b - 1);
    // Inverse-compositional Lucas-Kanade for translation + offset: the Jacobian J = [gx gy 1] is
    // the template's, so the 3×3 normal matrix is built once (Baker & Matthews 2004).
    Eigen::Matrix3d G;
    G << sxx, sxy, sgx, sxy, syy, sgy, sgx, sgy, N;
    const Eigen::Matrix3d Ginv = G.inverse();
    for (int it = 0; it < opt.refine_iterations; ++it) {
      const double px = tx + dx, py = ty + dy;
      const int ix = static_cast<int>(std::floor(px)), iy = static_cast<int>(std::floor(py));
      if (ix < 0 || iy < 0 || ix + b + 1 > f_prev.cols || iy + b + 1 > f_prev.rows) {
        residual = -1.f;
        return BlockStatus::out_of_range;
      }
      const float fx = static_cast<float>(px - ix), fy = static_cast<float>(py - iy);
      const v_float32x4 w00 = cv::v_setall_f32((1 - fx) * (1 - fy)), w01 = cv::v_setall_f32(fx * (1 - fy));
      const v_float32x4 w10 = cv::v_setall_f32((1 - fx) * fy), w11 = cv::v_setall_f32(fx * fy);
      v_float32x4 ex = cv::v_setzero_f32(), ey = ex, e1 = ex, e2 = ex;
      for (int y = 0; y < b; ++y) {
        const float* r0 = f_prev.ptr<float>(iy + y) + ix;
        const float* r1 = f_prev.ptr<float>(iy + y + 1) + ix;
        const float* t = f_curr.ptr<float>(ty + y) + tx;
        const float* g1 = grad_x.ptr<float>(ty + y) + tx;
        const float* g2 = grad_y.ptr<float>(ty + y) + tx;
        for (int x = 0; x < b; x += 4) {
          const v_float32x4 p = cv::v_muladd(
              cv::v_load(r0 + x), w00,
              cv::v_muladd(cv::v_load(r0 + x + 1), w01, cv::v_muladd(cv::v_load(r1 + x), w10, cv::v_load(r1 + x + 1) * w11)));
          const v_float32x4 e = cv::v_load(t + x) - p;
          ex = cv::v_muladd(cv::v_load(g1 + x), e, ex);
          ey = cv::v_muladd(cv::v_load(g2 + x), e, ey);
          e1 += e;
          e2 = cv::v_muladd(e, e, e2);
        }
      }
      const Eigen::Vector3d rhs(cv::v_reduce_sum(ex), cv::v_reduce_sum(ey), cv::v_reduce_sum(e1));
      const Eigen::Vector3d delta = Ginv * rhs;
      // Residual variance after this step's fit (Gauss-Newton: Σe² − rhsᵀ·δ).
      residual = static_cast<float>(std::max(0.0, (cv::v_reduce_sum(e2) - rhs.dot(delta)) / N));
      dx += delta.x();
      dy += delta.y();
      if (std::abs(dx - s.dx) > 1.5 || std::abs(dy - s.dy) > 1.5) return BlockStatus::diverged;
      if (std::abs(delta.x()) + std::abs(delta.y()) < 0.01) break;
    }
    return BlockStatus::ok;
  }

  // The flat test against this pair's noise: the median refinement residual variance over the
  // field estimates 2σ² (noise in both frames). Noise alone gives λ ≈ σ²/2 per pixel; what
  // texture adds beyond it sets the vector's σ_d² = 2σ²/(N·(λ − σ²/2)), so a block needs
  // λ ≥ σ²·(1/2 + 2/(N·σ_max²)). Then every block's validity, status and count.
  void classify_blocks(Span<MotionVector<float>> out, Span<BlockStatus> status) {
    std::size_t k = 0;
    for (std::size_t i = 0; i < block_residual.size(); ++i)
      if (block_residual[i] >= 0.f) scratch[k++] = block_residual[i];
    double threshold = opt.min_texture, noise_var = 0;
    if (k >= 8) {
      auto mid = scratch.begin() + static_cast<std::ptrdiff_t>(k / 2);
      std::nth_element(scratch.begin(), mid, scratch.begin() + static_cast<std::ptrdiff_t>(k));
      noise_var = 0.5 * double(*mid);
      const double N = double(refine_px) * refine_px;
      threshold = std::max(threshold, noise_var * (0.5 + 2.0 / (N * opt.max_vector_sigma_px * opt.max_vector_sigma_px)));
    }
    for (std::size_t i = 0; i < block_status.size(); ++i) {
      BlockStatus& bs = block_status[i];
      if ((bs == BlockStatus::ok || bs == BlockStatus::diverged || bs == BlockStatus::ambiguous) &&
          double(block_texture[i]) < threshold)
        bs = BlockStatus::flat;
      out[i].valid = bs == BlockStatus::ok;
      if (status.size() > i) status[i] = bs;
      switch (bs) {
        case BlockStatus::ok:
          ++stats.ok;
          break;
        case BlockStatus::flat:
          ++stats.flat;
          break;
        case BlockStatus::ambiguous:
          ++stats.ambiguous;
          break;
        case BlockStatus::out_of_range:
          ++stats.out_of_range;
          break;
        case BlockStatus::diverged:
          ++stats.diverged;
          break;
      }
    }
    stats.noise_sigma = std::sqrt(noise_var);
  }

  Status run(Span<MotionVector<float>> out, Span<BlockStatus> status, const MatchPrediction& prediction) {
    stats = MatchStats{};
    stats.levels = top;
    gradients();

    Sim2<double> prior = Sim2<double>::identity();
    bool have_prediction = false;
    if (prediction.valid) {
      prior = prediction.prev_T_curr_px;
      have_prediction = true;
    } else if (opt.predict_from_previous && frames_since_valid <= kMaxPredictionAge) {
      prior = last_global;
      have_prediction = true;
    }
    bool global_valid = false;
    Sim2<double> global = prior;
    for (int l = top; l >= 0; --l) {
      Level& L = levels[static_cast<std::size_t>(l)];
      const cv::Mat& P = pyr_prev[static_cast<std::size_t>(l)];
      const cv::Mat& C = pyr_curr[static_cast<std::size_t>(l)];
      const int radius = l == top ? top_radius : (l == 0 ? opt.final_radius_px : opt.level_radius_px);
      const Level* parent = l < top ? &levels[static_cast<std::size_t>(l + 1)] : nullptr;
      for (int r = 0; r < L.rows; ++r)
        for (int c = 0; c < L.cols; ++c) {
          Node& n = L.nodes[static_cast<std::size_t>(r * L.cols + c)];
          // Seed: the global motion (or the prediction), or the parent's vector where it matches
          // better. A seed is confident when it comes from an unambiguous source.
          int sx = 0, sy = 0;
          predict(global, L, n, sx, sy);
          const int global_sx = sx, global_sy = sy;
          bool confident = global_valid || have_prediction;
          bool inherited_ambiguity = false, inherited_range = false;
          if (parent) {
            const Node& p = parent->nodes[static_cast<std::size_t>((r / 2) * parent->cols + c / 2)];
            if (p.valid) {
              const int px = 2 * p.dx, py = 2 * p.dy;
              if (!global_valid) {
                sx = px;
                sy = py;
                confident = true;
              } else if (std::max(std::abs(px - sx), std::abs(py - sy)) > 1) {
                // Two seeds: keep the one that matches better here.
                if (sad_at(P, C, n.tl_x, n.tl_y, L.patch, px, py) < sad_at(P, C, n.tl_x, n.tl_y, L.patch, sx, sy)) {
                  sx = px;
                  sy = py;
                }
              }
            } else if (!confident) {
              // No better seed than an unconfident guess: a parent that could not tell the
              // aliases apart leaves this node unable to as well.
              inherited_ambiguity = p.ambiguous;
              inherited_range = p.out_of_range;
            }
          }
          SearchResult s = search(P, C, n.tl_x, n.tl_y, L.patch, sx, sy, radius);
          n.ambiguous = inherited_ambiguity || (s.found && !resolve(s, sx, sy, confident));
          n.dx = s.dx;
          n.dy = s.dy;
          n.out_of_range = !s.found || (l == top && s.at_edge) || inherited_range;
          // Coarse-level texture test from the SAD surface: shifting by a pixel either way must
          // cost at least a grey level per pixel.
          const bool textured = s.rise != kNoCost && s.rise >= std::uint32_t(L.patch * L.patch);
          n.valid = s.found && !n.ambiguous && !n.out_of_range && textured;
          if (l > 0) continue;
          // Full resolution: the block's vector.
          const std::size_t i = static_cast<std::size_t>(r * L.cols + c);
          MotionVector<float>& mv = out[i];
          const float half = 0.5f * float(opt.block_px - 1);
          mv.centre_px = {float(n.tl_x) + half, float(n.tl_y) + half};
          mv.width_px = mv.height_px = static_cast<std::uint16_t>(opt.block_px);
          mv.weight = 1.f;
          mv.sad = s.best;
          double dx = s.dx, dy = s.dy, cx = mv.centre_px.x(), cy = mv.centre_px.y();
          BlockStatus bs;
          block_texture[i] = 0.f;
          block_residual[i] = -1.f;
          // Where the global motion moves the block's content out of the previous frame, whatever
          // matched is something else.
          const bool leaves_view =
              global_valid && (n.tl_x + global_sx < 0 || n.tl_y + global_sy < 0 || n.tl_x + global_sx + opt.block_px > P.cols ||
                               n.tl_y + global_sy + opt.block_px > P.rows);
          if (!s.found || n.out_of_range || leaves_view)
            bs = BlockStatus::out_of_range;
          else
            bs = refine(n, s, n.ambiguous, dx, dy, cx, cy, block_texture[i], block_residual[i]);
          mv.displacement_px = {static_cast<float>(dx), static_cast<float>(dy)};
          mv.centre_px = {static_cast<float>(cx), static_cast<float>(cy)};
          block_status[i] = bs;
        }
      if (l > 0) {
        Sim2<double> m;
        if (fit_level(L, m)) {
          global = m;
          global_valid = true;
        }
      }
    }
    classify_blocks(out, status);
    stats.global_valid = global_valid;
    stats.global_prev_T_curr_px = global;
    if (global_valid) {
      last_global = global;
      frames_since_valid = 0;
    } else if (frames_since_valid != kNever) {
      ++frames_since_valid;
    }
    return Status::ok;
  }
};

BlockMatcher::BlockMatcher(const BlockMatcherOptions& opt) : impl_(std::make_unique<Impl>()) { impl_->opt = opt; }
BlockMatcher::~BlockMatcher() = default;
BlockMatcher::BlockMatcher(BlockMatcher&&) noexcept = default;
BlockMatcher& BlockMatcher::operator=(BlockMatcher&&) noexcept = default;

Status BlockMatcher::configure(int width_px, int height_px) { return impl_->configure(width_px, height_px); }
int BlockMatcher::cols() const noexcept { return impl_->cols; }
int BlockMatcher::rows() const noexcept { return impl_->rows; }
const BlockMatcherOptions& BlockMatcher::options() const noexcept { return impl_->opt; }
const MatchStats& BlockMatcher::stats() const noexcept { return impl_->stats; }

void BlockMatcher::reset() noexcept {
  impl_->have_prev = false;
  impl_->frames_since_valid = Impl::kNever;
  impl_->last_global = Sim2<double>::identity();
}

Status BlockMatcher::match(GreyImage prev, GreyImage curr, Span<MotionVector<float>> out, Span<BlockStatus> status,
                           const MatchPrediction& prediction) noexcept {
  try {
    Status s = impl_->check(prev);
    if (s == Status::ok) s = impl_->check(curr);
    if (s != Status::ok) return s;
    if (out.size() < blocks()) return Status::workspace_too_small;
    impl_->build(prev, impl_->pyr_prev, impl_->f_prev);
    impl_->build(curr, impl_->pyr_curr, impl_->f_curr);
    impl_->have_prev = true;
    return impl_->run(out, status, prediction);
  } catch (const cv::Exception&) {
    return Status::bad_frame;  // OpenCV refused the image (cannot happen for a checked view)
  }
}

Status BlockMatcher::push(GreyImage frame, Span<MotionVector<float>> out, Span<BlockStatus> status,
                          const MatchPrediction& prediction) noexcept {
  try {
    const Status s = impl_->check(frame);
    if (s != Status::ok) return s;
    if (out.size() < blocks()) return Status::workspace_too_small;
    std::swap(impl_->pyr_prev, impl_->pyr_curr);
    std::swap(impl_->f_prev, impl_->f_curr);
    impl_->build(frame, impl_->pyr_curr, impl_->f_curr);
    if (!impl_->have_prev) {
      impl_->have_prev = true;
      return Status::first_frame;
    }
    return impl_->run(out, status, prediction);
  } catch (const cv::Exception&) {
    return Status::bad_frame;
  }
}

}  // namespace egoflow::opencv
