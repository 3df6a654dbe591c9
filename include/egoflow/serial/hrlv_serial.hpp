#pragma once
// egoflow::serial — the HRLV-EZ4's serial output on a UART or USB-serial adapter (termios,
// 9600 8N1, raw). The EZ4's pin 5 is RS-232 *levels inverted* (0 V = mark): on a Pi's 3.3 V UART
// put an inverter between (e.g. one gate of a 74HC04) or use the TTL variant (MB1043 -TTL, or
// solder the TTL jumper). Lines are read as they come (10 Hz free-running, or one per trigger).
#include <cstddef>
#include <stdexcept>
#include <string>

#include "egoflow/clock.hpp"
#include "egoflow/core/sensors/samples.hpp"

namespace egoflow::serial {

class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct HrlvSerialOptions {
  std::string path = "/dev/ttyAMA0";
  double timeout_s = 0.5;     ///< no complete line for this long: a timeout reading
  double clock_origin_s = 0;  ///< subtracted from CLOCK_MONOTONIC (the recording clock)
  /// The line describes an echo measured before it was sent: 6 bytes at 9600 baud take 6.25 ms.
  double latency_s = 0.00625;
  double reopen_interval_s = 1.0;  ///< a vanished port (USB adapter unplugged) is looked for again
};

class HrlvSerial {
 public:
  /// Opens and configures the port; throws Error naming it (missing, permission, not a tty).
  explicit HrlvSerial(const HrlvSerialOptions& opt);
  ~HrlvSerial();
  HrlvSerial(const HrlvSerial&) = delete;
  HrlvSerial& operator=(const HrlvSerial&) = delete;

  /// The next reading, waiting up to timeout_s: good, no_echo (5000), below_minimum (300),
  /// garbled (a line that is not `R####`; see last_line()), or timeout (nothing, or the port went
  /// away — then it is reopened on later calls).
  RangeSample read();
  const std::string& last_line() const noexcept { return last_line_; }
  const std::string& message() const noexcept { return message_; }
  bool connected() const noexcept { return fd_ >= 0; }

 private:
  void open_port();
  bool take_line(double t_arrival, RangeSample& out);
  HrlvSerialOptions opt_;
  int fd_ = -1;
  std::string buf_, last_line_, message_;
  double last_open_s_ = 0, last_arrival_s_ = 0;
};

}  // namespace egoflow::serial
