#pragma once
// egoflow::runtime — what the pipeline runs on: a motion source (one field per camera frame) and
// typed sensor streams (gyro, range, attitude samples with their status). Interfaces only, so a
// backend that implements one (the Pi's pipes, FFmpeg, OpenCV) includes neither the estimator nor
// the recording format.
#include <cstddef>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

#include "egoflow/core/field/motion_field.hpp"
#include "egoflow/core/sensors/samples.hpp"
#include "egoflow/core/status.hpp"

namespace egoflow::runtime {

/// Thrown by run_pipeline for sources that cannot make a run (no motion source; no range and no
/// fixed height), and by the registry for a URI it cannot open (the message names the URI and
/// what was expected).
class SourceError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// One camera frame from a motion source: either raspivid inline records or a partition list,
/// or no field at all (the first frame, an intra frame) with the reason.
struct MotionFrame {
  double t_s = 0;
  const std::uint8_t* inline_records = nullptr;  ///< raspivid layout, or
  const MotionVector<float>* vectors = nullptr;  ///< a partition list of `count` entries
  std::size_t count = 0;
  Status no_field_reason = Status::ok;  ///< != ok: this frame has no usable field
};

/// A source of motion-vector fields (vectors.bin, video.h264, camera frames, the Pi's pipes).
class MotionSource {
 public:
  virtual ~MotionSource() = default;
  /// The next frame (all frames, the first included); false at the end.
  virtual bool next(MotionFrame& out) = 0;
  /// Problems met so far that did not stop the source (damaged packets, stream warnings).
  virtual std::vector<std::string> warnings() const { return {}; }
};

/// What a sample stream says when asked for the next sample. Files give `sample` until `end`; a
/// live sensor also says `later` when nothing has come yet and waiting longer is not worth it.
enum class Pull { sample, later, end };

/// How a sensor stream is doing, for a status line and the run's summary.
struct StreamHealth {
  std::string status = "ok";  ///< "ok", "end of file", "timeout (reconnecting)", "error: …"
  std::size_t samples = 0;    ///< delivered so far
  std::size_t rejected = 0;   ///< readings that were not values (timeouts, garbled lines)
  std::size_t dropped = 0;    ///< lost to a full queue (a consumer too slow)
  double last_value = 0;      ///< the last sample's first value (rate x, range m, roll rad)
  double rate_hz = 0;         ///< measured sample rate (0: not known)
  std::string message;        ///< the driver's last problem in its own words (empty: none)
};

/// A sensor's samples in time order: GyroSample, RangeSample or AttitudeSample.
template <class Sample>
class SampleStream {
 public:
  using sample_type = Sample;
  virtual ~SampleStream() = default;
  virtual Pull next(Sample& out) = 0;
  virtual StreamHealth health() const { return {}; }
};
using GyroStream = SampleStream<GyroSample>;
using RangeStream = SampleStream<RangeSample>;
using AttitudeStream = SampleStream<AttitudeSample>;

}  // namespace egoflow::runtime
