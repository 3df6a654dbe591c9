#pragma once
// Motion-vector fields: one entry per macroblock or partition.
//
// Sign convention (the Pi encoder's and egoflow's): a vector (x, y) points from the block in the
// *current* frame to where its content was in the *previous* frame; the image flow is −(x, y).
//
// Two views over caller memory, neither copies:
//  - InlineVectorFieldView: the raspivid `-x` / MMAL inline layout, a regular 16×16 grid of
//    {int8 x; int8 y; uint16 sad} little-endian records with one unused extra column per row.
//  - MotionFieldView<S>: an irregular list of MotionVector<S>, as H.264 decoders export partitions
//    (16×16, 16×8, 8×16, 8×8, quarter-pel vectors) or a block matcher produces.
// Both expose size() and operator[](i) → MotionVector<S>, which is all the estimators need.
#include <Eigen/Core>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <type_traits>

namespace egoflow {

template <class S>
struct MotionVector {
  using Vec2 = Eigen::Matrix<S, 2, 1>;
  static constexpr std::uint32_t unknown_sad = std::numeric_limits<std::uint32_t>::max();

  Vec2 centre_px = Vec2::Zero();        ///< block centre in the current frame (pixel-centre coordinates)
  Vec2 displacement_px = Vec2::Zero();  ///< current → previous, sub-pixel
  S weight = S(1);                      ///< relative weight in the fit (e.g. partition area / 256)
  std::uint32_t sad = unknown_sad;      ///< matching cost where known
  std::uint16_t width_px = 16;          ///< block size
  std::uint16_t height_px = 16;
  bool valid = true;  ///< false: intra block, flat texture, or otherwise not a measurement

  Vec2 previous_px() const noexcept { return centre_px + displacement_px; }
  /// The same vector in another scalar type.
  template <class T>
  MotionVector<T> cast() const noexcept {
    MotionVector<T> v;
    v.centre_px = centre_px.template cast<T>();
    v.displacement_px = displacement_px.template cast<T>();
    v.weight = T(weight);
    v.sad = sad;
    v.width_px = width_px, v.height_px = height_px;
    v.valid = valid;
    return v;
  }
};

/// Irregular partition list over caller memory.
template <class S>
class MotionFieldView {
 public:
  constexpr MotionFieldView() noexcept = default;
  constexpr MotionFieldView(const MotionVector<S>* data, std::size_t size, double t_s) noexcept
      : data_(data), size_(size), t_s_(t_s) {}
  constexpr std::size_t size() const noexcept { return size_; }
  constexpr const MotionVector<S>& operator[](std::size_t i) const noexcept { return data_[i]; }
  constexpr double time_s() const noexcept { return t_s_; }
  constexpr const MotionVector<S>* data() const noexcept { return data_; }

 private:
  const MotionVector<S>* data_ = nullptr;
  std::size_t size_ = 0;
  double t_s_ = 0.0;
};

/// Geometry of the raspivid / MMAL inline motion-vector buffer for one frame.
struct InlineVectorLayout {
  static constexpr std::size_t record_bytes = 4;  ///< {int8 x; int8 y; uint16 sad}
  int width_px = 0;
  int height_px = 0;
  int block_px = 16;

  constexpr int mb_cols() const noexcept { return (width_px + block_px - 1) / block_px; }
  constexpr int mb_rows() const noexcept { return (height_px + block_px - 1) / block_px; }
  /// Records per row including the encoder's unused extra column.
  constexpr int stride_records() const noexcept { return mb_cols() + 1; }
  constexpr std::size_t records_per_frame() const noexcept {
    return static_cast<std::size_t>(stride_records()) * static_cast<std::size_t>(mb_rows());
  }
  constexpr std::size_t bytes_per_frame() const noexcept { return records_per_frame() * record_bytes; }
  /// Number of real macroblocks (the extra column excluded).
  constexpr std::size_t blocks() const noexcept {
    return static_cast<std::size_t>(mb_cols()) * static_cast<std::size_t>(mb_rows());
  }
  /// The most vectors a frame's field can hold once partitions are split: up to four 8×8 per block.
  constexpr std::size_t max_partition_vectors() const noexcept { return 4 * blocks(); }
  /// The layout of an H.264 frame of this size: 16-px macroblocks (the Pi's, every recording's).
  static constexpr InlineVectorLayout h264(int width_px, int height_px) noexcept {
    return InlineVectorLayout{width_px, height_px, 16};
  }
};

/// View over one frame of raspivid `-x` records (bytes as written by the encoder, little-endian).
template <class S>
class InlineVectorFieldView {
 public:
  constexpr InlineVectorFieldView() noexcept = default;
  /// `bytes` must hold layout.bytes_per_frame() bytes.
  constexpr InlineVectorFieldView(const std::uint8_t* bytes, InlineVectorLayout layout, double t_s) noexcept
      : bytes_(bytes), layout_(layout), t_s_(t_s) {}

  /// Real macroblocks only; index i = row * mb_cols + col.
  constexpr std::size_t size() const noexcept { return bytes_ ? layout_.blocks() : 0; }
  constexpr double time_s() const noexcept { return t_s_; }
  constexpr const InlineVectorLayout& layout() const noexcept { return layout_; }

  MotionVector<S> operator[](std::size_t i) const noexcept {
    const int cols = layout_.mb_cols();
    return at(static_cast<int>(i / static_cast<std::size_t>(cols)), static_cast<int>(i % static_cast<std::size_t>(cols)));
  }

  /// The Pi encoder's I-frame signature: every block's vector *and SAD* zero (its intra frames,
  /// every 60th by picamera's default, still emit a vector buffer). An inter frame over a real
  /// scene never matches exactly everywhere, so this is no measurement of a standstill: there is
  /// no field (Status::intra_frame).
  bool intra_signature() const noexcept {
    if (!bytes_) return false;
    const std::size_t rows = static_cast<std::size_t>(layout_.mb_rows()), cols = static_cast<std::size_t>(layout_.mb_cols());
    for (std::size_t r = 0; r < rows; ++r) {
      const std::uint8_t* rec =
          bytes_ + r * static_cast<std::size_t>(layout_.stride_records()) * InlineVectorLayout::record_bytes;
      for (std::size_t i = 0; i < cols * InlineVectorLayout::record_bytes; ++i)
        if (rec[i]) return false;
    }
    return true;
  }

 private:
  MotionVector<S> at(int row, int col) const noexcept {
    const std::uint8_t* rec = bytes_ + (static_cast<std::size_t>(row) * static_cast<std::size_t>(layout_.stride_records()) +
                                        static_cast<std::size_t>(col)) *
                                           InlineVectorLayout::record_bytes;
    MotionVector<S> mv;
    const S half = S(layout_.block_px) / S(2) - S(0.5);  // centre of a block, pixel-centre coordinates
    mv.centre_px = {S(col * layout_.block_px) + half, S(row * layout_.block_px) + half};
    mv.displacement_px = {S(static_cast<std::int8_t>(rec[0])), S(static_cast<std::int8_t>(rec[1]))};
    mv.sad = static_cast<std::uint32_t>(rec[2]) | (static_cast<std::uint32_t>(rec[3]) << 8);
    mv.width_px = mv.height_px = static_cast<std::uint16_t>(layout_.block_px);
    mv.weight = S(1);
    // Blocks that hang over the image edge (height not a multiple of 16) are still measurements.
    mv.valid = true;
    return mv;
  }

  const std::uint8_t* bytes_ = nullptr;
  InlineVectorLayout layout_{};
  double t_s_ = 0.0;
};

/// Fields whose vectors are rounded by the encoder (the raspivid layout holds whole pixels, and
/// the Pi's encoder fills it at 2-px resolution): the estimator fits them as intervals.
template <class Field>
struct is_rounded_field : std::false_type {};
template <class S>
struct is_rounded_field<InlineVectorFieldView<S>> : std::true_type {};

}  // namespace egoflow
