#pragma once
// egoflow::gpio — the HRLV-EZ4's pulse-width output read as both-edge events through libgpiod
// (v1 API) with the kernel's timestamps, and its trigger pin driven through libgpiod so ranging
// can be synchronised with the camera. The edge and output lines sit behind small interfaces,
// so the decoding is tested against timed edge events without hardware.
#include <cstdint>
#include <memory>
#include <stdexcept>
#include <string>

#include "egoflow/core/sensors/samples.hpp"

namespace egoflow::gpio {

class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct Edge {
  bool rising = false;
  double t_s = 0;  ///< CLOCK_MONOTONIC, from the kernel's event timestamp
};

/// Edges of one input line.
class EdgeSource {
 public:
  virtual ~EdgeSource() = default;
  /// Waits up to timeout_s for the next edge: 1 got one, 0 timeout, −1 error (message()).
  virtual int wait(double timeout_s, Edge& out) = 0;
  virtual std::string message() const = 0;
};
/// One output line.
class OutputLine {
 public:
  virtual ~OutputLine() = default;
  virtual bool set(bool high) = 0;
  virtual double monotonic_s() = 0;
  virtual void sleep_s(double s) = 0;
};

/// libgpiod v1: `chip` is a name, number or path (gpiochip0, 0, /dev/gpiochip0). Throws Error
/// naming chip and line. Line event timestamps are CLOCK_MONOTONIC from Linux 5.7 on.
std::unique_ptr<EdgeSource> open_edges(const std::string& chip, unsigned line, const std::string& consumer = "egoflow");
std::unique_ptr<OutputLine> open_output(const std::string& chip, unsigned line, const std::string& consumer = "egoflow");

struct PulseWidthOptions {
  double timeout_s = 0.25;  ///< no complete pulse for this long: a timeout reading
  double clock_origin_s = 0;
  double min_width_us = 250;   ///< shorter: a glitch, not a reading (the part's minimum is 300)
  double max_width_us = 5500;  ///< longer: a broken pulse (the part's maximum is 5000)
};

/// Decodes pulses (rising → falling) into range readings stamped at the pulse's middle.
class HrlvPulseWidth {
 public:
  HrlvPulseWidth(std::unique_ptr<EdgeSource> edges, const PulseWidthOptions& opt = {});
  RangeSample read();
  const std::string& message() const noexcept { return message_; }

 private:
  std::unique_ptr<EdgeSource> edges_;
  PulseWidthOptions opt_;
  bool have_rise_ = false;
  double rise_t_ = 0;
  std::string message_;
};

/// Drives the HRLV's pin 4: held low the part stops ranging; a high pulse of ≥ 20 µs starts one
/// reading (about 100 ms later on pin 2 / pin 5).
class HrlvTrigger {
 public:
  explicit HrlvTrigger(std::unique_ptr<OutputLine> line);
  /// Starts one reading; returns its start time (CLOCK_MONOTONIC) or NaN if the line failed.
  double trigger();

 private:
  std::unique_ptr<OutputLine> line_;
};

}  // namespace egoflow::gpio
