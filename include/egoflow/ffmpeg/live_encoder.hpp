#pragma once
// Live encoding source, for cameras without encoder vectors of their own: grey frames are encoded
// with libavcodec — h264_v4l2m2m (the Pi 3/4 hardware encoder on current Raspberry Pi OS) where
// it opens, libx264 elsewhere (ultrafast, zerolatency, one reference, no B-frames) — and the
// packets decoded again with vector export. Each frame's time travels with it through the encoder
// and the decoder (pts in, pts out), and every field the decoder yields is kept, so an encoder
// that holds frames back (a hardware M2M encoder pipelines a few; x264 with lookahead) still
// pairs each field with its own interval. The encoded stream can be written to a file at the same
// time (the flight video comes free).
#include <cstdint>
#include <memory>
#include <string>

#include "egoflow/ffmpeg/h264_vectors.hpp"

namespace egoflow::ffmpeg {

struct LiveEncoderOptions {
  int width_px = 0, height_px = 0;
  double fps = 30.0;
  std::string encoder = "auto";           ///< "auto", "libx264" or "h264_v4l2m2m"
  std::string record_path;                ///< write the Annex B stream here too (empty: no)
  int intra_period = 0;                   ///< 0: a single initial I-frame (best for motion vectors)
  int bitrate_kbps = 2000;                ///< h264_v4l2m2m (libx264 uses constant quality, `crf`)
  std::string x264_preset = "ultrafast";  ///< libx264 speed preset (a simulator affords "medium")
  int crf = 20;
  /// libx264 options on top of the preset and zerolatency: one reference, no B-frames, no scene cuts,
  /// quarter-pel refinement (ultrafast alone searches full pixels only).
  std::string x264_params = "ref=1:bframes=0:scenecut=0:subme=2:me=hex:merange=32";
  bool zerolatency = true;  ///< libx264's zerolatency tune (false: lookahead, frames come back later)
  /// Test seam: hold this many frames before the encoder, as a pipelined hardware encoder does.
  int hold_frames = 0;
};

class LiveEncoder {
 public:
  explicit LiveEncoder(const LiveEncoderOptions& opt);  ///< throws Error if no encoder opens
  ~LiveEncoder();
  LiveEncoder(const LiveEncoder&) = delete;
  LiveEncoder& operator=(const LiveEncoder&) = delete;

  /// The encoder actually used ("libx264" or "h264_v4l2m2m").
  const std::string& encoder() const noexcept;
  /// Encodes one 8-bit grey frame (luma, `stride` bytes per row) taken at t_s and decodes what the
  /// encoder gives back; `out` gets the oldest field not yet taken (its own frame's index and
  /// time). False when there is none yet (the encoder holds the frame).
  bool push(const std::uint8_t* luma, int stride, double t_s, VectorFrame& out);
  /// The next field already decoded, if any (after push: the encoder gave back several).
  bool pop(VectorFrame& out);
  /// No more frames: the encoder gives back what it holds (then pop() them).
  void flush();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace egoflow::ffmpeg
