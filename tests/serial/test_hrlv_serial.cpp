// The HRLV-EZ4 serial driver through a real pseudo-terminal pair fed with `R####\r` lines.
#include <fcntl.h>
#include <stdlib.h>
#include <unistd.h>

#include <catch2/catch.hpp>
#include <cstdio>
#include <string>

#include "egoflow/core/sonar/hrlv.hpp"
#include "egoflow/serial/hrlv_serial.hpp"
#include "support/recording_writer.hpp"

using namespace egoflow;
using namespace egoflow::serial;

namespace {
// The sensor's side of the line: a pty master; the driver opens its slave by name.
struct FakeSonar {
  int master = -1;
  std::string slave;
  FakeSonar() {
    master = posix_openpt(O_RDWR | O_NOCTTY);
    REQUIRE(master >= 0);
    REQUIRE(grantpt(master) == 0);
    REQUIRE(unlockpt(master) == 0);
    slave = ptsname(master);
  }
  ~FakeSonar() { close_line(); }
  void send(const std::string& s) const { REQUIRE(::write(master, s.data(), s.size()) == ssize_t(s.size())); }
  void close_line() {
    if (master >= 0) ::close(master);
    master = -1;
  }
};

HrlvSerialOptions options(const std::string& path) {
  HrlvSerialOptions o;
  o.path = path;
  o.timeout_s = 0.2;
  o.reopen_interval_s = 0.05;
  return o;
}
}  // namespace

TEST_CASE("HRLV serial lines decoded with their status", "[serial][hrlv]") {
  double m = -1;
  CHECK(sonar::parse_hrlv_line("R1234", 5, m) == RangeStatus::good);
  CHECK(m == Approx(1.234));
  CHECK(sonar::parse_hrlv_line("R5000", 5, m) == RangeStatus::no_echo);
  CHECK(sonar::parse_hrlv_line("R0300", 5, m) == RangeStatus::below_minimum);
  CHECK(sonar::parse_hrlv_line("R0301", 5, m) == RangeStatus::good);
  for (const char* bad : {"R12a4", "R123", "1234", "R12345", "", "r1234", "R-123"}) {
    INFO(bad);
    CHECK(sonar::parse_hrlv_line(bad, std::string(bad).size(), m) == RangeStatus::garbled);
    CHECK(m == 0);
  }
}

TEST_CASE("HRLV serial through a pseudo-terminal", "[serial][hrlv]") {
  FakeSonar sonar;
  HrlvSerial s(options(sonar.slave));
  SECTION("one reading per line, stamped when its CR arrived") {
    sonar.send("R1234\r");
    const double before = monotonic_s();
    const RangeSample r = s.read();
    CHECK(r.status == RangeStatus::good);
    CHECK(r.range_m == Approx(1.234));
    CHECK(r.t_s == Approx(before - 0.00625).margin(0.05));
  }
  SECTION("several lines in one chunk, and a line split across chunks") {
    sonar.send("R1000\rR2000\rR30");
    CHECK(s.read().range_m == Approx(1.0));
    CHECK(s.read().range_m == Approx(2.0));
    sonar.send("00\r");
    const RangeSample r = s.read();
    CHECK(r.status == RangeStatus::good);
    CHECK(r.range_m == Approx(3.0));
  }
  SECTION("no echo, below the minimum, garbled lines, then good ones again") {
    sonar.send("R5000\rR0300\rR1x34\r\x01\xffjunk\rR0765\r");
    CHECK(s.read().status == RangeStatus::no_echo);
    CHECK(s.read().status == RangeStatus::below_minimum);
    CHECK(s.read().status == RangeStatus::garbled);
    CHECK(s.last_line() == "R1x34");
    CHECK_THAT(s.message(), Catch::Contains("R1x34"));
    CHECK(s.read().status == RangeStatus::garbled);
    const RangeSample r = s.read();
    CHECK(r.status == RangeStatus::good);
    CHECK(r.range_m == Approx(0.765));
  }
  SECTION("a line of noise without CR does not grow without bound") {
    sonar.send(std::string(500, 'x') + "\rR1111\r");
    CHECK(s.read().status == RangeStatus::garbled);
    CHECK(s.read().range_m == Approx(1.111));
  }
  SECTION("silence is a timeout") {
    const double t0 = monotonic_s();
    CHECK(s.read().status == RangeStatus::timeout);
    CHECK(monotonic_s() - t0 == Approx(0.2).margin(0.1));
    CHECK_THAT(s.message(), Catch::Contains("no reading"));
  }
  SECTION("the port goes away and comes back") {
    // The driver opens a name we control, like a udev symlink to a USB-serial adapter.
    const std::string dir = testing::make_temp_dir("tty");
    const std::string link = dir + "/sonar";
    REQUIRE(symlink(sonar.slave.c_str(), link.c_str()) == 0);
    HrlvSerial t(options(link));
    sonar.send("R1500\r");
    CHECK(t.read().status == RangeStatus::good);
    sonar.close_line();
    CHECK(t.read().status == RangeStatus::timeout);
    CHECK_FALSE(t.connected());
    CHECK_THAT(t.message(), Catch::Contains("went away"));
    FakeSonar again;
    REQUIRE(unlink(link.c_str()) == 0);
    REQUIRE(symlink(again.slave.c_str(), link.c_str()) == 0);
    usleep(60000);
    again.send("R1600\r");
    RangeSample r = t.read();
    if (r.status == RangeStatus::timeout) r = t.read();  // the first call may only reopen
    CHECK(t.connected());
    // Bytes sent before the reopen are flushed with the partial line: send again.
    if (r.status != RangeStatus::good) {
      again.send("R1600\r");
      r = t.read();
    }
    CHECK(r.status == RangeStatus::good);
    CHECK(r.range_m == Approx(1.6));
  }
}

TEST_CASE("HRLV serial: ports that cannot be used", "[serial][hrlv]") {
  CHECK_THROWS_WITH(HrlvSerial(options("/dev/nonexistent-tty")), Catch::Contains("/dev/nonexistent-tty"));
  const std::string dir = testing::make_temp_dir("notatty");
  std::FILE* f = std::fopen((dir + "/file").c_str(), "wb");
  std::fclose(f);
  CHECK_THROWS_WITH(HrlvSerial(options(dir + "/file")), Catch::Contains("not a serial port"));
}
