#pragma once
// A recording directory (docs/recording-format.md) as pipeline sources: vectors.bin as the motion
// source, gyro.csv / range.csv / attitude.csv as sample streams, and `replay`, which runs the
// pipeline over all of it. The format itself (readers, writers) is egoflow::recorded.
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "egoflow/recorded/recording.hpp"
#include "egoflow/runtime/pipeline.hpp"
#include "egoflow/runtime/registry.hpp"

namespace egoflow::runtime {

/// Opens another motion source over a recording (its video.h264, its frames): (dir, camera,
/// frames.pts times).
using MotionSourceFactory = std::function<std::unique_ptr<MotionSource>(const std::string& dir, const CameraModel<double>& cam,
                                                                        const std::vector<double>& frame_times_s)>;

/// The recording's vectors.bin as a motion source (throws recorded::FormatError on a size mismatch).
std::unique_ptr<MotionSource> vectors_source(const std::string& dir, const CameraModel<double>& cam,
                                             const std::vector<double>& frame_times_s);
/// A recording's CSV as a stream (range rows are good readings: the file holds what was measured).
/// With `cut`, a cut last line is not read and is noted there (recorded::CsvReader).
std::unique_ptr<GyroStream> gyro_file(const std::string& path, recorded::Cut* cut = nullptr);
std::unique_ptr<RangeStream> range_file(const std::string& path, recorded::Cut* cut = nullptr);
std::unique_ptr<AttitudeStream> attitude_file(const std::string& path, recorded::Cut* cut = nullptr);

struct ReplayOptions : PipelineOptions {
  std::string source = "vectors";      ///< motion source: "vectors" (vectors.bin) or a factory's name
  MotionSourceFactory source_factory;  ///< used when source != "vectors"
  bool use_gyro = true;
  bool use_attitude = true;
};

/// Runs the pipeline over DIR; one call of `on_estimate` per frame pair. Throws
/// recorded::FormatError for bad input. A recording cut at its end replays its consistent prefix
/// (recorded::index_recording); the summary's first warning then starts with "recording cut: ".
RunSummary replay(const std::string& dir, const ReplayOptions& opt, const EstimateCallback& on_estimate,
                  const ProgressCallback& progress = {});

/// A recording's files as a live run's stand-ins: `recording:DIR` (its frames.pts + vectors.bin, a
/// stand-in camera) and `file:PATH` for the gyro, range and attitude CSVs. Each sensor file runs in
/// its own thread like a device: on demand (the pipeline waits for it, so a live run equals the
/// replay), or with OpenContext::realtime at its own timestamps (the camera too).
void add_recording_stand_ins(SourceRegistry& registry);

}  // namespace egoflow::runtime
