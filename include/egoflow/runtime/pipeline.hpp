#pragma once
// The pipeline over any sources: the one loop `egoflow replay`, `egoflow live`, the benchmarks and
// the Python module run, so a live run and the replay of what it recorded agree exactly.
#include <atomic>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "egoflow/core/pipeline/ego_motion.hpp"
#include "egoflow/runtime/source.hpp"

namespace egoflow::runtime {

/// What the estimator saw for one frame pair, for pictures (`egoflow show`) and diagnostics.
struct FieldInspection {
  std::size_t frame = 0;  ///< index of the later frame among the source's frames
  const EgoMotionEstimate* estimate = nullptr;
  const std::vector<MotionVector<float>>* vectors = nullptr;  ///< the field (empty without one)
  const std::vector<std::uint8_t>* inliers = nullptr;         ///< per vector: in the fit's consensus
};

/// How far past a frame the gyro is read before the frame's estimate: its samples must cover the
/// interval, as a live program waits a few ms for them (range and attitude: strictly up to the
/// frame, causal). Python's egoflow.GYRO_LEAD_S, for a program that feeds the estimator itself.
constexpr double kGyroLead_s = 0.02;

struct PipelineOptions {
  bool single_precision = false;  ///< run the core in float (as on the Pi) instead of double
  /// Estimator options; the camera is the one given to run_pipeline. `estimator.fixed_height_m`
  /// > 0 needs no range source.
  EgoMotionOptions estimator;
  /// Called after every frame pair with its field and inlier flags (costs a copy; empty: none).
  std::function<void(const FieldInspection&)> inspect;
};

struct RunSummary {
  std::size_t frames = 0;
  std::size_t pairs = 0;
  std::size_t valid = 0;
  std::vector<std::string> warnings;  ///< e.g. "no gyro.csv: rotation uncompensated"
};

using EstimateCallback = std::function<void(const EgoMotionEstimate&)>;
using ProgressCallback = std::function<void(std::size_t done, std::size_t total)>;

/// The sources of one run (null stream: that sensor is not available).
struct PipelineSources {
  std::unique_ptr<MotionSource> motion;
  std::unique_ptr<GyroStream> gyro;
  std::unique_ptr<RangeStream> range;
  std::unique_ptr<AttitudeStream> attitude;
  std::size_t expected_frames = 0;  ///< for progress (0: unknown)
};

/// For each frame the sensor samples up to it are fed first (gyro to 20 ms past the frame, as a
/// live program waits a few ms for them; range and attitude up to the frame), then the field;
/// `on_estimate` sees one estimate per frame pair. Stops at the motion source's end or when *stop.
RunSummary run_pipeline(const CameraModel<double>& cam, PipelineSources sources, const PipelineOptions& opt,
                        const EstimateCallback& on_estimate, const ProgressCallback& progress = {},
                        const std::atomic<bool>* stop = nullptr);

}  // namespace egoflow::runtime
