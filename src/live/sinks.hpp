#pragma once
// The live program's own sinks (runtime::Sink): the status line on a terminal, and a function
// called per estimate. Private to src/live.
#include <unistd.h>

#include <cstdio>
#include <functional>
#include <string>
#include <utility>

#include "egoflow/clock.hpp"
#include "egoflow/core/constants.hpp"
#include "egoflow/recorded/recording.hpp"
#include "egoflow/runtime/sink.hpp"
#include "egoflow/runtime/source.hpp"

namespace egoflow::live {

// The estimate's line on a terminal, twice a second.
class StatusLine final : public runtime::Sink {
 public:
  StatusLine(const runtime::GyroStream* gyro, const runtime::RangeStream* range, const recorded::RecordingWriter* rec,
             std::function<std::string()> link)
      : gyro_(gyro), range_(range), rec_(rec), link_(std::move(link)) {}
  void write(const EgoMotionEstimate& e) override {
    ++frames_;
    valid_ += e.valid;
    const double now = monotonic_s();
    if (now - last_ <= 0.5) return;
    last_ = now;
    char g[96] = "none", r[96] = "none";
    if (gyro_) {
      const runtime::StreamHealth h = gyro_->health();
      std::snprintf(g, sizeof g, h.rate_hz > 0 ? "%s %.0f Hz" : "%s", h.status.c_str(), h.rate_hz);
    }
    if (range_) {
      const runtime::StreamHealth h = range_->health();
      std::snprintf(r, sizeof r, "%s %.3f m", h.status.c_str(), h.last_value);
    }
    // A recording that stopped (a full disk) says so on every line, not once among the warnings.
    const char* rec = !rec_ ? "" : rec_->failure().empty() ? "  rec ok" : "  rec STOPPED";
    const std::string link = link_ ? "  mavlink " + link_() : "";
    std::fprintf(stderr, "\r%7.1f s  %zu frames  valid %5.1f %%  gyro %s  range %s  v %+.2f %+.2f m/s  yaw %+6.1f deg/s%s%s   ",
                 e.t_s, frames_, 100.0 * double(valid_) / double(frames_), g, r, e.velocity_mps.x(), e.velocity_mps.y(),
                 e.yaw_rate_rps * 180 / kPi, rec, link.c_str());
  }
  void close() override {
    if (frames_) std::fprintf(stderr, "\n");
  }

 private:
  const runtime::GyroStream* gyro_;
  const runtime::RangeStream* range_;
  const recorded::RecordingWriter* rec_;
  std::function<std::string()> link_;  // what the MAVLink link dropped, in short (empty: no link)
  std::size_t frames_ = 0, valid_ = 0;
  double last_ = 0;
};

// Calls a function per estimate.
class CallbackSink final : public runtime::Sink {
 public:
  explicit CallbackSink(std::function<void(const EgoMotionEstimate&)> f) : f_(std::move(f)) {}
  void write(const EgoMotionEstimate& e) override { f_(e); }

 private:
  std::function<void(const EgoMotionEstimate&)> f_;
};

}  // namespace egoflow::live
