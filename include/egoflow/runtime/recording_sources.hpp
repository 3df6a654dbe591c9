#pragma once
// A recording directory (docs/recording-format.md) as pipeline sources: vectors.bin as the motion
// source, gyro.csv / range.csv / attitude.csv as sample streams, and `replay`, which runs the
// pipeline over all of it. The format itself (readers, writers) is egoflow::recorded.
#include <functional>
#include <initializer_list>
#include <memory>
#include <string>
#include <vector>

#include "egoflow/recorded/recording.hpp"
#include "egoflow/runtime/pipeline.hpp"
#include "egoflow/runtime/registry.hpp"

namespace egoflow::runtime {

/// The recording's vectors.bin as a motion source (throws recorded::FormatError on a size mismatch).
std::unique_ptr<MotionSource> vectors_source(const std::string& dir, const CameraModel<double>& cam,
                                             const std::vector<double>& frame_times_s);
/// A recording's CSV as a stream (range rows are good readings: the file holds what was measured).
/// With `cut`, a cut last line is not read and is noted there (recorded::CsvReader).
std::unique_ptr<GyroStream> gyro_file(const std::string& path, recorded::Cut* cut = nullptr);
std::unique_ptr<RangeStream> range_file(const std::string& path, recorded::Cut* cut = nullptr);
std::unique_ptr<AttitudeStream> attitude_file(const std::string& path, recorded::Cut* cut = nullptr);

struct ReplayOptions : PipelineOptions {
  /// The motion source's URI: a scheme alone (vectors, h264, frames) reads the recording's own
  /// file, `h264:FILE` another; the frame times are the recording's frames.pts.
  std::string source = "vectors";
  /// Where `source` is looked up; null: recording_registry() (vectors, recording:, file:).
  std::shared_ptr<const SourceRegistry> sources;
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
/// Also `vectors[:FILE]` (a recording's vectors.bin), and `h264`, `frames` as missing until the
/// ffmpeg / opencv components add theirs.
void add_recording_stand_ins(SourceRegistry& registry);

/// A registry with the recording stand-ins and what each of `add` adds, in order: e.g.
/// `registry_with({ffmpeg::add_sources, opencv::add_sources})`.
std::shared_ptr<SourceRegistry> registry_with(std::initializer_list<void (*)(SourceRegistry&)> add = {});

}  // namespace egoflow::runtime
