#pragma once
// Motion vectors from any H.264 stream through libavcodec's vector export
// (AV_CODEC_FLAG2_EXPORT_MVS → AV_FRAME_DATA_MOTION_VECTORS): one entry per partition (16×16,
// 16×8, 8×16, 8×8, ...), its centre, its quarter-pel vector in egoflow's sign convention (current
// block → content in the reference frame), its area as weight. Files, pipes or stdin ("-"), Annex
// B or a container (MP4, MKV). Single-threaded, low-delay decode: a frame's field is available as
// soon as the frame is decoded.
//
// AVMotionVector carries no reference index, so streams with several reference frames or with
// B-frames cannot be measured frame to frame: they are detected from the stream's parameters and
// warned about; vectors from the future (B-frames) are refused (the frame is reported with status
// refused_reference). Record suitable streams with one reference frame, no B-frames and a single
// initial I-frame (see README).
#include <cstdint>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "egoflow/core/field/motion_field.hpp"
#include "egoflow/core/status.hpp"

namespace egoflow::ffmpeg {

/// The stream could not be opened or is not H.264.
class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct StreamInfo {
  int width_px = 0, height_px = 0;
  int max_reference_frames = 0;  ///< from the SPS (0 = unknown)
  int reorder_delay = 0;         ///< has_b_frames: > 0 means B-frames / reordering
  std::string container;         ///< demuxer name ("h264" for Annex B)
  double time_base_s = 0;
};

struct H264Options {
  /// Frame times (e.g. frames.pts) by output index; empty: the container's timestamps.
  std::vector<double> frame_times_s;
  /// Force a demuxer ("h264" for raw Annex B); empty: probe (stdin and pipes default to "h264").
  std::string format;
};

struct VectorFrame {
  std::int64_t index = 0;  ///< output order
  double t_s = 0;
  char picture_type = '?';  ///< 'I', 'P', 'B'
  /// ok; first_frame / no_consensus for an intra frame (no vectors); refused_reference for
  /// vectors that point to the future.
  Status status = Status::ok;
  std::vector<MotionVector<float>> vectors;  ///< reused between calls
  std::size_t intra_or_skipped = 0;          ///< macroblocks without an exported vector
};

class H264VectorSource {
 public:
  explicit H264VectorSource(const std::string& url, const H264Options& opt = {});
  ~H264VectorSource();
  H264VectorSource(const H264VectorSource&) = delete;
  H264VectorSource& operator=(const H264VectorSource&) = delete;

  const StreamInfo& info() const noexcept;
  /// Warnings about the stream (several references, B-frames) and damage met so far.
  const std::vector<std::string>& warnings() const noexcept;
  /// The next decoded frame; false at the end of the stream. Damaged packets are skipped with a
  /// warning, so the frames before (and after) the damage are still delivered.
  bool next(VectorFrame& out);
  /// Decode only (no vector export), for benchmarking the extraction's cost.
  static std::unique_ptr<H264VectorSource> plain_decoder(const std::string& url, const H264Options& opt = {});

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  H264VectorSource(const std::string& url, const H264Options& opt, bool export_mvs);
};

}  // namespace egoflow::ffmpeg
