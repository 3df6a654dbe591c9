// The L3GD20H driver against an emulated register map at the i2c-dev boundary.
#include <catch2/catch.hpp>
#include <cmath>
#include <memory>

#include "emulated_l3gd20h.hpp"

using namespace egoflow;
using namespace egoflow::i2c;
using egoflow::testing::EmulatedL3gd20h;

namespace {
constexpr double kDeg = M_PI / 180;

std::shared_ptr<EmulatedL3gd20h> device() { return std::make_shared<EmulatedL3gd20h>(); }

// Polls every `every_s` for `seconds`, collecting everything.
std::vector<GyroReading> run(L3gd20h& g, EmulatedL3gd20h& dev, double seconds, double every_s,
                             std::vector<GyroStatus>* statuses = nullptr) {
  std::vector<GyroReading> all;
  const double end = dev.t + seconds;
  while (dev.t < end) {
    dev.advance(every_s);
    const GyroStatus s = g.poll(all);
    if (statuses) statuses->push_back(s);
  }
  return all;
}
}  // namespace

TEST_CASE("register values for rate, bandwidth and full scale", "[i2c][l3gd20h]") {
  L3gd20hOptions o;
  o.odr_hz = 200;
  o.bandwidth_hz = 50;  // 200 Hz offers 12.5 or 70 Hz: the nearer is 70
  const L3gd20hConfig c = l3gd20h_config(o);
  CHECK(int(c.ctrl1) == 0x7F);  // DR 01, BW 11, normal mode, XYZ
  CHECK(c.bandwidth_hz == 70);
  CHECK(int(c.ctrl4) == 0x80);  // BDU, 245 dps
  CHECK(c.sensitivity_dps_per_lsb == Approx(8.75e-3));
  CHECK(int(c.ctrl5) == 0x40);
  CHECK(int(c.fifo_ctrl) == 0x40);  // stream mode
  o.odr_hz = 800;
  o.bandwidth_hz = 100;
  o.full_scale_dps = 2000;
  const L3gd20hConfig d = l3gd20h_config(o);
  CHECK(int(d.ctrl1) == 0xFF);
  CHECK(int(d.ctrl4) == 0xA0);
  CHECK(d.sensitivity_dps_per_lsb == Approx(70e-3));
  o.full_scale_dps = 500;
  CHECK(l3gd20h_config(o).sensitivity_dps_per_lsb == Approx(17.5e-3));
  o.odr_hz = 190;
  CHECK_THROWS_WITH(l3gd20h_config(o), Catch::Contains("190"));
  o.odr_hz = 400;
  o.full_scale_dps = 1000;
  CHECK_THROWS_WITH(l3gd20h_config(o), Catch::Contains("1000"));
}

TEST_CASE("probe: address, WHO_AM_I and configuration", "[i2c][l3gd20h]") {
  auto dev = device();
  SECTION("found at 0x6B, configured as asked") {
    L3gd20h g({}, dev);
    REQUIRE(g.open() == GyroStatus::ok);
    CHECK(g.config().address == 0x6B);
    CHECK(int(dev->regs[0x20]) == 0x7F);
    CHECK(int(dev->regs[0x23]) == 0x80);
    CHECK(int(dev->regs[0x24]) == 0x40);
    CHECK(int(dev->regs[0x2E]) == 0x40);
  }
  SECTION("SDO low: found at 0x6A; an L3GD20 (0xD4) is accepted") {
    dev->address = 0x6A;
    dev->who_am_i = 0xD4;
    L3gd20h g({}, dev);
    REQUIRE(g.open() == GyroStatus::ok);
    CHECK(g.config().address == 0x6A);
    CHECK(int(g.config().who_am_i) == 0xD4);
  }
  SECTION("another chip answers") {
    dev->who_am_i = 0x33;
    L3gd20h g({}, dev);
    CHECK(g.open() == GyroStatus::wrong_id);
    CHECK_THAT(g.message(), Catch::Contains("0x33") && Catch::Contains("0xD7"));
    // With the address given there is no second address to try: still wrong_id, not ok.
    L3gd20hOptions at;
    at.address = 0x6B;
    L3gd20h h(at, dev);
    CHECK(h.open() == GyroStatus::wrong_id);
    CHECK_THAT(h.message(), Catch::Contains("@0x6B: WHO_AM_I is 0x33"));
  }
  SECTION("nothing answers") {
    dev->address = 0x55;
    L3gd20h g({}, dev);
    CHECK(g.open() == GyroStatus::nack);
    CHECK_THAT(g.message(), Catch::Contains("0x6B or 0x6A"));
  }
  SECTION("the bus does not exist") {
    dev->fault = EmulatedL3gd20h::Fault::vanished;
    L3gd20h g({}, dev);
    CHECK(g.open() == GyroStatus::device_lost);
    CHECK_THAT(g.message(), Catch::Contains("/dev/i2c-1") && Catch::Contains("i2c_arm"));
  }
  SECTION("an explicit address") {
    dev->address = 0x6A;
    L3gd20hOptions o;
    o.address = 0x6B;
    L3gd20h g(o, dev);
    CHECK(g.open() == GyroStatus::nack);
  }
}

TEST_CASE("stream-mode FIFO: every sample, in order, correctly scaled and timestamped", "[i2c][l3gd20h]") {
  auto dev = device();
  dev->rate_dps = [](double t) { return Eigen::Vector3d(30 * std::sin(3 * t), -20 * std::cos(2 * t), 90 * std::sin(0.7 * t)); };
  L3gd20hOptions o;
  o.clock_origin_s = 100.0;
  L3gd20h g(o, dev);
  REQUIRE(g.open() == GyroStatus::ok);
  std::vector<GyroStatus> st;
  const auto r = run(g, *dev, 20.0, 0.02, &st);
  for (GyroStatus s : st) CHECK((s == GyroStatus::ok || s == GyroStatus::no_data));
  REQUIRE(dev->lost == 0);
  // All produced samples but those still in the FIFO were delivered, in order.
  REQUIRE(r.size() + dev->fifo_level() == dev->produced.size());
  double worst_t = 0, worst_w = 0;
  for (std::size_t i = 0; i < r.size(); ++i) {
    worst_w = std::max(worst_w, (r[i].rate_rps - dev->produced[i].second * kDeg).cwiseAbs().maxCoeff());
    if (dev->produced[i].first > 103.0) worst_t = std::max(worst_t, std::abs(r[i].t_s - (dev->produced[i].first - 100.0)));
    if (i) CHECK(r[i].t_s > r[i - 1].t_s);
  }
  CHECK(worst_w < 1e-9);
  // Read times jitter by a whole period (5 ms); the locked clock is within half a millisecond.
  CHECK(worst_t < 0.5e-3);
  CHECK(g.measured_odr_hz() == Approx(194.0).epsilon(0.003));
  CHECK(g.samples() == r.size());
}

TEST_CASE("a late reader loses samples: overrun is reported and the clock re-locks", "[i2c][l3gd20h]") {
  auto dev = device();
  L3gd20h g({}, dev);
  REQUIRE(g.open() == GyroStatus::ok);
  std::vector<GyroReading> r;
  run(g, *dev, 2.0, 0.02);
  dev->advance(0.3);  // 58 samples into a 32-level FIFO
  const std::size_t before = r.size();
  CHECK(g.poll(r) == GyroStatus::overrun);
  CHECK(r.size() - before == 32);
  CHECK(dev->lost > 0);
  CHECK(g.overruns() == 1);
  CHECK_THAT(g.message(), Catch::Contains("overrun"));
  const auto after = run(g, *dev, 2.0, 0.02);
  const std::size_t n = dev->produced.size() - dev->fifo_level();
  CHECK(std::abs(after.back().t_s - dev->produced[n - 1].first) < 0.5e-3);
}

TEST_CASE("faults: the driver reports them, keeps running and recovers", "[i2c][l3gd20h]") {
  auto dev = device();
  L3gd20hOptions o;
  L3gd20h g(o, dev);
  REQUIRE(g.open() == GyroStatus::ok);
  run(g, *dev, 0.5, 0.02);
  SECTION("the device stops answering (bus timeout), then returns") {
    dev->fault = EmulatedL3gd20h::Fault::timeout;
    std::vector<GyroReading> r;
    CHECK(g.poll(r) == GyroStatus::timeout);
    CHECK_THAT(g.message(), Catch::Contains("timed out"));
    dev->advance(0.1);
    CHECK(g.poll(r) == GyroStatus::device_lost);  // waits reopen_interval_s before trying again
    dev->advance(0.5);
    CHECK(g.poll(r) == GyroStatus::timeout);  // tried: still not answering
    dev->fault = EmulatedL3gd20h::Fault::none;
    dev->advance(0.6);
    CHECK(g.poll(r) == GyroStatus::no_data);  // reopened and reconfigured: the FIFO starts empty
    CHECK(g.recoveries() == 1);
    std::vector<GyroStatus> st;
    const auto more = run(g, *dev, 1.0, 0.02, &st);
    CHECK(more.size() > 150);
  }
  SECTION("the bus vanishes (adapter unplugged) and comes back") {
    dev->fault = EmulatedL3gd20h::Fault::vanished;
    std::vector<GyroReading> r;
    CHECK(g.poll(r) == GyroStatus::device_lost);
    dev->advance(1.0);
    CHECK(g.poll(r) == GyroStatus::device_lost);
    CHECK_THAT(g.message(), Catch::Contains("no such I2C bus"));
    dev->fault = EmulatedL3gd20h::Fault::none;
    dev->advance(1.0);
    CHECK(g.poll(r) == GyroStatus::no_data);
    CHECK(int(dev->regs[0x2E]) == 0x40);  // reconfigured
    dev->advance(0.05);
    CHECK(g.poll(r) == GyroStatus::ok);
  }
  SECTION("no acknowledge mid-stream") {
    dev->fault = EmulatedL3gd20h::Fault::nack;
    std::vector<GyroReading> r;
    CHECK(g.poll(r) == GyroStatus::nack);
  }
  SECTION("garbage on the bus: the reopened device does not identify") {
    dev->fault = EmulatedL3gd20h::Fault::garbage;
    std::vector<GyroReading> r;
    g.poll(r);  // whatever the FIFO status byte says, nothing crashes
    dev->fault = EmulatedL3gd20h::Fault::timeout;
    g.poll(r);
    dev->fault = EmulatedL3gd20h::Fault::garbage;
    dev->advance(1.0);
    const GyroStatus s = g.poll(r);
    CHECK((s == GyroStatus::wrong_id || s == GyroStatus::bus_error));
  }
  SECTION("a stuck output") {
    dev->fault = EmulatedL3gd20h::Fault::stuck;
    std::vector<GyroStatus> st;
    run(g, *dev, 2.0, 0.02, &st);
    CHECK(st.back() == GyroStatus::stuck);
    CHECK_THAT(g.message(), Catch::Contains("unchanged"));
  }
}

TEST_CASE("die temperature and bias calibration", "[i2c][l3gd20h]") {
  auto dev = device();
  dev->bias_dps = Eigen::Vector3d(1.2, -0.7, 0.35);
  dev->noise_dps = 0.1;
  L3gd20h g({}, dev);
  REQUIRE(g.open() == GyroStatus::ok);
  dev->regs[0x26] = std::uint8_t(std::int8_t(-5));
  CHECK(g.temperature_c() == Approx(30.0));
  SECTION("still: the mean is the bias, within its standard error") {
    REQUIRE(g.calibrate_bias(2.0));
    const double se = 0.1 / std::sqrt(2.0 * 194) * 5 + 8.75e-3;  // 5σ of the mean, plus one LSB
    CHECK((g.bias_rps() / kDeg - dev->bias_dps).cwiseAbs().maxCoeff() < se);
    // What it is known to: the noise over the root of the samples (0.1 °/s over √388), each axis.
    const double sem = 0.1 / std::sqrt(2.0 * 194);
    for (int i = 0; i < 3; ++i) CHECK(g.bias_sigma_rps()[i] / kDeg == Approx(sem).epsilon(0.3));
    const auto r = run(g, *dev, 2.0, 0.02);
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    for (const auto& x : r) mean += x.rate_rps / double(r.size());
    CHECK((mean / kDeg).cwiseAbs().maxCoeff() < 2 * se);
  }
  SECTION("moving: refused, the old bias kept") {
    g.set_bias_rps(Eigen::Vector3d(0.01, 0, 0));
    dev->rate_dps = [](double t) { return Eigen::Vector3d(0, 0, 20 * std::sin(4 * t)); };
    CHECK_FALSE(g.calibrate_bias(1.0));
    CHECK_THAT(g.message(), Catch::Contains("moved"));
    CHECK(g.bias_rps().x() == 0.01);
  }
}
