#pragma once
// Frame times as a stream in the timecode v2 format of rpicam-vid's --save-pts (and raspivid's
// -pts, and a recording's frames.pts): a first line "# timecode format v2", then one time per
// frame in milliseconds. Read as the frames arrive, from a FIFO, a pipe or a file.
#include <cstdio>
#include <string>
#include <vector>

namespace egoflow::runtime {

struct TimecodeOptions {
  std::string path;           ///< FIFO, pipe or file
  double clock_origin_s = 0;  ///< the run's clock is CLOCK_MONOTONIC − this
  /// The writer counts from its own first frame (rpicam-vid): the first frame is put at its
  /// arrival on the run's clock. Off when the times already are on the sensors' clock.
  bool align_to_arrival = true;
};

class TimecodeReader {
 public:
  /// Opens without waiting for the writer (the first next() waits for data); throws SourceError
  /// naming the path if it cannot be opened.
  explicit TimecodeReader(TimecodeOptions opt);
  ~TimecodeReader();
  TimecodeReader(const TimecodeReader&) = delete;
  TimecodeReader& operator=(const TimecodeReader&) = delete;
  /// The next frame's time on the run's clock (ms × 1e-3, as a recording's frames.pts is read);
  /// false at the end, or at a line that is not a later time (then warnings() names path:line).
  bool next(double& t_s);
  const std::vector<std::string>& warnings() const noexcept { return warnings_; }

 private:
  TimecodeOptions opt_;
  int fd_ = -1;
  std::FILE* f_ = nullptr;
  std::size_t line_ = 0, frames_ = 0;
  double offset_s_ = 0, last_s_ = 0;
  std::vector<std::string> warnings_;
};

}  // namespace egoflow::runtime
