// MAVLink framing (hand-checked bytes), the parser's handling of bad input, the flow's signs on
// synthetic flights through the estimator, and the sink's side of the link (system id, TIMESYNC).
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <catch2/catch.hpp>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <iterator>
#include <vector>

#include "egoflow/clock.hpp"
#include "egoflow/mavlink/connection.hpp"
#include "egoflow/mavlink/protocol.hpp"
#include "egoflow/mavlink/sink.hpp"
#include "egoflow/runtime/recording_sources.hpp"
#include "support/recording_writer.hpp"
#include "support/udp.hpp"

using namespace egoflow;
using namespace egoflow::mavlink;

namespace {

std::vector<std::uint8_t> frame_of(std::uint8_t seq, std::uint32_t id, const Payload& p, std::uint8_t sysid = 1) {
  std::vector<std::uint8_t> f(kMaxFrame);
  f.resize(encode_v2(f.data(), seq, sysid, 191, id, p));
  return f;
}

std::vector<Packet> parse(const std::vector<std::uint8_t>& bytes, ParseStats* stats = nullptr, std::size_t chunk = 7) {
  Parser parser;
  std::vector<Packet> out;
  for (std::size_t i = 0; i < bytes.size(); i += chunk)
    parser.feed(bytes.data() + i, std::min(chunk, bytes.size() - i), [&](const Packet& p) { out.push_back(p); });
  if (stats) *stats = parser.stats();
  return out;
}

}  // namespace

TEST_CASE("MAVLink 2 frames, byte for byte", "[mavlink]") {
  const std::uint8_t check[] = {'1', '2', '3', '4', '5', '6', '7', '8', '9'};
  CHECK(crc_x25(check, sizeof check) == 0x6F91);  // CRC-16/MCRF4XX's check value
  CHECK(crc_extra(msg::heartbeat) == 50);
  CHECK(crc_extra(msg::optical_flow) == 175);
  CHECK(crc_extra(msg::vision_speed_estimate) == 208);
  CHECK(crc_extra(msg::optical_flow_rad) == 138);
  CHECK(crc_extra(msg::distance_sensor) == 85);
  CHECK(crc_extra(msg::odometry) == 91);
  CHECK(crc_extra(12345) == -1);
  // Worked by hand (header, little-endian payload, X.25 over bytes 1… plus CRC_EXTRA).
  CHECK(frame_of(0, msg::heartbeat, pack_heartbeat()) == std::vector<std::uint8_t>{0xFD, 0x09, 0x00, 0x00, 0x00, 0x01, 0xBF,
                                                                                   0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00,
                                                                                   0x12, 0x08, 0x00, 0x04, 0x03, 0xAE, 0xC6});
  // TIMESYNC with ts1 = 0: MAVLink 2 drops the payload's 14 trailing zero bytes.
  CHECK(frame_of(5, msg::timesync, pack_timesync(123456789, 0)) == std::vector<std::uint8_t>{0xFD, 0x04, 0x00, 0x00, 0x05, 0x01,
                                                                                             0xBF, 0x6F, 0x00, 0x00, 0x15, 0xCD,
                                                                                             0x5B, 0x07, 0x31, 0x7D});
  const std::vector<std::uint8_t> ds = frame_of(7, msg::distance_sensor, pack_distance_sensor(1000, 1.23, 0.30, 5.00, 100, 0));
  const std::vector<std::uint8_t> ds_head{0xFD, 0x27, 0x00, 0x00, 0x07, 0x01, 0xBF, 0x84, 0x00, 0x00, 0xE8, 0x03,
                                          0x00, 0x00, 0x1E, 0x00, 0xF4, 0x01, 0x7B, 0x00, 0x01, 0x00, 0x19, 0xFF};
  REQUIRE(ds.size() == 10 + 39 + 2);
  CHECK(std::vector<std::uint8_t>(ds.begin(), ds.begin() + 24) == ds_head);
  CHECK(ds[48] == 100);  // signal_quality, the last extension field
  CHECK(ds[49] == 0xC7);
  CHECK(ds[50] == 0x7A);
}

TEST_CASE("the parser: good frames back, bad input counted and skipped", "[mavlink][parser]") {
  FlowReport r;
  r.time_usec = 1234567;
  r.integration_time_us = 33333;
  r.integrated_x = 0.01f;
  r.integrated_y = -0.02f;
  r.distance_m = 1.5f;
  r.quality = 200;
  r.valid = true;
  std::vector<std::uint8_t> bytes;
  auto add = [&](const std::vector<std::uint8_t>& f) { bytes.insert(bytes.end(), f.begin(), f.end()); };
  add({0x00, 0x13, 0xFD});  // garbage, and a lone start byte
  add(frame_of(1, msg::optical_flow_rad, pack_optical_flow_rad(r, 3)));
  std::vector<std::uint8_t> bad = frame_of(2, msg::odometry, pack_odometry(r, 0));
  bad[20] ^= 0x40;  // a flipped bit: CRC error
  add(bad);
  add({0xFE, 0x09, 0x00, 0x01, 0x01, 0x00, 0, 0, 0, 0, 0x12, 0x08, 0, 4, 3, 0, 0});  // a MAVLink 1 heartbeat (bad CRC too)
  std::vector<std::uint8_t> v1{0xFE, 0x09, 0x07, 0x01, 0x01, 0x00, 0, 0, 0, 0, 0x12, 0x08, 0, 4, 3};
  std::uint16_t crc = crc_accumulate(50, crc_x25(v1.data() + 1, v1.size() - 1));
  v1.push_back(std::uint8_t(crc & 0xFF));
  v1.push_back(std::uint8_t(crc >> 8));
  add(v1);  // a good MAVLink 1 frame: counted, skipped
  Payload unknown;
  unknown.size = 4;
  unknown.put<std::uint32_t>(0, 0xDEADBEEF);
  add(frame_of(3, 60000, unknown));  // a message this module does not know
  add(frame_of(4, msg::heartbeat, pack_heartbeat(), 42));
  std::vector<std::uint8_t> cut = frame_of(5, msg::heartbeat, pack_heartbeat());
  cut.resize(cut.size() - 3);  // a truncated frame at the end
  add(cut);
  for (std::size_t chunk : {std::size_t(1), std::size_t(7), bytes.size()}) {
    ParseStats st;
    const std::vector<Packet> got = parse(bytes, &st, chunk);
    REQUIRE(got.size() == 2);
    CHECK(got[0].msgid == msg::optical_flow_rad);
    CHECK(got[0].payload.get<std::uint64_t>(0) == 1234567);
    CHECK(got[0].payload.get<float>(12) == 0.01f);
    CHECK(got[0].payload.get<float>(16) == -0.02f);
    CHECK(got[0].payload.get<std::uint8_t>(42) == 3);
    CHECK(got[0].payload.get<std::uint8_t>(43) == 200);
    CHECK(got[1].msgid == msg::heartbeat);
    CHECK(got[1].sysid == 42);
    CHECK(st.crc_errors >= 2);  // the damaged ODOMETRY and the bad MAVLink 1 frame
    CHECK(st.v1_frames == 1);
    CHECK(st.unknown == 1);
    CHECK(st.skipped_bytes >= 2);
  }
}

TEST_CASE("the flow's signs follow PX4's convention on forward, rightward and yawing flights", "[mavlink][e2e]") {
  // Camera world: x image right, y image down, z down; the default mount puts the image's up
  // to the vehicle's front, so forward is −y and rightward +x.
  struct Case {
    const char* name;
    Eigen::Vector2d v_world;
    double yaw_rate;
  };
  const Case cases[] = {{"forward", {0.0, -0.6}, 0.0}, {"rightward", {0.6, 0.0}, 0.0}, {"yawing", {0.0, 0.0}, 0.5}};
  for (const Case& c : cases) {
    INFO(c.name);
    const std::string dir = testing::make_temp_dir(std::string("mavlink_") + c.name);
    testing::write_recording(
        dir,
        [&](double t) {
          testing::Pose p;
          p.centre_w = Eigen::Vector3d(c.v_world.x() * t, c.v_world.y() * t, -1.5);
          p.yaw = c.yaw_rate * t;
          return p;
        },
        2.0);
    std::vector<FlowReport> reports;
    const runtime::ReplayOptions opt;
    runtime::replay(dir, opt, [&](const EgoMotionEstimate& e) {
      if (e.valid) reports.push_back(make_report(e, SinkOptions{}.camera_R_body));
    });
    REQUIRE(reports.size() > 50);
    double ix = 0, iy = 0, gz = 0, vx = 0, vy = 0;
    for (const FlowReport& r : reports) {
      ix += r.integrated_x - r.gyro_x;
      iy += r.integrated_y - r.gyro_y;
      gz += r.gyro_z;
      vx += r.velocity_body_mps.x();
      vy += r.velocity_body_mps.y();
    }
    const double n = double(reports.size()), dt = 1.0 / 30, h = 1.5;
    // The rounded, noise-free field reads the speed within ~15 % (a uniform rounding no filter can
    // undo); the signs and the flow's relation to the velocity are what is checked here.
    if (std::string(c.name) == "forward") {
      CHECK(vx / n == Approx(0.6).epsilon(0.15));
      CHECK(std::abs(vy / n) < 0.01);
      CHECK(iy / n == Approx(vx / n * dt / h).epsilon(0.01));  // moving +x gives +integrated_y
      CHECK(std::abs(ix / n) < 0.02 * 0.6 * dt / h);
    } else if (std::string(c.name) == "rightward") {
      CHECK(vy / n == Approx(0.6).epsilon(0.15));
      CHECK(std::abs(vx / n) < 0.01);
      CHECK(ix / n == Approx(-vy / n * dt / h).epsilon(0.01));  // moving +y gives −integrated_x
      CHECK(std::abs(iy / n) < 0.02 * 0.6 * dt / h);
    } else {
      CHECK(gz / n == Approx(0.5 * dt).epsilon(0.02));  // yawing right: +z about body down
      CHECK(std::abs(vx / n) < 0.01);
      CHECK(std::abs(vy / n) < 0.01);
    }
  }
}

TEST_CASE("the sink takes the autopilot's system id and answers its TIMESYNC", "[mavlink][link]") {
  // The autopilot's end: a UDP socket that talks first (udpin replies to whoever sent last).
  const testing::LoopbackSocket autopilot = testing::bind_loopback_udp();
  REQUIRE(autopilot.fd >= 0);
  const int ap = autopilot.fd;
  const int sink_port = testing::free_udp_port();
  auto sink = mavlink_sink(open_link("udpin:127.0.0.1:" + std::to_string(sink_port)), SinkOptions{});
  sockaddr_in s = autopilot.addr;
  s.sin_port = htons(std::uint16_t(sink_port));
  auto say = [&](std::uint32_t id, const Payload& p, std::uint8_t compid) {
    std::vector<std::uint8_t> f(kMaxFrame);
    f.resize(encode_v2(f.data(), 0, 7, compid, id, p));
    ::sendto(ap, f.data(), f.size(), 0, reinterpret_cast<sockaddr*>(&s), sizeof s);
  };
  say(msg::heartbeat, pack_heartbeat(2, 12), 1);  // a quadrotor's PX4
  say(msg::timesync, pack_timesync(0, 555000), 1);
  Payload imu;  // the autopilot's IMU at 41.5 °C: the flow message carries its temperature
  imu.size = payload_length(msg::highres_imu);
  imu.put<float>(56, 41.5f);
  say(msg::highres_imu, imu, 1);
  EgoMotionEstimate e;
  e.t_s = 0.5;
  e.dt_s = 1.0 / 30;
  e.height_m = 1.2;
  e.valid = true;
  e.quality = 200;
  usleep(20000);
  sink->write(e);
  std::vector<Packet> got;
  Parser parser;
  std::uint8_t buf[2048];
  for (int i = 0; i < 50; ++i) {
    const ssize_t n = ::recv(ap, buf, sizeof buf, MSG_DONTWAIT);
    if (n > 0)
      parser.feed(buf, std::size_t(n), [&](const Packet& p) { got.push_back(p); });
    else
      usleep(2000);
  }
  ::close(ap);
  REQUIRE(!got.empty());
  bool timesync = false, asked = false, flow = false;
  for (const Packet& p : got) {
    CHECK(p.sysid == 7);  // the autopilot's system id, heard in its HEARTBEAT
    CHECK(p.compid == 191);
    if (p.msgid == msg::timesync && p.payload.get<std::int64_t>(0) != 0) {
      timesync = true;
      CHECK(p.payload.get<std::int64_t>(8) == 555000);  // the answer: ts1 echoed, tc1 our clock
    }
    if (p.msgid == msg::timesync && p.payload.get<std::int64_t>(0) == 0) asked = true;  // and our own request
    if (p.msgid == msg::optical_flow_rad) {
      flow = true;
      CHECK(p.payload.get<std::int16_t>(40) == 4150);  // cdegC
    }
  }
  CHECK(timesync);
  CHECK(asked);
  CHECK(flow);
  CHECK(sink->errors() == 0);
}

TEST_CASE("OPTICAL_FLOW_RAD's temperature: the gyro's in cdegC, 0 when unknown", "[mavlink]") {
  FlowReport r;
  CHECK(pack_optical_flow_rad(r, 0).get<std::int16_t>(40) == 0);  // NaN: unknown
  r.temperature_c = 36.6f;
  CHECK(pack_optical_flow_rad(r, 0).get<std::int16_t>(40) == 3660);
  r.temperature_c = -12.34f;
  CHECK(pack_optical_flow_rad(r, 0).get<std::int16_t>(40) == -1234);
  // A sink given the gyro's temperature (the L3GD20H's die) sends it.
  const std::string path = testing::make_temp_dir("mavlink_temperature") + "/flow.mav";
  SinkOptions o;
  o.profile = Profile::px4;
  o.temperature_c = [] { return 29.25; };
  {
    auto sink = mavlink_sink(open_link("file:" + path), o);
    EgoMotionEstimate e;
    e.t_s = 1.0;
    e.dt_s = 1.0 / 30;
    e.valid = true;
    sink->write(e);
  }
  std::ifstream f(path, std::ios::binary);
  const std::vector<std::uint8_t> bytes((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  Parser parser;
  int flows = 0;
  parser.feed(bytes.data(), bytes.size(), [&](const Packet& p) {
    if (p.msgid != msg::optical_flow_rad) return;
    ++flows;
    CHECK(p.payload.get<std::int16_t>(40) == 2925);
  });
  CHECK(flows == 1);
}

TEST_CASE("the autopilot's SCALED_IMU and ATTITUDE_QUATERNION in the camera's axes, other systems ignored", "[mavlink][link]") {
  const testing::LoopbackSocket autopilot = testing::bind_loopback_udp();
  REQUIRE(autopilot.fd >= 0);
  const int port = testing::free_udp_port();
  ConnectionOptions co;  // the default mounting: body FRD (x forward, y right) → camera (x right, y down the image)
  Connection conn(open_link("udpin:127.0.0.1:" + std::to_string(port)), co);
  std::vector<GyroSample> gyro;
  std::vector<AttitudeSample> att;
  conn.on_gyro([&](const GyroSample& s) { gyro.push_back(s); });
  conn.on_attitude([&](const AttitudeSample& s) { att.push_back(s); });
  sockaddr_in to = autopilot.addr;
  to.sin_port = htons(std::uint16_t(port));
  auto say = [&](std::uint32_t id, const Payload& p, std::uint8_t sysid = 1) {
    std::vector<std::uint8_t> f(kMaxFrame);
    f.resize(encode_v2(f.data(), 0, sysid, 1, id, p));
    ::sendto(autopilot.fd, f.data(), f.size(), 0, reinterpret_cast<sockaddr*>(&to), sizeof to);
  };
  auto settle = [&] {
    for (int i = 0; i < 20; ++i) {
      usleep(2000);
      conn.poll();
    }
  };
  Payload imu;  // SCALED_IMU: mrad/s; roll rate 100, pitch rate −50, yaw rate 20; 25.00 °C
  imu.size = payload_length(msg::scaled_imu);
  imu.put<std::uint32_t>(0, 1500);
  imu.put<std::int16_t>(10, 100);
  imu.put<std::int16_t>(12, -50);
  imu.put<std::int16_t>(14, 20);
  imu.put<std::int16_t>(22, 2500);
  say(msg::scaled_imu, imu);
  settle();
  CHECK(gyro.empty());  // nothing is taken before the autopilot's HEARTBEAT, and the link says so
  CHECK(conn.health().before_heartbeat == 1);
  CHECK_THAT(describe(conn.health(), conn.now_s()), Catch::StartsWith("no heartbeat; ignored 1 before"));
  say(msg::heartbeat, pack_heartbeat());  // a ground station's (MAV_AUTOPILOT_INVALID): not the autopilot
  say(msg::scaled_imu, imu);
  settle();
  CHECK(gyro.empty());
  CHECK(conn.health().autopilot_sysid == -1);
  say(msg::heartbeat, pack_heartbeat(2, 12));
  say(msg::scaled_imu, imu);
  say(msg::scaled_imu, imu, 9);  // another system on the link (a second vehicle, a ground station)
  // ATTITUDE_QUATERNION: roll 0.1 rad about the vehicle's forward axis.
  Payload q;
  q.size = payload_length(msg::attitude_quaternion);
  q.put<std::uint32_t>(0, 1500);
  q.put<float>(4, float(std::cos(0.05)));
  q.put<float>(8, float(std::sin(0.05)));
  say(msg::attitude_quaternion, q);
  settle();
  REQUIRE(gyro.size() == 1);  // the other system's sample was not the autopilot's
  CHECK(conn.health().autopilot_sysid == 1);
  CHECK(conn.health().other_systems == 1);
  // Camera axes = camera_R_body · body: x_cam = y_body, y_cam = −x_body, z_cam = z_body.
  CHECK(gyro[0].rate_rps.x() == Approx(-0.050));
  CHECK(gyro[0].rate_rps.y() == Approx(-0.100));
  CHECK(gyro[0].rate_rps.z() == Approx(0.020));
  CHECK(conn.health().imu_temperature_c == Approx(25.0));
  REQUIRE(att.size() == 1);
  // A roll about the vehicle's forward axis is a tilt about the camera's −y: the camera's pitch.
  CHECK(std::abs(att[0].roll_rad) < 1e-6);
  CHECK(std::abs(att[0].pitch_rad) == Approx(0.1).margin(1e-6));
  ::close(autopilot.fd);
}

namespace {
// The autopilot's end of a link in memory: what it says is queued for egoflow to read; what
// egoflow sends is kept (the stream node-mavlink decodes), and a TIMESYNC request is answered with
// the autopilot's clock equal to the sensor's.
class FakeAutopilot final : public Link {
 public:
  struct Wire {
    std::vector<std::uint8_t> to_egoflow, from_egoflow;
    std::uint8_t seq = 0;
    Parser parser;
    void say(std::uint32_t id, const Payload& p) {
      std::uint8_t f[kMaxFrame];
      const std::size_t n = encode_v2(f, seq++, 1, 1, id, p);
      to_egoflow.insert(to_egoflow.end(), f, f + n);
    }
  };
  explicit FakeAutopilot(std::shared_ptr<Wire> w) : w_(std::move(w)) {}
  bool send(const std::uint8_t* p, std::size_t n) override {
    w_->from_egoflow.insert(w_->from_egoflow.end(), p, p + n);
    w_->parser.feed(p, n, [&](const Packet& pk) {
      if (pk.msgid == msg::timesync && pk.payload.get<std::int64_t>(0) == 0) {
        const std::int64_t ts1 = pk.payload.get<std::int64_t>(8);
        w_->say(msg::timesync, pack_timesync(ts1, ts1));
      }
    });
    return true;
  }
  std::size_t receive(std::uint8_t* p, std::size_t n, Address&) override {
    const std::size_t k = std::min(n, w_->to_egoflow.size());
    std::copy(w_->to_egoflow.begin(), w_->to_egoflow.begin() + std::ptrdiff_t(k), p);
    w_->to_egoflow.erase(w_->to_egoflow.begin(), w_->to_egoflow.begin() + std::ptrdiff_t(k));
    return k;
  }

 private:
  std::shared_ptr<FakeAutopilot::Wire> w_;
};
}  // namespace

TEST_CASE("VISION_SPEED_ESTIMATE is true NED, turned by the autopilot's yaw, and withheld without one", "[mavlink][ned]") {
  // The autopilot turns at 0.8 rad/s through ±π (ATTITUDE at 50 Hz, with a 1.5-s hole); egoflow flies
  // a constant level velocity in its camera axes. The stream goes to EGOFLOW_NED_OUT for
  // check_ned.cjs (node-mavlink) when set.
  auto wire = std::make_shared<FakeAutopilot::Wire>();
  ConnectionOptions co;
  co.clock_origin_s = monotonic_s();
  auto conn = std::make_shared<Connection>(std::make_unique<FakeAutopilot>(wire), co);
  SinkOptions so;
  so.profile = Profile::ardupilot;
  auto sink = mavlink_sink(conn, so);
  wire->say(msg::heartbeat, [] {
    Payload p = pack_heartbeat();
    p.put<std::uint8_t>(4, 2);  // MAV_TYPE_QUADROTOR
    p.put<std::uint8_t>(5, 3);  // MAV_AUTOPILOT_ARDUPILOTMEGA
    return p;
  }());
  for (int i = 0; i < 3; ++i) conn->poll();  // heartbeat, our TIMESYNC request, its answer
  REQUIRE(conn->health().synced);
  const auto yaw_at = [](double t) { return std::remainder(-2.5 + 0.8 * t, 2 * M_PI); };
  const auto hole = [](int i) { return i > 200 && i < 275; };  // ATTITUDE i is at i/50 s: none in (4.0, 5.5)
  int next_attitude = 25;                                      // nothing before 0.5 s: the first estimates have no yaw
  std::string expected = "t_s,vx_mps,vy_mps,vz_mps,yaw_mid_rad,sent\n";
  std::size_t sent = 0, withheld = 0;
  for (int k = 1; k <= 240; ++k) {
    const double t = k / 30.0, dt = 1 / 30.0;
    for (; next_attitude / 50.0 <= t; ++next_attitude) {
      if (hole(next_attitude)) continue;
      Payload a;
      a.size = payload_length(msg::attitude);
      a.put<std::uint32_t>(0, std::uint32_t(next_attitude * 20));
      a.put<float>(12, float(yaw_at(next_attitude / 50.0)));
      wire->say(msg::attitude, a);
    }
    EgoMotionEstimate e;
    e.t_s = t;
    e.dt_s = dt;
    e.valid = true;
    e.quality = 200;
    e.height_m = 1.0;
    e.velocity_mps = Eigen::Vector2d(0.5, -0.2);  // image right, image down
    e.vz_mps = 0.05;
    e.yaw_rad = 1.234;  // egoflow's own heading: must not matter
    sink->write(e);
    const double mid = t - 0.5 * dt;
    // Sent when ATTITUDE brackets the middle, or the last came at most 0.2 s before it.
    const bool expect = mid >= 0.5 && !(mid > 4.0 + 0.2 && mid < 5.5);
    sent += expect;
    withheld += !expect;
    char row[160];
    std::snprintf(row, sizeof row, "%.6f,%.6f,%.6f,%.6f,%.9f,%d\n", t, 0.5, -0.2, 0.05, yaw_at(mid), int(expect));
    expected += row;
  }
  int vse = 0;
  Parser p;
  p.feed(wire->from_egoflow.data(), wire->from_egoflow.size(),
         [&](const Packet& pk) { vse += pk.msgid == msg::vision_speed_estimate; });
  CHECK(std::size_t(vse) == sent);
  CHECK(conn->health().ned_withheld == withheld);
  CHECK_THAT(describe(conn->health(), conn->now_s()), Catch::Matchers::Contains("VISION_SPEED_ESTIMATE withheld"));
  if (const char* out = std::getenv("EGOFLOW_NED_OUT")) {
    std::ofstream(std::string(out) + "/ned.mav", std::ios::binary)
        .write(reinterpret_cast<const char*>(wire->from_egoflow.data()), std::streamsize(wire->from_egoflow.size()));
    std::ofstream(std::string(out) + "/ned_expected.csv") << expected;
  }
}
