// The HRLV-EZ4 pulse-width decoding and trigger against timed edge events.
#include <catch2/catch.hpp>
#include <cmath>
#include <deque>

#include "egoflow/gpio/pulse_width.hpp"

using namespace egoflow;
using namespace egoflow::gpio;

namespace {
// Edges as the kernel would timestamp them; an error can be injected.
class TimedEdges final : public EdgeSource {
 public:
  std::deque<Edge> edges;
  bool error = false;
  int wait(double, Edge& out) override {
    if (error) return -1;
    if (edges.empty()) return 0;
    out = edges.front();
    edges.pop_front();
    return 1;
  }
  std::string message() const override { return "gpiochip0:17: No such device"; }
  void pulse(double t, double width_us) {
    edges.push_back({true, t});
    edges.push_back({false, t + width_us * 1e-6});
  }
};

class RecordingLine final : public OutputLine {
 public:
  std::vector<std::pair<double, bool>> sets;
  double t = 10.0;
  bool set(bool high) override {
    sets.emplace_back(t, high);
    return true;
  }
  double monotonic_s() override { return t; }
  void sleep_s(double s) override { t += s; }
};
}  // namespace

TEST_CASE("pulse widths become ranges at 1 us per mm, stamped mid-pulse", "[gpio][hrlv]") {
  auto edges = std::make_unique<TimedEdges>();
  TimedEdges& e = *edges;
  PulseWidthOptions o;
  o.clock_origin_s = 100;
  HrlvPulseWidth pw(std::move(edges), o);
  e.pulse(101.0, 1234.0);
  e.pulse(101.1, 5000.0);
  e.pulse(101.2, 300.0);
  e.pulse(101.3, 40.0);                // a glitch
  e.pulse(101.4, 9000.0);              // broken
  e.edges.push_back({false, 101.45});  // a fall first: started mid-pulse
  e.pulse(101.5, 2500.0);
  e.edges.push_back({true, 101.6});  // a rise whose fall never comes, then a new pulse
  e.pulse(101.7, 800.0);
  RangeSample r = pw.read();
  CHECK(r.status == RangeStatus::good);
  CHECK(r.range_m == Approx(1.234));
  CHECK(r.t_s == Approx(1.0 + 0.000617).margin(1e-9));
  CHECK(pw.read().status == RangeStatus::no_echo);
  CHECK(pw.read().status == RangeStatus::below_minimum);
  CHECK(pw.read().status == RangeStatus::garbled);
  CHECK_THAT(pw.message(), Catch::Contains("40"));
  CHECK(pw.read().status == RangeStatus::garbled);
  r = pw.read();
  CHECK(r.status == RangeStatus::good);
  CHECK(r.range_m == Approx(2.5));
  r = pw.read();
  CHECK(r.range_m == Approx(0.8));
  CHECK(r.t_s == Approx(1.7004).margin(1e-9));
  CHECK(pw.read().status == RangeStatus::timeout);
  e.error = true;
  CHECK(pw.read().status == RangeStatus::timeout);
  CHECK_THAT(pw.message(), Catch::Contains("No such device"));
}

TEST_CASE("the trigger pulse is at least 20 us long and returns its time", "[gpio][hrlv]") {
  auto line = std::make_unique<RecordingLine>();
  RecordingLine& l = *line;
  HrlvTrigger trig(std::move(line));
  REQUIRE(l.sets.size() == 1);
  CHECK_FALSE(l.sets[0].second);  // held low: the part waits for triggers
  const double t = trig.trigger();
  CHECK(t == 10.0);
  REQUIRE(l.sets.size() == 3);
  CHECK(l.sets[1].second);
  CHECK_FALSE(l.sets[2].second);
  CHECK(l.sets[2].first - l.sets[1].first >= 20e-6);
}

TEST_CASE("libgpiod: a chip that does not exist is named in the error", "[gpio]") {
  CHECK_THROWS_WITH(open_edges("gpiochip-nonexistent", 17), Catch::Contains("gpiochip-nonexistent:17"));
  CHECK_THROWS_WITH(open_output("gpiochip-nonexistent", 27), Catch::Contains("gpiochip-nonexistent:27"));
}
