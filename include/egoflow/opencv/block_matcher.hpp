#pragma once
// egoflow::opencv — the macroblock motion field computed from raw grey frames, for cameras
// without an H.264 encoder. SAD block matching as in the paper's Eq. 1, made fast and robust:
//
//  1. Binomial pyramid (one [1 2 1]² reduction per level) so that a ±64 px search is ±8 px at the
//     top level.
//  2. Top level: exhaustive SAD search of a coarse node grid around the prediction (caller's
//     gyro prediction, else the previous frame's global motion, else zero); a robust Sim(2) fit of
//     the nodes (egoflow's RANSAC) gives a global motion that seeds blocks the local search lost.
//  3. Every finer level: each node is seeded by the better of its parent's vector and the global
//     motion, and searched ±3 px (±2 at full resolution).
//  4. Full resolution: the 16×16 block itself, integer SAD minimum, then sub-pixel by
//     inverse-compositional Lucas-Kanade steps with a brightness offset (unbiased, unlike a
//     parabola through SAD values, which pulls vectors towards whole pixels).
//
// Each block gets a status: a block whose structure tensor is too weak (flat, or an edge with the
// aperture problem) is `flat`; a block whose SAD surface has a second minimum nearly as good as
// the best (repetitive texture) is `ambiguous`; both are reported invalid, never matched to noise.
//
// SAD uses OpenCV's universal intrinsics (SSE2/AVX2 on x86, NEON on the Pi); `sad_scalar` is the
// reference the benchmark compares it with. No allocation per frame after configure().
#include <cstddef>
#include <cstdint>
#include <memory>
#include <opencv2/core.hpp>
#include <vector>

#include "egoflow/core/field/motion_field.hpp"
#include "egoflow/core/geometry/se2.hpp"
#include "egoflow/core/span.hpp"
#include "egoflow/core/status.hpp"

namespace egoflow::opencv {

/// A borrowed 8-bit grey image.
struct GreyImage {
  const std::uint8_t* data = nullptr;
  int width_px = 0;
  int height_px = 0;
  std::ptrdiff_t stride_bytes = 0;
  bool empty() const noexcept { return data == nullptr || width_px <= 0 || height_px <= 0; }
};
/// View of a CV_8UC1 matrix; an empty view for any other type (match() then reports bad_frame).
GreyImage view(const cv::Mat& m) noexcept;

enum class BlockStatus : std::uint8_t {
  ok = 0,
  flat,          ///< too little texture (flat or a single edge): the vector would be noise
  ambiguous,     ///< repetitive texture: another displacement matches nearly as well
  out_of_range,  ///< the best match lies at the edge of the search range, or outside the image
  diverged,      ///< the sub-pixel refinement left the integer minimum's neighbourhood
};
const char* to_string(BlockStatus s) noexcept;

struct BlockMatcherOptions {
  int block_px = 16;         ///< macroblock size: 8, 16 or 32
  int search_range_px = 64;  ///< guaranteed reach of the search around the prediction
  int top_radius_px = 8;     ///< exhaustive radius at the top level (sets the pyramid depth)
  int level_radius_px = 3;   ///< search radius at intermediate levels
  int final_radius_px = 2;   ///< search radius at full resolution
  /// A block is `flat` when its texture cannot give a vector better than max_vector_sigma_px at
  /// this pair's image noise σ (estimated from the median refinement residual): the smallest
  /// eigenvalue λ of its window's structure tensor per pixel ((grey levels / px)², after brightness
  /// normalisation) must reach σ²·(1/2 + 2/(N·σ_max²)) — noise alone gives σ²/2 — and min_texture.
  double max_vector_sigma_px = 0.1;
  double min_texture = 0.5;
  /// (best + slack) / (second minimum + slack) above which a block is `ambiguous`.
  double max_ambiguity = 0.8;
  int refine_iterations = 4;  ///< Lucas-Kanade steps (0: integer vectors)
  /// Side of the window the sub-pixel step and the texture test use, centred on the block (at
  /// least the block): a larger one averages more noise away (error ∝ 1/side) at some cost.
  int refine_window_px = 24;
  /// Scale every frame to a common mean and contrast before matching (global brightness changes).
  bool normalise_brightness = true;
  /// Without a caller prediction, centre the search on the previous pair's global motion.
  bool predict_from_previous = true;
};

/// Motion expected between the frames, e.g. from the gyro: maps a point of the current frame to
/// the previous frame, in full-resolution pixels.
struct MatchPrediction {
  bool valid = false;
  Sim2<double> prev_T_curr_px = Sim2<double>::identity();
};

struct MatchStats {
  int levels = 0;  ///< pyramid levels used (0 = full resolution only)
  std::size_t ok = 0, flat = 0, ambiguous = 0, out_of_range = 0, diverged = 0;
  double noise_sigma = 0;     ///< image noise estimated from the refinement residuals (grey levels)
  bool global_valid = false;  ///< the robust fit of the coarse field succeeded
  Sim2<double> global_prev_T_curr_px = Sim2<double>::identity();  ///< at full resolution
};

class BlockMatcher {
 public:
  explicit BlockMatcher(const BlockMatcherOptions& opt = {});
  ~BlockMatcher();
  BlockMatcher(BlockMatcher&&) noexcept;
  BlockMatcher& operator=(BlockMatcher&&) noexcept;

  /// Sizes every buffer for frames of this size (also done by the first match()). Returns
  /// bad_frame for sizes too small for one block, or options out of range.
  Status configure(int width_px, int height_px);
  int cols() const noexcept;
  int rows() const noexcept;
  std::size_t blocks() const noexcept { return static_cast<std::size_t>(cols()) * static_cast<std::size_t>(rows()); }
  const BlockMatcherOptions& options() const noexcept;

  /// Matches `curr` against `prev`; out[i] (and status[i] if given) for block i = row·cols + col.
  /// `out` must hold blocks() entries. Errors (empty frame, size differing from the configured
  /// one, `out` too small) are returned, nothing is written.
  Status match(GreyImage prev, GreyImage curr, Span<MotionVector<float>> out, Span<BlockStatus> status = {},
               const MatchPrediction& prediction = {}) noexcept;
  /// Streaming form: matches `frame` against the frame of the previous call (its pyramid is kept).
  /// The first call (and the first after reset()) returns Status::first_frame.
  Status push(GreyImage frame, Span<MotionVector<float>> out, Span<BlockStatus> status = {},
              const MatchPrediction& prediction = {}) noexcept;
  /// Forgets the previous frame and the previous motion.
  void reset() noexcept;

  const MatchStats& stats() const noexcept;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// SAD of a w×h patch (reference implementation, and the benchmark's yardstick).
std::uint32_t sad_scalar(const std::uint8_t* a, std::ptrdiff_t stride_a, const std::uint8_t* b, std::ptrdiff_t stride_b, int w,
                         int h) noexcept;
/// The same with universal intrinsics (what the matcher uses).
std::uint32_t sad_simd(const std::uint8_t* a, std::ptrdiff_t stride_a, const std::uint8_t* b, std::ptrdiff_t stride_b, int w,
                       int h) noexcept;

}  // namespace egoflow::opencv
