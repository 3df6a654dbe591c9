// libgpiod v1 (Debian 12 / Raspberry Pi OS bookworm ship 1.6) behind the EdgeSource and
// OutputLine interfaces.
#include <gpiod.h>

#include <cerrno>
#include <cmath>
#include <cstring>
#include <thread>

#include "egoflow/clock.hpp"
#include "egoflow/gpio/pulse_width.hpp"

namespace egoflow::gpio {

namespace {

// The chip and one requested line, released together.
struct Line {
  gpiod_chip* chip = nullptr;
  gpiod_line* line = nullptr;
  std::string name;
  Line(const std::string& chip_name, unsigned offset) : name(chip_name + ":" + std::to_string(offset)) {
    chip = gpiod_chip_open_lookup(chip_name.c_str());
    if (!chip) throw Error("gpio " + name + ": cannot open the chip: " + std::strerror(errno) + " (gpiodetect lists the chips)");
    line = gpiod_chip_get_line(chip, offset);
    if (!line) {
      const int e = errno;
      gpiod_chip_close(chip);
      throw Error("gpio " + name + ": no such line: " + std::strerror(e) + " (gpioinfo lists the lines)");
    }
  }
  ~Line() {
    if (line) gpiod_line_release(line);
    if (chip) gpiod_chip_close(chip);
  }
  Line(const Line&) = delete;
  Line& operator=(const Line&) = delete;
};

class GpiodEdges final : public EdgeSource {
 public:
  GpiodEdges(const std::string& chip, unsigned offset, const std::string& consumer) : l_(chip, offset) {
    if (gpiod_line_request_both_edges_events(l_.line, consumer.c_str()) != 0)
      throw Error("gpio " + l_.name + ": cannot request edge events: " + std::strerror(errno) + " (is the line in use?)");
  }
  int wait(double timeout_s, Edge& out) override {
    const double s = std::max(0.0, timeout_s);
    timespec ts{time_t(s), long((s - std::floor(s)) * 1e9)};
    const int r = gpiod_line_event_wait(l_.line, &ts);
    if (r < 0) {
      message_ = "gpio " + l_.name + ": " + std::strerror(errno);
      return -1;
    }
    if (r == 0) return 0;
    gpiod_line_event ev{};
    if (gpiod_line_event_read(l_.line, &ev) != 0) {
      message_ = "gpio " + l_.name + ": reading the event: " + std::strerror(errno);
      return -1;
    }
    out.rising = ev.event_type == GPIOD_LINE_EVENT_RISING_EDGE;
    out.t_s = double(ev.ts.tv_sec) + 1e-9 * double(ev.ts.tv_nsec);
    return 1;
  }
  std::string message() const override { return message_; }

 private:
  Line l_;
  std::string message_;
};

class GpiodOutput final : public OutputLine {
 public:
  GpiodOutput(const std::string& chip, unsigned offset, const std::string& consumer) : l_(chip, offset) {
    if (gpiod_line_request_output(l_.line, consumer.c_str(), 0) != 0)
      throw Error("gpio " + l_.name + ": cannot request it as an output: " + std::strerror(errno) + " (is the line in use?)");
  }
  bool set(bool high) override { return gpiod_line_set_value(l_.line, high ? 1 : 0) == 0; }
  double monotonic_s() override { return egoflow::monotonic_s(); }
  void sleep_s(double s) override { std::this_thread::sleep_for(std::chrono::duration<double>(s)); }

 private:
  Line l_;
};

}  // namespace

std::unique_ptr<EdgeSource> open_edges(const std::string& chip, unsigned line, const std::string& consumer) {
  return std::make_unique<GpiodEdges>(chip, line, consumer);
}
std::unique_ptr<OutputLine> open_output(const std::string& chip, unsigned line, const std::string& consumer) {
  return std::make_unique<GpiodOutput>(chip, line, consumer);
}

}  // namespace egoflow::gpio
