// A fake autopilot on UDP: HEARTBEAT, answers to TIMESYNC, and a recording's gyro, attitude and
// range as HIGHRES_IMU, ATTITUDE and DISTANCE_SENSOR (framed with egoflow's own MAVLink code),
// plus junk; `egoflow live` takes them as its sensors while the recording plays as the camera.
#include <netinet/in.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <unistd.h>

#include <atomic>
#include <catch2/catch.hpp>
#include <chrono>
#include <cmath>
#include <fstream>
#include <iterator>
#include <memory>
#include <optional>
#include <thread>
#include <utility>
#include <vector>

#include "egoflow/clock.hpp"
#include "egoflow/core/geometry/rotation.hpp"
#include "egoflow/live/live.hpp"
#include "egoflow/mavlink/protocol.hpp"
#include "egoflow/mavlink/signing.hpp"
#include "egoflow/mavlink/sink.hpp"
#include "egoflow/runtime/estimate_csv.hpp"
#include "support/recording_writer.hpp"
#include "support/udp.hpp"

using namespace egoflow;
using namespace egoflow::mavlink;

namespace {

const testing::Trajectory kLinkFlight = [](double t) {
  testing::Pose p;
  p.centre_w = Eigen::Vector3d(0.4 * t, 0.1 * std::sin(t), -1.2 - 0.1 * t);
  p.yaw = 0.2 * t;
  p.roll = 0.03 * std::sin(2 * kPi * t);
  p.pitch = 0.02 * std::cos(1.5 * t);
  return p;
};

std::vector<std::vector<double>> rows(const std::string& path, const std::vector<std::string>& header) {
  recorded::CsvReader r(path, header);
  std::vector<std::vector<double>> out;
  for (std::vector<double> v; r.next(v);) out.push_back(v);
  return out;
}

// Plays a recording's sensors as an autopilot would send them, on its own clock (which starts
// with the live run), until stop_after_s.
struct FakeAutopilot {
  FakeAutopilot(std::string d, int port) : dir(std::move(d)), egoflow_port(port) {}
  std::string dir;
  int egoflow_port;
  double stop_after_s = 1e9;
  bool junk = true;
  double clock_offset_s = 0;            // the autopilot's clock = its run time + this
  int gyro_every = 1;                   // send every n-th gyro sample (a slow IMU stream)
  std::optional<SigningKey> key;        // sign everything with it
  bool attacks = false;                 // and, 10 times a second, forgeries (see run())
  std::uint8_t range_orientation = 25;  // MAV_SENSOR_ROTATION_PITCH_270: downward
  // What egoflow sent back: (the autopilot's clock on arrival, OPTICAL_FLOW_RAD time_usec) in s.
  std::vector<std::pair<double, double>> flow_stamps;
  std::atomic<bool> stop{false};
  std::size_t timesync_answers = 0;
  std::thread thread;

  void start(double origin) {
    thread = std::thread([this, origin] { run(origin); });
  }
  void run(double origin) {
    const int fd = ::socket(AF_INET, SOCK_DGRAM, 0);
    sockaddr_in to{};
    to.sin_family = AF_INET;
    to.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    to.sin_port = htons(std::uint16_t(egoflow_port));
    std::uint8_t seq = 0;
    std::unique_ptr<Signer> signer = key ? std::make_unique<Signer>(*key) : nullptr;
    Signer forger(key_from_passphrase("not the key"));
    std::uint64_t ts = signing_clock_now();
    std::vector<std::uint8_t> last_attitude;  // the last genuine ATTITUDE frame, replayed by an attacker
    // A frame as the autopilot (system 1, component 1) sends it: signed under `with` at `when` (or unsigned).
    auto frame = [&](std::uint32_t id, const Payload& p, Signer* with, std::uint64_t when) {
      std::vector<std::uint8_t> f(kMaxFrame);
      f.resize(with ? encode_v2_signed(f.data(), seq++, 1, 1, id, p, *with, 0, when) : encode_v2(f.data(), seq++, 1, 1, id, p));
      return f;
    };
    auto send_frame = [&](int sock, const std::vector<std::uint8_t>& f) {
      ::sendto(sock, f.data(), f.size(), 0, reinterpret_cast<sockaddr*>(&to), sizeof to);
    };
    auto send = [&](std::uint32_t id, const Payload& p) {
      ts = std::max(ts + 1, signing_clock_now());
      const std::vector<std::uint8_t> f = frame(id, p, signer.get(), ts);
      if (id == msg::attitude) last_attitude = f;
      send_frame(fd, f);
    };
    // An attacker elsewhere on the network (another address), with the autopilot's ids.
    const int other_fd = ::socket(AF_INET, SOCK_DGRAM, 0);
    double last_attack = 0;
    const Eigen::Matrix3d C = SinkOptions{}.camera_R_body;  // body → camera
    const auto gyro = rows(dir + "/gyro.csv", recorded::gyro_header());
    const auto att = rows(dir + "/attitude.csv", recorded::attitude_header());
    const auto range = rows(dir + "/range.csv", recorded::range_header());
    std::size_t g = 0, a = 0, r = 0;
    // HEARTBEAT at once and every 10 ms until egoflow answers (its socket may open a little after
    // t = 0, and it takes nothing before one), then once a second.
    double last_beat = -1.0;
    bool heard = false;
    Parser parser;
    bool junk_sent = !junk;
    while (!stop) {
      const double t = monotonic_s() - origin;  // the autopilot's run time (its clock: + clock_offset_s)
      const double t_ap = t + clock_offset_s;
      if (t > stop_after_s) break;
      if (t - last_beat >= (heard ? 1.0 : 0.01)) {
        send(msg::heartbeat, pack_heartbeat(2, 12));  // a quadrotor's PX4
        last_beat = t;
      }
      std::uint8_t buf[2048];
      const ssize_t n = ::recv(fd, buf, sizeof buf, MSG_DONTWAIT);
      if (n > 0)
        parser.feed(buf, std::size_t(n), [&](const Packet& p) {
          heard = true;
          if (p.msgid == msg::timesync && p.payload.get<std::int64_t>(0) == 0) {
            send(msg::timesync, pack_timesync(std::int64_t(t_ap * 1e9), p.payload.get<std::int64_t>(8)));
            ++timesync_answers;
          }
          if (p.msgid == msg::optical_flow_rad) flow_stamps.emplace_back(t_ap, 1e-6 * double(p.payload.get<std::uint64_t>(0)));
        });
      for (; g < gyro.size() && gyro[g][0] <= t; ++g) {
        if (gyro[g][0] < 0 || g % std::size_t(gyro_every) != 0) continue;
        const Eigen::Vector3d w = C.transpose() * Eigen::Vector3d(gyro[g][1], gyro[g][2], gyro[g][3]);
        Payload p;
        p.size = payload_length(msg::highres_imu);
        p.put<std::uint64_t>(0, std::uint64_t(std::llround((gyro[g][0] + clock_offset_s) * 1e6)));
        p.put<float>(20, float(w.x()));
        p.put<float>(24, float(w.y()));
        p.put<float>(28, float(w.z()));
        send(msg::highres_imu, p);
      }
      for (; a < att.size() && att[a][0] <= t; ++a) {
        if (att[a][0] < 0) continue;
        // The camera's roll/pitch (the recording's convention) as the vehicle's NED roll/pitch.
        const Eigen::Matrix3d R = C.transpose() * rotation_from_rpy(att[a][1], att[a][2], 0.0) * C;
        Payload p;
        p.size = payload_length(msg::attitude);
        p.put<std::uint32_t>(0, std::uint32_t(std::llround((att[a][0] + clock_offset_s) * 1e3)));
        p.put<float>(4, float(std::atan2(R(2, 1), R(2, 2))));
        p.put<float>(8, float(std::asin(-R(2, 0))));
        send(msg::attitude, p);
      }
      for (; r < range.size() && range[r][0] <= t; ++r) {
        if (range[r][0] < 0) continue;
        Payload p = pack_distance_sensor(std::uint32_t(std::llround((range[r][0] + clock_offset_s) * 1e3)), range[r][1], 0.3, 5.0,
                                         100, 0);
        p.put<std::uint8_t>(12, range_orientation);
        send(msg::distance_sensor, p);
      }
      if (attacks && signer && t - last_attack >= 0.1) {
        last_attack = t;
        // A tilt of 0.3 rad and a 1-rad/s spin, were they believed, would wreck the velocity.
        Payload tilt;
        tilt.size = payload_length(msg::attitude);
        tilt.put<std::uint32_t>(0, std::uint32_t(std::llround((t + clock_offset_s) * 1e3)));
        tilt.put<float>(4, 0.3f);
        Payload spin;
        spin.size = payload_length(msg::highres_imu);
        spin.put<std::uint64_t>(0, std::uint64_t(std::llround((t + clock_offset_s) * 1e6)));
        spin.put<float>(28, 1.0f);
        send_frame(fd, frame(msg::attitude, tilt, nullptr, 0));                                  // unsigned
        send_frame(fd, frame(msg::highres_imu, spin, &forger, ts + 1));                          // a wrong key
        if (!last_attitude.empty()) send_frame(fd, last_attitude);                               // replayed
        send_frame(fd, frame(msg::attitude, tilt, signer.get(), ts + 120 * kSigningTicksPerS));  // 2 min ahead
        // The autopilot's ids and key, from another address: its HEARTBEAT and a tilt.
        ts = std::max(ts + 1, signing_clock_now());
        send_frame(other_fd, frame(msg::heartbeat, pack_heartbeat(2, 12), signer.get(), ts));
        ts = std::max(ts + 1, signing_clock_now());
        send_frame(other_fd, frame(msg::attitude, tilt, signer.get(), ts));
      }
      if (!junk_sent && t > 0.5) {  // garbage, a damaged frame, MAVLink 1, an unknown message
        const std::uint8_t garbage[] = {0x55, 0xAA, 0x00, 0xFD, 0x02};
        ::sendto(fd, garbage, sizeof garbage, 0, reinterpret_cast<sockaddr*>(&to), sizeof to);
        std::uint8_t f[kMaxFrame];
        std::size_t k = encode_v2(f, 0, 1, 1, msg::heartbeat, pack_heartbeat());
        f[12] ^= 0x10;
        ::sendto(fd, f, k, 0, reinterpret_cast<sockaddr*>(&to), sizeof to);
        const std::uint8_t v1[] = {0xFE, 0x09, 0x07, 0x01, 0x01, 0x00, 0, 0, 0, 0, 0x12, 0x08, 0, 4, 3, 0x0B, 0x61};
        ::sendto(fd, v1, sizeof v1, 0, reinterpret_cast<sockaddr*>(&to), sizeof to);
        Payload u;
        u.size = 3;
        u.put<std::uint8_t>(0, 9);
        k = encode_v2(f, 0, 1, 1, 50000, u);
        ::sendto(fd, f, k, 0, reinterpret_cast<sockaddr*>(&to), sizeof to);
        junk_sent = true;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
    }
    ::close(fd);
    ::close(other_fd);
  }
};

std::vector<std::vector<double>> estimates(const std::string& csv) {
  recorded::NamedCsv t = recorded::read_csv_by_name(csv, {"t_s", "vx_mps", "vy_mps", "yaw_rate_rps", "valid"});
  return t.rows;
}

// The live run's estimates against the same recording replayed from its files (the range at
// DISTANCE_SENSOR's resolution, whole cm), after the first second.
struct Agreement {
  double mean = 0, worst = 0, yaw = 0;
  std::size_t n = 0, valid_live = 0;
};
Agreement agreement_with_files(const std::string& rec, const std::string& live_csv, const std::string& out) {
  {
    const auto rr = rows(rec + "/range.csv", recorded::range_header());
    std::FILE* rf = std::fopen((rec + "/range.csv").c_str(), "wb");
    std::fprintf(rf, "t_s,range_m\n");
    for (const auto& v : rr) std::fprintf(rf, "%.6f,%.2f\n", v[0], v[1]);
    std::fclose(rf);
  }
  const std::string ref = out + "/ref.csv";
  std::FILE* f = std::fopen(ref.c_str(), "wb");
  runtime::write_estimate_header(f);
  const runtime::ReplayOptions opt;
  runtime::replay(rec, opt, [&](const EgoMotionEstimate& e) { runtime::write_estimate_row(f, e); });
  std::fclose(f);
  const auto a = estimates(live_csv), b = estimates(ref);
  Agreement g;
  REQUIRE(a.size() == b.size());
  double sum = 0;
  for (std::size_t k = 0; k < a.size(); ++k) {
    // The fake autopilot sends nothing before its t = 0 while the files hold 0.5 s more: the
    // attitude filter starts later and settles within ~0.8 s (measured); compare after 1 s.
    if (a[k][0] < 1.0) continue;
    g.valid_live += a[k][4] != 0;
    if (a[k][4] == 0 || b[k][4] == 0) continue;
    const double d = std::hypot(a[k][1] - b[k][1], a[k][2] - b[k][2]);
    sum += d;
    g.worst = std::max(g.worst, d);
    g.yaw = std::max(g.yaw, std::abs(a[k][3] - b[k][3]));
    ++g.n;
  }
  g.mean = g.n ? sum / double(g.n) : 0;
  INFO("mean " << g.mean << " worst " << g.worst << " yaw " << g.yaw << " over " << g.n);
  return g;
}

// A MAVLink signing key file as egoflow takes it (mode 600).
std::string write_key_file(const std::string& dir, const std::string& text) {
  const std::string path = dir + "/mavlink.key";
  std::ofstream(path) << text;
  ::chmod(path.c_str(), 0600);
  return path;
}

// `egoflow live` on the recording as a paced camera, the named sensors from the fake autopilot.
live::LiveSummary run_against(FakeAutopilot& ap, const std::string& rec, const std::string& from_link,
                              const std::string& profile = "all", const std::string& csv = "none",
                              const std::string& key_file = "") {
  live::LiveConfig c;
  c.mavlink_signing_key = key_file;
  c.motion = "recording:" + rec;
  c.realtime = true;
  if (from_link.find("gyro") != std::string::npos) c.gyro.source = "mavlink";
  if (from_link.find("attitude") != std::string::npos) c.attitude = "mavlink";
  if (from_link.find("range") != std::string::npos) c.range = "mavlink";
  c.mavlink = "udpin:127.0.0.1:" + std::to_string(ap.egoflow_port);
  c.mavlink_profile = profile;
  c.csv = csv;
  c.status = "off";
  std::atomic<bool> stop{false};
  ap.start(monotonic_s());
  const live::LiveSummary s = live::run(c, stop);
  ap.stop = true;
  ap.thread.join();
  return s;
}

}  // namespace

TEST_CASE("the autopilot as gyro, attitude and range over MAVLink: the same estimates as from the files", "[live][mavlink]") {
  const std::string rec = testing::make_temp_dir("live_mav");
  testing::write_recording(rec, kLinkFlight, 3.0);
  const std::string out = testing::make_temp_dir("live_mav_out");
  FakeAutopilot ap(rec, testing::free_udp_port());
  const std::string live_csv = out + "/est.csv";
  // The camera plays at its own pace, as the autopilot's samples do.
  const live::LiveSummary s = run_against(ap, rec, "gyro attitude range", "all", live_csv);
  INFO("gyro " << s.gyro_status << ", range " << s.range_status << ", link " << s.mavlink_status);
  CHECK(s.pipeline.frames == 91);
  CHECK(s.gyro_samples > 500);  // 200 Hz for 3 s
  CHECK(s.range_readings >= 25);
  CHECK(ap.timesync_answers >= 2);
  // The junk was met, counted and skipped.
  CHECK_THAT(s.mavlink_status, Catch::Contains("1 MAVLink 1 frames") && Catch::Contains("1 unknown messages"));
  CHECK_THAT(s.mavlink_status, !Catch::Contains(" 0 CRC errors"));

  const Agreement g = agreement_with_files(rec, live_csv, out);
  CHECK(g.valid_live >= 58);
  CHECK(g.n >= 58);
  // What remains (measured 1.6 mm/s mean, 4.6 mm/s worst, bounds ~2× those): float rates and
  // angles, the attitude's millisecond stamps, the TIMESYNC offset's sub-millisecond error. Under
  // the sanitizers the pipeline runs ~2-3x slower against the autopilot's real-time clock (one
  // ASan run read 3.3 mm/s): the mean's bound is wider there only.
#ifdef EGOFLOW_TEST_SANITIZED
  CHECK(g.mean < 0.005);
#else
  CHECK(g.mean < 0.003);
#endif
  CHECK(g.worst < 0.010);
  CHECK(g.yaw < 0.002);
}

TEST_CASE("a signed link under attack: forgeries dropped and counted, the estimates those of the files", "[live][mavlink]") {
  // The autopilot signs; ten times a second an attacker sends a 0.3-rad tilt unsigned, a 1-rad/s spin
  // under a wrong key, a replayed ATTITUDE, a tilt two minutes ahead, and from another address the
  // autopilot's HEARTBEAT and a tilt under the right key.
  const std::string rec = testing::make_temp_dir("live_mav_signed");
  testing::write_recording(rec, kLinkFlight, 3.0);
  const std::string out = testing::make_temp_dir("live_mav_signed_out");
  const std::string key_file = write_key_file(out, "hex:" + std::string(64, 'a') + "\n");
  FakeAutopilot ap(rec, testing::free_udp_port());
  ap.key = read_signing_key(key_file);
  ap.attacks = true;
  ap.junk = false;
  const std::string live_csv = out + "/est.csv";
  const live::LiveSummary s = run_against(ap, rec, "gyro attitude range", "all", live_csv, key_file);
  INFO("gyro " << s.gyro_status << ", link " << s.mavlink_status);
  CHECK(s.gyro_samples > 500);
  CHECK(ap.timesync_answers >= 2);  // egoflow's signed TIMESYNC requests, answered signed
  // About 30 of each (3 s at 10 Hz): dropped and counted by reason.
  const auto count = [&](const std::string& what) {
    const auto at = s.mavlink_status.find(what);
    if (at == std::string::npos) return 0L;
    const auto start = s.mavlink_status.find_last_of(' ', at - 2);
    return std::strtol(s.mavlink_status.c_str() + start + 1, nullptr, 10);
  };
  CHECK(count(" unsigned") >= 20);
  CHECK(count(" bad signatures") >= 20);
  CHECK(count(" replayed") >= 20);
  CHECK(count(" too far ahead") >= 20);
  CHECK(count(" from another address") >= 20);
  CHECK_THAT(s.mavlink_status, Catch::Contains("HEARTBEATs as the autopilot (system 1) from 127.0.0.1:"));
  const Agreement g = agreement_with_files(rec, live_csv, out);
  CHECK(g.n >= 58);
  CHECK(g.mean < 0.003);  // the bounds of the case without attacks
  CHECK(g.worst < 0.010);
  CHECK(g.yaw < 0.002);
}

TEST_CASE("a key on egoflow's side only: nothing is taken, and the streams say why", "[live][mavlink]") {
  const std::string rec = testing::make_temp_dir("live_mav_unsigned");
  testing::write_recording(rec, kLinkFlight, 1.5);
  const std::string out = testing::make_temp_dir("live_mav_unsigned_out");
  const std::string key_file = write_key_file(out, "a passphrase the autopilot does not have\n");
  FakeAutopilot ap(rec, testing::free_udp_port());  // unsigned
  ap.junk = false;
  const live::LiveSummary s = run_against(ap, rec, "gyro range", "all", "none", key_file);
  INFO("gyro " << s.gyro_status << ", link " << s.mavlink_status);
  CHECK_THAT(s.gyro_status, Catch::StartsWith("no heartbeat (dropped ") && Catch::Contains("the same signing key on both ends?"));
  CHECK(s.gyro_samples == 0);
  CHECK(s.pipeline.valid == 0);
  CHECK_THAT(s.mavlink_status, Catch::StartsWith("no heartbeat") && Catch::Contains(" unsigned, 0 bad signatures"));
  CHECK(ap.timesync_answers == 0);
}

TEST_CASE("an autopilot that goes silent: the run goes on and says so", "[live][mavlink]") {
  const std::string rec = testing::make_temp_dir("live_mav_silent");
  testing::write_recording(rec, kLinkFlight, 2.0);
  FakeAutopilot ap(rec, testing::free_udp_port());
  ap.stop_after_s = 1.0;
  ap.junk = false;
  live::LiveConfig c;
  c.motion = "recording:" + rec;
  c.realtime = true;
  c.gyro.source = c.range = "mavlink";
  c.mavlink = "udpin:127.0.0.1:" + std::to_string(ap.egoflow_port);
  c.csv = testing::make_temp_dir("live_mav_silent_out") + "/est.csv";
  c.status = "off";
  std::atomic<bool> stop{false};
  ap.start(monotonic_s());
  const live::LiveSummary s = live::run(c, stop);
  ap.thread.join();
  CHECK(s.pipeline.frames == 61);  // every frame still processed
  CHECK_THAT(s.gyro_status, Catch::Contains("stale"));
  CHECK_THAT(s.range_status, Catch::Contains("stale"));
  const auto est = estimates(c.csv);
  std::size_t late_valid = 0;
  for (const auto& e : est) late_valid += e[0] > 1.6 && e[4] != 0;
  CHECK(late_valid == 0);  // no gyro, no range: no estimate claims to be valid
}

TEST_CASE("the output's time_usec is on the autopilot's clock once TIMESYNC is answered", "[live][mavlink]") {
  const std::string rec = testing::make_temp_dir("live_mav_clock");
  testing::write_recording(rec, kLinkFlight, 2.0);
  FakeAutopilot ap(rec, testing::free_udp_port());
  ap.junk = false;
  ap.clock_offset_s = 1000.0;  // its clock is 1000 s ahead of egoflow's: a sensor-clock stamp cannot pass
  const live::LiveSummary s = run_against(ap, rec, "gyro attitude range", "px4");
  INFO("link " << s.mavlink_status);
  REQUIRE(ap.flow_stamps.size() >= 50);
  // Once synced (the first answer comes within ~0.1 s), each stamp is the frame's capture on the
  // autopilot's clock: before the message arrived by the run's latency (measured ~20-40 ms: the gyro
  // lead, the fit), never after it, never by more than 80 ms.
  std::size_t checked = 0;
  double worst = 0;
  for (const auto& [arrived_s, stamp_s] : ap.flow_stamps) {
    if (arrived_s < ap.clock_offset_s + 0.5) continue;
    ++checked;
    const double age = arrived_s - stamp_s;
    worst = std::max(worst, std::abs(age));
    CHECK(age > 0.0);
    CHECK(age < 0.080);
  }
  INFO("worst age " << worst);
  CHECK(checked >= 40);
}

TEST_CASE("a slow IMU stream and a range finder that does not face down are named", "[live][mavlink]") {
  const std::string rec = testing::make_temp_dir("live_mav_slow");
  testing::write_recording(rec, kLinkFlight, 1.5);
  FakeAutopilot ap(rec, testing::free_udp_port());
  ap.junk = false;
  ap.gyro_every = 5;         // 40 Hz: under twice the 30-fps frame rate
  ap.range_orientation = 0;  // MAV_SENSOR_ROTATION_NONE: forward
  const live::LiveSummary s = run_against(ap, rec, "gyro range");
  INFO("gyro " << s.gyro_status << ", range " << s.range_status << ", link " << s.mavlink_status);
  CHECK_THAT(s.gyro_status, Catch::StartsWith("rate too low ("));  // ~40 Hz
  CHECK(s.gyro_samples > 40);
  CHECK(s.range_readings == 0);
  CHECK_THAT(s.range_status, Catch::StartsWith("wrong orientation"));
  CHECK_THAT(s.mavlink_status, Catch::Contains("non-downward ranges") && !Catch::Contains(" 0 non-downward"));
  CHECK(s.pipeline.valid == 0);  // no height: nothing claims to be valid
}
