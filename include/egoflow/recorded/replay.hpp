#pragma once
// Replay of a recording directory through the ego-motion pipeline, and scoring against truth.csv.
#include <atomic>
#include <cstdio>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "egoflow/pipeline/ego_motion.hpp"
#include "egoflow/recorded/recording.hpp"

namespace egoflow::recorded {

/// One camera frame from a motion source: either raspivid inline records or a partition list,
/// or no field at all (the first frame, an intra frame) with the reason.
struct MotionFrame {
  double t_s = 0;
  const std::uint8_t* inline_records = nullptr;  ///< raspivid layout, or
  const MotionVector<float>* vectors = nullptr;  ///< a partition list of `count` entries
  std::size_t count = 0;
  Status no_field_reason = Status::ok;  ///< != ok: this frame has no usable field
};

/// A source of motion-vector fields for replay (vectors.bin here; video.h264 in egoflow::ffmpeg).
class MotionSource {
 public:
  virtual ~MotionSource() = default;
  /// The next frame (all frames, the first included); false at the end.
  virtual bool next(MotionFrame& out) = 0;
  /// Problems met so far that did not stop the source (damaged packets, stream warnings).
  virtual std::vector<std::string> warnings() const { return {}; }
};
using MotionSourceFactory = std::function<std::unique_ptr<MotionSource>(const std::string& dir, const CameraModel<double>& cam,
                                                                        const std::vector<double>& frame_times_s)>;

/// What the estimator saw for one frame pair, for pictures (`egoflow show`) and diagnostics.
struct FieldInspection {
  std::size_t frame = 0;  ///< index of the later frame in frames.pts
  const EgoMotionEstimate* estimate = nullptr;
  const std::vector<MotionVector<float>>* vectors = nullptr;  ///< the field (empty without one)
  const std::vector<std::uint8_t>* inliers = nullptr;         ///< per vector: in the fit's consensus
};

struct ReplayOptions {
  std::string source = "vectors";      ///< motion source: "vectors" (vectors.bin) or a factory's name
  MotionSourceFactory source_factory;  ///< used when source != "vectors"
  bool use_gyro = true;
  bool use_attitude = true;
  bool single_precision = false;  ///< run the core in float (as on the Pi) instead of double
  double fixed_height_m = 0.0;    ///< > 0: no range.csv needed
  /// Estimator options; the camera is taken from camera.yaml.
  EgoMotionOptions estimator;
  /// Called after every frame pair with its field and inlier flags (costs a copy; empty: none).
  std::function<void(const FieldInspection&)> inspect;
};

struct ReplaySummary {
  std::size_t frames = 0;
  std::size_t pairs = 0;
  std::size_t valid = 0;
  std::vector<std::string> warnings;  ///< e.g. "no gyro.csv: rotation uncompensated"
};

using EstimateSink = std::function<void(const EgoMotionEstimate&)>;
using ProgressSink = std::function<void(std::size_t done, std::size_t total)>;

/// A sensor's samples in time order, as rows of its CSV (time first): gyro t,wx,wy,wz; range
/// t,range_m; attitude t,roll,pitch. Files give `sample` until `end`; a live queue also
/// says `later` when nothing has come yet and waiting longer is not worth it.
enum class Pull { sample, later, end };
class SampleStream {
 public:
  virtual ~SampleStream() = default;
  virtual Pull next(std::vector<double>& row) = 0;
};
/// A recording's CSV as a stream.
std::unique_ptr<SampleStream> csv_stream(const std::string& path, const std::vector<std::string>& header);
/// The recording's vectors.bin as a motion source.
std::unique_ptr<MotionSource> vectors_source(const std::string& dir, const CameraModel<double>& cam,
                                             const std::vector<double>& frame_times_s);

/// What the pipeline runs on: any motion source and sensor streams (null: not available).
struct PipelineSources {
  std::unique_ptr<MotionSource> motion;
  std::unique_ptr<SampleStream> gyro, range, attitude;
  std::size_t expected_frames = 0;  ///< for progress (0: unknown)
};

/// The pipeline over any sources: for each frame the sensor samples up to it are fed first (gyro
/// to 20 ms past the frame, as a live program waits a few ms for them; range and attitude up to
/// the frame), then the field. `replay` and `egoflow live` both run this, so a live run and the
/// replay of what it recorded agree exactly. Stops at the motion source's end or when *stop.
ReplaySummary run_pipeline(const CameraModel<double>& cam, PipelineSources sources, const ReplayOptions& opt,
                           const EstimateSink& sink, const ProgressSink& progress = {}, const std::atomic<bool>* stop = nullptr);

/// Runs the pipeline over DIR; one call of `sink` per frame pair. Throws FormatError for bad input.
ReplaySummary replay(const std::string& dir, const ReplayOptions& opt, const EstimateSink& sink,
                     const ProgressSink& progress = {});

/// The estimate CSV (`egoflow replay --output`): header and one row per frame pair.
void write_estimate_header(std::FILE* f);
void write_estimate_row(std::FILE* f, const EgoMotionEstimate& e);
/// The same row into `buf` (with its newline); returns its length (truncated to size − 1).
std::size_t format_estimate_row(char* buf, std::size_t size, const EgoMotionEstimate& e);

struct EstimateRow {
  double t_s, vx_mps, vy_mps, yaw_rate_rps, x_m, y_m, yaw_rad;
  bool valid;
};
/// Reads the columns scoring needs from an estimate CSV (by name; other columns are ignored).
std::vector<EstimateRow> read_estimates(const std::string& path);

struct Score {
  std::size_t pairs = 0, valid = 0, matched = 0;
  double mean_velocity_error_mps = 0, std_velocity_error_mps = 0;  ///< |v_est − v_true| over valid pairs
  double yaw_rate_rms_dps = 0;
  double final_position_error_m = 0, path_length_m = 0;
  double final_position_error_pct() const { return path_length_m > 0 ? 100.0 * final_position_error_m / path_length_m : 0; }
  double invalid_share() const { return pairs ? 1.0 - double(valid) / double(pairs) : 0; }
};

/// Compares estimates with truth: the true velocity of pair (k−1, k) is Rz(ψ_mid)ᵀ·(p_k − p_{k−1})/Δt
/// with ψ_mid = yaw_{k−1} + wrap(yaw_k − yaw_{k−1})/2 (the heading at the interval's middle, as the
/// estimator expresses it), the true yaw rate wrap(yaw_k − yaw_{k−1})/Δt; the integrated pose is
/// compared start-aligned at the last matched frame.
Score score(const std::vector<TruthRow>& truth, const std::vector<EstimateRow>& est);

}  // namespace egoflow::recorded
