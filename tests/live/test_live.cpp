// egoflow live end to end with file-backed stand-ins for the devices, raspivid FIFOs, a serial
// sonar on a pseudo-terminal, UDP output, Ctrl-C, and faults; the recording it writes replays to
// the same result.
#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <stdlib.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <catch2/catch.hpp>
#include <chrono>
#include <cmath>
#include <cstring>
#include <fstream>
#include <iterator>
#include <thread>
#include <utility>

#include "egoflow/clock.hpp"
#include "egoflow/live/live.hpp"
#include "egoflow/runtime/estimate_csv.hpp"
#include "egoflow/runtime/options.hpp"
#include "scoring.hpp"
#include "support/recording_writer.hpp"
#include "support/udp.hpp"

using namespace egoflow;

namespace {

// A pseudo-terminal pair: the master end plays the sonar, the slave is the "serial port".
std::pair<int, std::string> open_pty() {
  const int master = posix_openpt(O_RDWR | O_NOCTTY);
  REQUIRE(master >= 0);
  REQUIRE(grantpt(master) == 0);
  REQUIRE(unlockpt(master) == 0);
  return {master, ptsname(master)};
}

const testing::Trajectory kFlight = [](double t) {
  testing::Pose p;
  p.centre_w = Eigen::Vector3d(0.4 * t, 0.1 * std::sin(t), -1.0 - 0.1 * t);
  p.yaw = 0.2 * t;
  p.roll = 0.03 * std::sin(2 * M_PI * t);
  return p;
};

std::string slurp(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(f), {});
}

std::string recording(const std::string& name, double seconds) {
  const std::string dir = testing::make_temp_dir(name);
  testing::write_recording(dir, kFlight, seconds);
  return dir;
}

live::LiveConfig stand_ins(const std::string& rec, const std::string& out_csv) {
  live::LiveConfig c;
  live::use_recording_stand_ins(c, rec);
  c.csv = out_csv;
  c.status = "off";
  return c;
}

std::string replay_csv(const std::string& dir) {
  const std::string out = dir + "/replay_est.csv";
  std::FILE* f = std::fopen(out.c_str(), "wb");
  runtime::write_estimate_header(f);
  runtime::replay(dir, {}, [&](const EgoMotionEstimate& e) { runtime::write_estimate_row(f, e); });
  std::fclose(f);
  return slurp(out);
}

std::size_t lines(const std::string& s) { return std::size_t(std::count(s.begin(), s.end(), '\n')); }

}  // namespace

TEST_CASE("live with file stand-ins equals replay, and its recording replays to the same", "[live][e2e]") {
  const std::string rec = recording("live_src", 3.0);
  const std::string out = testing::make_temp_dir("live_out");
  live::LiveConfig c = stand_ins(rec, out + "/est.csv");
  c.record_dir = out + "/rec";
  std::atomic<bool> stop{false};
  std::size_t seen = 0;
  const live::LiveSummary s = live::run(c, stop, [&](const EgoMotionEstimate&) { ++seen; });
  CHECK(s.pipeline.frames == 91);
  CHECK(s.pipeline.pairs == 90);
  CHECK(s.pipeline.valid == 90);
  CHECK(seen == 90);
  CHECK(s.gyro_samples == 801);  // 200 Hz from 0.5 s before to 0.5 s after
  CHECK(s.range_readings == 41);
  const std::string live_rows = slurp(out + "/est.csv");
  CHECK(lines(live_rows) == 91);
  CHECK(live_rows == replay_csv(rec));
  // The recording: complete files, the same estimates.
  CHECK(recorded::read_frames_pts(out + "/rec/frames.pts").size() == 91);
  CHECK(slurp(out + "/rec/vectors.bin") == slurp(rec + "/vectors.bin"));
  CHECK(replay_csv(out + "/rec") == live_rows);
}

TEST_CASE("live's gyro calibration goes into its recording, and the recording's replay uses it", "[live][calibration]") {
  const std::string rec = recording("live_cal_src", 3.0);
  const std::string out = testing::make_temp_dir("live_cal");
  live::LiveConfig c = stand_ins(rec, out + "/est.csv");
  c.record_dir = out + "/rec";
  // A calibration that is wrong for this gyro (it has no bias): the estimates show whether it is used.
  c.pipeline.estimator.gyro_calibration = GyroCalibration{Eigen::Vector3d(0.002, -0.003, 0.004), 0.0005};
  std::atomic<bool> stop{false};
  live::run(c, stop);
  const recorded::RecordedGyroCalibration cal = recorded::read_gyro_calibration(out + "/rec/gyro_calibration.csv");
  CHECK(cal.bias_rps.isApprox(Eigen::Vector3d(0.002, -0.003, 0.004)));
  CHECK(cal.bias_sigma_rps == Approx(0.0005));
  const std::string live_rows = slurp(out + "/est.csv");
  CHECK(replay_csv(out + "/rec") == live_rows);  // the replay is the live run
  std::remove((out + "/rec/gyro_calibration.csv").c_str());
  CHECK(replay_csv(out + "/rec") != live_rows);  // without the file it is not
}

TEST_CASE("live from raspivid -x / -pts FIFOs", "[live][pi]") {
  const std::string rec = recording("live_fifo", 2.0);
  const std::string dir = testing::make_temp_dir("fifo");
  const std::string vec = dir + "/vectors", pts = dir + "/pts";
  REQUIRE(mkfifo(vec.c_str(), 0600) == 0);
  REQUIRE(mkfifo(pts.c_str(), 0600) == 0);
  // raspivid's part: the stream bytes, written in pieces as an encoder would.
  std::thread writer([&]() {
    const std::string v = slurp(rec + "/vectors.bin"), p = slurp(rec + "/frames.pts");
    const int pf = ::open(pts.c_str(), O_WRONLY), vf = ::open(vec.c_str(), O_WRONLY);
    std::size_t vo = 0, po = 0;
    while (vo < v.size() || po < p.size()) {
      if (po < p.size()) po += std::size_t(::write(pf, p.data() + po, std::min<std::size_t>(100, p.size() - po)));
      if (vo < v.size()) vo += std::size_t(::write(vf, v.data() + vo, std::min<std::size_t>(1500, v.size() - vo)));
    }
    ::close(pf);
    ::close(vf);
  });
  live::LiveConfig c = stand_ins(rec, dir + "/est.csv");
  c.motion = "raspivid:" + vec + ":" + pts;
  c.camera_path = rec + "/camera.yaml";
  c.pts_on_arrival = false;  // these pts are the recording's clock, like its sensor files
  std::atomic<bool> stop{false};
  const live::LiveSummary s = live::run(c, stop);
  writer.join();
  CHECK(s.pipeline.pairs == 60);
  CHECK(s.pipeline.warnings.empty());
  CHECK(slurp(dir + "/est.csv") == replay_csv(rec));
}

TEST_CASE("Ctrl-C during a paced run closes a complete recording", "[live]") {
  const std::string rec = recording("live_stop", 5.0);
  const std::string out = testing::make_temp_dir("live_stop_out");
  live::LiveConfig c = stand_ins(rec, out + "/est.csv");
  c.realtime = true;
  c.record_dir = out + "/rec";
  std::atomic<bool> stop{false};
  std::thread ctrl_c([&]() {
    std::this_thread::sleep_for(std::chrono::milliseconds(800));
    stop = true;
  });
  const auto t0 = std::chrono::steady_clock::now();
  const live::LiveSummary s = live::run(c, stop);
  ctrl_c.join();
  const double took = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  CHECK(took < 2.0);  // 5 s of flight, stopped after 0.8 s
  CHECK(s.pipeline.frames > 10);
  CHECK(s.pipeline.frames < 60);
  // Every file is whole and agrees with the others: the partial recording replays.
  const auto times = recorded::read_frames_pts(out + "/rec/frames.pts");
  CHECK(times.size() == s.pipeline.frames);
  const std::string live_rows = slurp(out + "/est.csv");
  CHECK(lines(live_rows) == s.pipeline.pairs + 1);
  CHECK(replay_csv(out + "/rec") == live_rows);
}

TEST_CASE("Latency frame to output and CPU share of a paced run, none claimed for an unpaced one", "[live]") {
  const std::string rec = recording("live_latency", 1.0);
  live::LiveConfig c = stand_ins(rec, "none");
  std::atomic<bool> stop{false};
  SECTION("unpaced: the frames have no capture instant") {
    const live::LiveSummary s = live::run(c, stop);
    CHECK(s.pipeline.pairs == 30);
    CHECK(s.latency.count == 0);
  }
  SECTION("paced, with a sink that takes 15 ms: every frame measured, the sink's time inside") {
    c.realtime = true;
    const live::LiveSummary s =
        live::run(c, stop, [](const EgoMotionEstimate&) { std::this_thread::sleep_for(std::chrono::milliseconds(15)); });
    CHECK(s.latency.count == s.pipeline.pairs);
    CHECK(s.pipeline.pairs == 30);
    // A frame waits for the gyro to pass its time + 20 ms (run_pipeline's gyro lead: the samples must
    // cover the interval), then its estimate takes the 15-ms sink: 35 ms at least, and at most one
    // gyro period (5 ms at 200 Hz) and the scheduler's slack more (measured 39 ms).
    CHECK(s.latency.median_s >= 0.035);
    CHECK(s.latency.median_s < 0.047);
    CHECK(s.latency.p99_s >= s.latency.median_s);
    CHECK(s.latency.max_s >= s.latency.p99_s - runtime::LatencyHistogram::kBin_s);
    // One second of frames takes one second; the CPU is mostly asleep (the sink sleeps, too).
    CHECK(s.wall_s == Approx(1.0).margin(0.15));
    CHECK(s.cpu_s > 0);
    CHECK(s.cpu_s < 0.5 * s.wall_s);
  }
}

TEST_CASE("LatencyHistogram: quantiles to 0.1 ms in fixed memory", "[live]") {
  runtime::LatencyHistogram h;
  CHECK(h.stats().count == 0);
  for (int i = 1; i <= 1000; ++i) h.add(1e-3 * i);  // 1 .. 1000 ms
  h.add(-1.0);                                      // a clock step: counted at 0
  h.add(5.0);                                       // beyond 2 s
  const runtime::LatencyStats st = h.stats();
  CHECK(st.count == 1002);
  CHECK(st.median_s == Approx(0.500).margin(2e-4));
  CHECK(st.p99_s == Approx(0.991).margin(2e-4));
  CHECK(st.max_s == 5.0);
  CHECK(st.over_range == 1);
}

TEST_CASE("UDP output: one datagram per frame pair, the CSV row", "[live]") {
  const std::string rec = recording("live_udp", 1.0);
  const testing::LoopbackSocket rx = testing::bind_loopback_udp();
  REQUIRE(rx.fd >= 0);
  const int sock = rx.fd;
  const sockaddr_in a = rx.addr;
  int big = 1 << 20;
  setsockopt(sock, SOL_SOCKET, SO_RCVBUF, &big, sizeof big);
  live::LiveConfig c = stand_ins(rec, "none");
  c.udp = "127.0.0.1:" + std::to_string(ntohs(a.sin_port));
  std::atomic<bool> stop{false};
  const live::LiveSummary s = live::run(c, stop);
  CHECK(s.udp_errors == 0);
  std::vector<std::string> got;
  char buf[1024];
  while (true) {
    const ssize_t n = ::recv(sock, buf, sizeof buf, MSG_DONTWAIT);
    if (n <= 0) break;
    got.emplace_back(buf, std::size_t(n));
  }
  ::close(sock);
  REQUIRE(got.size() == s.pipeline.pairs);
  const std::string rows = replay_csv(rec);
  const auto second_line = rows.find('\n') + 1;
  CHECK(got.front() == rows.substr(second_line, rows.find('\n', second_line) - second_line + 1));
}

TEST_CASE("a sensor that breaks mid-run: the program keeps running and reports it", "[live]") {
  const std::string rec = recording("live_fault", 3.0);
  // range.csv turns to garbage at its line 20 (t ≈ 1.4 s): the range finder "returns garbage".
  std::string r = slurp(rec + "/range.csv");
  std::size_t pos = 0;
  for (int i = 0; i < 19; ++i) pos = r.find('\n', pos) + 1;
  r = r.substr(0, pos) + "1.4,#garbage\n" + r.substr(pos);
  std::ofstream(rec + "/range.csv", std::ios::binary) << r;
  const std::string out = testing::make_temp_dir("live_fault_out");
  live::LiveConfig c = stand_ins(rec, out + "/est.csv");
  std::atomic<bool> stop{false};
  const live::LiveSummary s = live::run(c, stop);
  CHECK(s.pipeline.frames == 91);  // every frame still processed and reported
  CHECK_THAT(s.range_status, Catch::Contains("range.csv:20"));
  // Estimates continue while the last good range is young enough, then say the range is stale.
  const std::string rows = slurp(out + "/est.csv");
  CHECK(lines(rows) == 91);
  CHECK(rows.find("range_stale") != std::string::npos);
}

TEST_CASE("live with the sonar on a serial port (pty), which goes away mid-run", "[live][serial]") {
  const std::string rec = recording("live_pty", 2.0);
  const auto pty = open_pty();
  const int master = pty.first;
  const std::string slave = pty.second;
  live::LiveConfig c = stand_ins(rec, testing::make_temp_dir("live_pty_out") + "/est.csv");
  c.range = "serial:" + slave;
  c.realtime = true;  // the recording plays at its own pace, on the clock the serial readings use
  std::atomic<bool> stop{false};
  std::thread sonar([&]() {
    // 10 Hz readings of 1.000–1.200 m for a second, then the adapter is unplugged.
    for (int i = 0; i < 10; ++i) {
      const std::string line = "R" + std::to_string(1000 + 20 * i) + "\r";
      (void)!::write(master, line.data(), line.size());
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
    ::close(master);
  });
  const live::LiveSummary s = live::run(c, stop);
  sonar.join();
  CHECK(s.pipeline.frames == 61);
  CHECK(s.range_readings >= 8);
  CHECK(s.range_status == "timeout (reconnecting)");  // the port went away; the run went on, and says it retries
  CHECK(s.pipeline.valid > 20);
}

TEST_CASE("output.sinks: more outputs by URI through the one sink registry, each the replay's CSV", "[live][config]") {
  const std::string rec = recording("live_sinks", 1.0);
  const std::string cfg = rec + "/sinks.yaml";
  std::ofstream(cfg) << "output:\n  csv: none\n  status: off\n  sinks: [csv:" << rec << "/a.csv, csv:" << rec << "/b.csv]\n";
  live::LiveConfig c = live::read_config(cfg);
  REQUIRE(c.sinks == std::vector<std::string>{"csv:" + rec + "/a.csv", "csv:" + rec + "/b.csv"});
  live::use_recording_stand_ins(c, rec);
  std::atomic<bool> stop{false};
  live::run(c, stop);
  const std::string want = replay_csv(rec);
  CHECK(slurp(rec + "/a.csv") == want);
  CHECK(slurp(rec + "/b.csv") == want);
  // One value is a list of one; an unknown scheme names the URI and the forms the build has.
  std::ofstream(cfg) << "output:\n  sinks: udp:127.0.0.1:9\n";
  CHECK(live::read_config(cfg).sinks == std::vector<std::string>{"udp:127.0.0.1:9"});
  c.sinks = {"tcp:x:1"};
  CHECK_THROWS_WITH(live::run(c, stop), Catch::Contains("output 'tcp:x:1': expected csv:PATH, stdout, udp:HOST:PORT"));
}

TEST_CASE("egoflow.yaml's estimator section takes every option of the table by its name", "[live][config]") {
  // Each option set to a value other than its default, written as the table writes values: read
  // back, every one has that value (and one an option of replay only is an unknown key).
  const runtime::ReplayOptions defaults;
  runtime::ReplayOptions want;
  std::string yaml = "estimator:\n";
  std::size_t n = 0;
  for (const auto& o : runtime::estimator_options()) {
    if (o.replay_only) continue;
    runtime::OptionValue v = o.get(defaults);
    if (o.kind == runtime::OptionKind::boolean) v.boolean = !v.boolean;
    if (o.kind == runtime::OptionKind::choice) v.text = o.choices.back() == v.text ? o.choices.front() : o.choices.back();
    if (o.kind == runtime::OptionKind::number) v.numbers[0] = o.name == "range_max_m" ? 4.5 : 0.125;
    if (o.name == "gyro_bias_dps") v.numbers = {0.5, -0.25, 0.125};
    if (o.name == "camera_R_gyro") v.numbers = {0, 1, 0, -1, 0, 0, 0, 0, 1};
    REQUIRE(runtime::check_option(o, v).empty());
    o.apply(want, v);
    yaml += "  " + o.name + ": " + runtime::to_string(o, v) + "\n";
    ++n;
  }
  CHECK(n >= 19);
  const std::string dir = testing::make_temp_dir("cfg_table");
  std::ofstream(dir + "/c.yaml") << yaml;
  const live::LiveConfig c = live::read_config(dir + "/c.yaml");
  for (const auto& o : runtime::estimator_options()) {
    if (o.replay_only) continue;
    INFO(o.name);
    CHECK(runtime::to_string(o, o.get(c.pipeline)) == runtime::to_string(o, o.get(want)));
  }
  std::ofstream(dir + "/c.yaml") << "estimator:\n  use_gyro: false\n";
  CHECK_THROWS_WITH(live::read_config(dir + "/c.yaml"), Catch::Contains("c.yaml:2: unknown key 'use_gyro' in section estimator"));
}

TEST_CASE("egoflow.yaml: the example configuration and clear errors", "[live][config]") {
  const live::LiveConfig ex = live::read_config(std::string(EGOFLOW_SOURCE_DIR) + "/config/egoflow.yaml");
  CHECK(ex.gyro.source == "i2c:/dev/i2c-1:0x6b");
  CHECK(ex.range == "serial:/dev/ttyAMA0");
  CHECK(ex.motion.rfind("raspivid:", 0) == 0);
  CHECK(ex.gyro.rate_hz == 200);
  CHECK(ex.pipeline.estimator.range.min_range_m == 0.30);
  CHECK(ex.pipeline.estimator.range.max_range_m == 5.00);
  CHECK(ex.camera_R_body.isApprox((Eigen::Matrix3d() << 0, 1, 0, -1, 0, 0, 0, 0, 1).finished()));
  const std::string dir = testing::make_temp_dir("cfg");
  auto check = [&](const std::string& text, const std::string& expect) {
    const std::string path = dir + "/c.yaml";
    std::ofstream(path) << text;
    CHECK_THROWS_WITH(live::read_config(path), Catch::Contains(expect));
  };
  check("gyro:\n  sourse: none\n", "c.yaml:2: unknown key 'sourse' in section gyro (keys: source");
  check("cams:\n  x: 1\n", "c.yaml:1: unknown section 'cams'");
  check("gyro:\n  rate_hz: fast\n", "c.yaml:2: gyro.rate_hz: expected a number");
  check("  source: none\n", "c.yaml:1: 'source' outside a section");
  check("gyro:\n  camera_R_gyro: [1, 0, 0, 0, 1, 0, 0, 0]\n", "expected 9 numbers");
  check("gyro:\n  camera_R_gyro: [2, 0, 0, 0, 1, 0, 0, 0, 1]\n", "rotation matrix");
  check("camera:\n  camera_R_body: [0, 1, 0, 1, 0, 0, 0, 0, 1]\n", "c.yaml:2: camera_R_body: expected a rotation matrix");
  // Who may talk on the MAVLink link (issue 29).
  CHECK(ex.mavlink_signing_key.empty());
  CHECK(ex.mavlink_signing_timestamp_file == "/var/lib/egoflow/mavlink.timestamp");
  CHECK(ex.autopilot_system_id == -1);
  CHECK(ex.autopilot_component_id == 1);
  check("output:\n  mavlink_signing_link_id: 256\n", "c.yaml:2: mavlink_signing_link_id: expected a whole number from 0 to 255");
  check("mavlink:\n  autopilot_system_id: 0\n", "c.yaml:2: autopilot_system_id: expected a whole number from 1 to 255");
  check("mavlink:\n  autopilot_component_id: 1.5\n", "autopilot_component_id: expected a whole number");
  {
    const std::string path = dir + "/sign.yaml";
    std::ofstream(path) << "output:\n  mavlink_signing_key: /etc/egoflow/k\n  mavlink_signing_link_id: 4\nmavlink:\n  "
                           "autopilot_system_id: 7\n  autopilot_component_id: 2\n";
    const live::LiveConfig c = live::read_config(path);
    CHECK(c.mavlink_signing_key == "/etc/egoflow/k");
    CHECK(c.mavlink_signing_link_id == 4);
    CHECK(c.autopilot_system_id == 7);
    CHECK(c.autopilot_component_id == 2);
  }
  {
    const std::string path = dir + "/mount.yaml";
    std::ofstream(path) << "camera:\n  camera_R_body: [1, 0, 0, 0, 1, 0, 0, 0, 1]\n";
    CHECK(live::read_config(path).camera_R_body.isIdentity());  // mounted with the image's up to the right
  }
  {  // a gyro calibration (issue 27): the bias filters' prior, in rad/s
    const std::string path = dir + "/cal.yaml";
    std::ofstream(path) << "gyro:\n  bias_dps: [0.1, -0.2, 0.3]\n  bias_sigma_dps: 0.02\n";
    const GyroCalibration cal = live::read_config(path).pipeline.estimator.gyro_calibration;
    CHECK(cal.known());
    CHECK(cal.bias_rps.isApprox(Eigen::Vector3d(0.1, -0.2, 0.3) * M_PI / 180));
    CHECK(cal.bias_sigma_rps == Approx(0.02 * M_PI / 180));
    CHECK_FALSE(
        live::read_config(std::string(EGOFLOW_SOURCE_DIR) + "/config/egoflow.yaml").pipeline.estimator.gyro_calibration.known());
  }
  check("gyro:\n  bias_dps: [0.1, -0.2, 0.3]\n",
        "c.yaml:2: a gyro calibration needs both gyro_bias_dps (3 numbers) and gyro_bias_sigma_dps");
  check("gyro:\n  bias_dps: [0.1, 0.3]\n  bias_sigma_dps: 0.02\n", "expected 3 numbers");
  check("gyro:\n  bias_dps: [0, 0, 0]\n  bias_sigma_dps: 0\n", "c.yaml:3: bias_sigma_dps: expected a positive number");
  check("output:\n  status: maybe\n", "c.yaml:2: status: expected auto, on or off");
  check("range:\n  min_m: 0.5\n  max_m: 0.4\n", "c.yaml:3: range limits: expected 0 <= range_min_m < range_max_m");
  check("motion source\n", "c.yaml:1: expected 'key: value'");
  check("gyro:\n  camera_R_gyro: [1, 0, 0\n", "c.yaml:3:1: expected YAML: 'section:' lines");  // unterminated list
  check("gyro: none\n", "c.yaml:1: 'gyro' must be a section");
  check("estimator:\n  vector_sigma_px: 0\n", "c.yaml:2: vector_sigma_px: expected a positive number, found 0");
  check("estimator:\n  stationary: maybe\n", "c.yaml:2: estimator.stationary: expected true or false");
  // The option table's names work in the estimator section too; an option set twice is refused.
  check("estimator:\n  range_min_m: 0.5\n  range_max_m: 0.4\n", "c.yaml:3: range limits: expected 0 <= range_min_m");
  check("range:\n  min_m: 0.5\nestimator:\n  range_min_m: 0.4\n",
        "c.yaml:2: range.min_m: the same option as estimator.range_min_m");
  check("estimator:\n  model: affine\n", "c.yaml:2: model: expected se2 or similarity, found 'affine'");
  check("estimator:\n  camera_R_gyro: [2, 0, 0, 0, 1, 0, 0, 0, 1]\n", "c.yaml:2: camera_R_gyro: expected a rotation matrix");
  {
    // The fit's options, as replay's flags set them; absent keys leave the defaults untouched.
    const std::string path = dir + "/fit.yaml";
    std::ofstream(path)
        << "estimator:\n  dequantise: false\n  ground_tilt: off\n  slope_sigma_deg: 0.5\n  vector_sigma_px: 0.4\n"
           "  learn_vector_sigma: no\n  plain_fit_guard: false\n  stationary: false\n  yaw_sigma_floor_rad: 0.001\n";
    const EgoMotionOptions o = live::read_config(path).pipeline.estimator;
    CHECK_FALSE(o.dequantise.enabled);
    CHECK_FALSE(o.ground_tilt.enabled);
    CHECK(o.ground_tilt.slope_sigma_rad == Approx(0.5 * kPi / 180));
    CHECK(o.dequantise.noise_sigma_px == 0.4);
    CHECK_FALSE(o.encoder_noise.estimate);
    CHECK_FALSE(o.plain_fit_guard.enabled);
    CHECK_FALSE(o.stationary.enabled);
    CHECK(o.yaw.vision_sigma_floor_rad == 0.001);
    const std::string bare = dir + "/bare.yaml";
    std::ofstream(bare) << "estimator:\n  model: se2\n";
    const EgoMotionOptions d = live::read_config(bare).pipeline.estimator, def{};
    CHECK(d.ground_tilt.slope_sigma_rad == def.ground_tilt.slope_sigma_rad);
    CHECK(d.dequantise.noise_sigma_px == def.dequantise.noise_sigma_px);
    CHECK(d.stationary.enabled);
  }
  {
    // YAML's block lists are lists too (yaml-cpp reads the file).
    const std::string path = dir + "/block.yaml";
    std::ofstream(path) << "# a comment\ncamera:\n  camera_R_body:\n    - 0\n    - 1\n    - 0\n    - -1\n    - 0\n    - 0\n"
                           "    - 0\n    - 0\n    - 1\noutput:\n  csv: \"out.csv\"  # quoted\n";
    const live::LiveConfig b = live::read_config(path);
    CHECK(b.camera_R_body.isApprox((Eigen::Matrix3d() << 0, 1, 0, -1, 0, 0, 0, 0, 1).finished()));
    CHECK(b.csv == "out.csv");
  }
  CHECK_THROWS_WITH(live::read_config(dir + "/missing.yaml"), Catch::Contains("missing.yaml"));
  // A source that cannot be opened names itself.
  live::LiveConfig c;
  c.motion = "recording:" + dir + "/nothing";
  std::atomic<bool> stop{false};
  CHECK_THROWS_WITH(live::run(c, stop), Catch::Contains("nothing/camera.yaml"));
  c.motion = "webcam:0";
  c.camera_path = recording("live_cfg", 0.5) + "/camera.yaml";
  CHECK_THROWS_WITH(live::run(c, stop), Catch::Contains("raspivid:VECTORS"));
}

TEST_CASE("egoflow sensors prints readings as CSV (serial sonar on a pty)", "[live][serial]") {
  const auto pty = open_pty();
  const int master = pty.first;
  const std::string slave = pty.second;
  std::thread sonar([&]() {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    const std::string s = "R1234\rR5000\rRxx\rR0300\r";
    (void)!::write(master, s.data(), s.size());
  });
  const std::string dir = testing::make_temp_dir("sensors");
  std::FILE* out = std::fopen((dir + "/out.csv").c_str(), "wb");
  std::atomic<bool> stop{false};
  const std::size_t n = live::print_sensor("range", "serial:" + slave, 4, out, stop);
  std::fclose(out);
  sonar.join();
  ::close(master);
  CHECK(n == 4);
  const std::string text = slurp(dir + "/out.csv");
  CHECK_THAT(text, Catch::StartsWith("t_s,range_m,status\n"));
  CHECK_THAT(text, Catch::Contains(",1.234,good\n") && Catch::Contains(",5.000,no_echo\n") &&
                       Catch::Contains(",0.000,garbled\n") && Catch::Contains(",0.300,below_minimum\n"));
}

TEST_CASE("egoflow sensors gives up on a sonar that sends nothing (not wired)", "[live][serial]") {
  // The port opens (a Pi's UART always does) but no line ever comes: bring-up must end with the
  // port's own message instead of printing timeouts forever.
  const auto pty = open_pty();
  const int master = pty.first;
  const std::string slave = pty.second;
  std::FILE* out = std::fopen((testing::make_temp_dir("sensors_silent") + "/out.csv").c_str(), "wb");
  std::atomic<bool> stop{false};
  live::SensorPrintOptions opt;
  opt.give_up_s = 1.0;
  const auto t0 = std::chrono::steady_clock::now();
  CHECK_THROWS_WITH(live::print_sensor("range", "serial:" + slave, 5, out, stop, opt),
                    Catch::Contains(slave + ": no reading for") && Catch::Contains("giving up"));
  const double took = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  CHECK(took >= 1.0);
  CHECK(took < 3.0);
  std::fclose(out);
  ::close(master);
}

#ifdef EGOFLOW_TEST_HAVE_I2C
#include "egoflow/i2c/l3gd20h.hpp"
#include "i2c/emulated_l3gd20h.hpp"

namespace {
// Lets the emulated part work for a while, then pulls it off the bus.
struct VanishingGyro final : i2c::Device {
  std::shared_ptr<testing::EmulatedL3gd20h> part = std::make_shared<testing::EmulatedL3gd20h>();
  int transfers_left = 1000000;
  // The part's clock is virtual and moves with its transfers; the tool sleeps 20 ms of real time
  // between polls: 5 ms per transfer keeps the samples coming at about real pace.
  VanishingGyro() { part->transfer_s = 0.005; }
  int open(const char* p, int f) override { return part->open(p, f); }
  int close(int fd) override { return part->close(fd); }
  int ioctl(int fd, unsigned long r, void* a) override {
    if (--transfers_left < 0) part->fault = testing::EmulatedL3gd20h::Fault::vanished;
    return part->ioctl(fd, r, a);
  }
  double monotonic_s() override { return part->monotonic_s(); }
  void sleep_s(double s) override { part->sleep_s(s); }
};
}  // namespace

TEST_CASE("egoflow sensors ends on a gyro it cannot get past, with the driver's message", "[live][i2c]") {
  const std::string dir = testing::make_temp_dir("sensors_i2c");
  std::atomic<bool> stop{false};
  auto attempt = [&](const std::shared_ptr<VanishingGyro>& dev, std::size_t count, double give_up_s, std::size_t& printed) {
    std::FILE* out = std::fopen((dir + "/out.csv").c_str(), "wb");
    live::SensorPrintOptions opt;
    opt.give_up_s = give_up_s;
    opt.i2c_device = dev;
    const auto t0 = std::chrono::steady_clock::now();
    std::string what;
    try {
      printed = live::print_sensor("gyro", "i2c:/dev/i2c-1:0x6b", count, out, stop, opt);
    } catch (const std::runtime_error& e) {
      what = e.what();
    }
    std::fclose(out);
    const double took = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    INFO("count " << count << ": printed " << printed << " in " << took << " s: " << what);
    CHECK(took < 3.0);
    return what;
  };
  std::size_t printed = 0;
  auto dev = std::make_shared<VanishingGyro>();
  dev->part->who_am_i = 0x33;  // another part at the address
  CHECK_THAT(attempt(dev, 5, 3.0, printed), Catch::Contains("WHO_AM_I is 0x33, expected 0xD7"));
  dev = std::make_shared<VanishingGyro>();
  dev->part->fault = testing::EmulatedL3gd20h::Fault::nack;  // nothing answers
  CHECK_THAT(attempt(dev, 5, 3.0, printed), Catch::Contains("no L3GD20H answers at 0x6B"));
  // A part that works: readings; then it goes away mid-run and never comes back.
  dev = std::make_shared<VanishingGyro>();
  CHECK(attempt(dev, 3, 3.0, printed).empty());
  CHECK(printed == 3);
  dev = std::make_shared<VanishingGyro>();
  dev->transfers_left = 60;
  const std::string lost = attempt(dev, 1000000, 1.0, printed);
  CHECK_THAT(lost, Catch::Contains("device_lost") && Catch::Contains("no reading for 1.0 s; giving up"));
}
#endif

#ifdef EGOFLOW_TEST_HAVE_FFMPEG
#include "egoflow/ffmpeg/encoding_source.hpp"
#include "egoflow/ffmpeg/replay_source.hpp"
#ifdef EGOFLOW_TEST_HAVE_OPENCV
#include <opencv2/core.hpp>

#include "egoflow/opencv/frame_source.hpp"
#endif
#include "support/render.hpp"

namespace {
// rpicam-vid's stand-in (tests/live/rpicam-vid) writing `rec`'s stream into the FIFOs, started as
// egoflow-pi.sh starts rpicam-vid; `cut_bytes` > 0 stops the stream that much before its end.
// `yuv` (raw I420 frames) given: `--codec yuv420` writing that file.
pid_t start_rpicam_stand_in(const std::string& rec, const std::string& video, const std::string& pts, long cut_bytes = 0,
                            const std::string& yuv = "") {
  const pid_t pid = fork();
  if (pid == 0) {
    setenv("EGOFLOW_RPICAM_RECORDING", rec.c_str(), 1);
    if (cut_bytes > 0) setenv("EGOFLOW_RPICAM_CUT_BYTES", std::to_string(cut_bytes).c_str(), 1);
    if (!yuv.empty()) setenv("EGOFLOW_RPICAM_YUV", yuv.c_str(), 1);
    const std::string tool = std::string(EGOFLOW_SOURCE_DIR) + "/tests/live/rpicam-vid";
    execl(tool.c_str(), "rpicam-vid", "-t", "0", "--codec", yuv.empty() ? "h264" : "yuv420", "--inline", "--flush", "-o",
          video.c_str(), "--save-pts", pts.c_str(), static_cast<char*>(nullptr));
    _exit(127);
  }
  return pid;
}

std::string csv_of_replay(const std::string& rec, const runtime::ReplayOptions& ro, const std::string& out) {
  std::FILE* f = std::fopen(out.c_str(), "wb");
  runtime::write_estimate_header(f);
  runtime::replay(rec, ro, [&](const EgoMotionEstimate& e) { runtime::write_estimate_row(f, e); });
  std::fclose(f);
  return slurp(out);
}
}  // namespace

TEST_CASE(
    "live from rpicam-vid's H.264 and --save-pts FIFOs: the estimates of replay --source h264, the recording replays the same",
    "[live][rpicam]") {
  const std::string sample = std::string(EGOFLOW_SOURCE_DIR) + "/data/sample";
  const std::string dir = testing::make_temp_dir("live_rpicam");
  const std::string video = dir + "/video", pts = dir + "/pts";
  REQUIRE(mkfifo(video.c_str(), 0600) == 0);
  REQUIRE(mkfifo(pts.c_str(), 0600) == 0);
  const pid_t pid = start_rpicam_stand_in(sample, video, pts);
  live::LiveConfig c;
  live::use_recording_stand_ins(c, sample);
  c.camera_path = sample + "/camera.yaml";
  c.motion = "rpicam:" + video + ":" + pts;
  c.pts_on_arrival = false;  // motion.pts_clock: sensors: the stand-in's times are the recording's
  c.add_sources = ffmpeg::add_sources;
  c.csv = dir + "/est.csv";
  c.status = "off";
  c.record_dir = dir + "/rec";
  std::atomic<bool> stop{false};
  const live::LiveSummary s = live::run(c, stop);
  int status = 0;
  waitpid(pid, &status, 0);
  CHECK(s.pipeline.frames == 600);
  runtime::ReplayOptions ro;
  ro.source = "h264";
  ro.sources = runtime::registry_with({ffmpeg::add_sources});
  const std::string live_csv = slurp(dir + "/est.csv");
  CHECK(live_csv == csv_of_replay(sample, ro, dir + "/replay.csv"));
  // The recording holds the stream as read: its replay through FFmpeg is the live run.
  CHECK(slurp(dir + "/rec/video.h264") == slurp(sample + "/video.h264"));
  CHECK(csv_of_replay(dir + "/rec", ro, dir + "/rec_replay.csv") == live_csv);

  // rpicam-vid killed mid-frame: the run ends at the stream's end, every estimate before it the same.
  const std::string video2 = dir + "/video2", pts2 = dir + "/pts2";
  REQUIRE(mkfifo(video2.c_str(), 0600) == 0);
  REQUIRE(mkfifo(pts2.c_str(), 0600) == 0);
  const pid_t pid2 = start_rpicam_stand_in(sample, video2, pts2, 200000);
  c.motion = "rpicam:" + video2 + ":" + pts2;
  c.csv = dir + "/cut.csv";
  c.record_dir.clear();
  const live::LiveSummary cut = live::run(c, stop);
  waitpid(pid2, &status, 0);
  CHECK(cut.pipeline.frames > 100);
  CHECK(cut.pipeline.frames < 600);
  const std::string cut_csv = slurp(dir + "/cut.csv");
  const std::size_t last_row = cut_csv.rfind('\n', cut_csv.size() - 2) + 1;
  CHECK(live_csv.compare(0, last_row, cut_csv, 0, last_row) == 0);
  // A malformed URI names the form.
  c.motion = "rpicam:" + video2;
  CHECK_THROWS_WITH(live::run(c, stop), Catch::Contains("expected rpicam:VIDEO:PTS"));
}

#ifdef EGOFLOW_TEST_HAVE_OPENCV
TEST_CASE(
    "live from rpicam-vid's raw I420 frames, lines padded: replay --source frames' estimates, the recording replays the same",
    "[live][rpicam]") {
  const std::string sample = std::string(EGOFLOW_SOURCE_DIR) + "/data/sample";
  const std::string dir = testing::make_temp_dir("live_rpicam_yuv");
  // The sample's first 90 frames as rpicam-vid --codec yuv420 writes them: the luma the decoded
  // grey that --source frames matches, the chroma flat, each line 32 px wider than the image.
  const int w = 480, h = 480, stride = 512, frames = 90;
  {
    opencv::FrameSourceOptions fo;
    fo.frame_times_s = recorded::read_frames_pts(sample + "/frames.pts");
    auto video = opencv::open_video(sample + "/video.h264", fo);
    std::vector<char> frame(std::size_t(stride * h * 3 / 2), char(128));
    std::ofstream yuv(dir + "/frames.yuv", std::ios::binary);
    cv::Mat grey;
    double t = 0;
    for (int k = 0; k < frames && video->next(grey, t); ++k) {
      for (int y = 0; y < h; ++y) {
        std::memcpy(&frame[std::size_t(y * stride)], grey.ptr(y), std::size_t(w));
        std::memset(&frame[std::size_t(y * stride + w)], 0x55, std::size_t(stride - w));  // padding the matcher must not read
      }
      yuv.write(frame.data(), std::streamsize(frame.size()));
    }
  }
  const std::string fifo = dir + "/frames", pts = dir + "/pts";
  REQUIRE(mkfifo(fifo.c_str(), 0600) == 0);
  REQUIRE(mkfifo(pts.c_str(), 0600) == 0);
  const pid_t pid = start_rpicam_stand_in(sample, fifo, pts, 0, dir + "/frames.yuv");
  live::LiveConfig c;
  live::use_recording_stand_ins(c, sample);
  c.camera_path = sample + "/camera.yaml";
  c.motion = "rpicam-yuv:" + fifo + ":" + pts;
  c.frame_stride_px = stride;
  c.pts_on_arrival = false;  // the stand-in's times are the recording's
  c.add_sources = [](runtime::SourceRegistry& r) { opencv::add_sources(r); };
  c.csv = dir + "/est.csv";
  c.status = "off";
  c.record_dir = dir + "/rec";
  std::atomic<bool> stop{false};
  const live::LiveSummary s = live::run(c, stop);
  int status = 0;
  waitpid(pid, &status, 0);
  CHECK(s.pipeline.frames == std::size_t(frames));
  // The same luma through the same matcher: --source frames' estimates, to the digit (the
  // estimator is causal: the first 89 pairs do not depend on the frames after them).
  runtime::ReplayOptions ro;
  ro.source = "frames";
  ro.sources = runtime::registry_with({opencv::add_sources});
  const std::string frames_csv = csv_of_replay(sample, ro, dir + "/frames.csv");
  const std::string live_csv = slurp(dir + "/est.csv");
  std::size_t end = 0;
  for (int k = 0; k < frames; ++k) end = frames_csv.find('\n', end) + 1;  // the header and 89 rows
  CHECK(live_csv == frames_csv.substr(0, end));
  // The recording keeps the frames packed (frames.i420): its replay is the live run.
  CHECK(std::size_t(std::ifstream(dir + "/rec/frames.i420", std::ios::binary | std::ios::ate).tellg()) ==
        std::size_t(w * h * 3 / 2 * frames));
  ro.source = "i420";
  CHECK(csv_of_replay(dir + "/rec", ro, dir + "/rec_replay.csv") == live_csv);

  // A partial last frame: the run ends at the last whole one and says where the stream broke.
  const std::string fifo2 = dir + "/frames2", pts2 = dir + "/pts2";
  REQUIRE(mkfifo(fifo2.c_str(), 0600) == 0);
  REQUIRE(mkfifo(pts2.c_str(), 0600) == 0);
  const pid_t pid2 = start_rpicam_stand_in(sample, fifo2, pts2, 1000, dir + "/frames.yuv");
  c.motion = "rpicam-yuv:" + fifo2 + ":" + pts2;
  c.csv = dir + "/cut.csv";
  c.record_dir.clear();
  const live::LiveSummary cut = live::run(c, stop);
  waitpid(pid2, &status, 0);
  CHECK(cut.pipeline.frames == std::size_t(frames - 1));
  std::string said;
  for (const auto& x : cut.pipeline.warnings) said += x + "\n";
  CHECK_THAT(
      said,
      Catch::Contains("the stream ends inside a frame (367640 of 368640 bytes of a 480x480 I420 frame with lines 512 px apart)"));
  // A stride below the width is refused, naming it.
  c.frame_stride_px = 400;
  CHECK_THROWS_WITH(live::run(c, stop), Catch::Contains("a line stride of 400 px is below the width 480"));
}
#endif

TEST_CASE("live from camera frames through the H.264 encoder, the recording's video replays the same", "[live][camera]") {
  const std::string dir = testing::make_temp_dir("live_camera");
  const CameraModel<double> cam = testing::test_camera();
  recorded::write_camera_yaml(dir + "/camera.yaml", cam);
  // The camera: 40 frames of ground sliding 3 px and turning 0.5° per frame.
  live::LiveConfig c;
  c.camera_path = dir + "/camera.yaml";
  c.motion = "camera:/dev/video-test";
  c.csv = dir + "/est.csv";
  c.status = "off";
  c.record_dir = dir + "/rec";
  c.pipeline.estimator.fixed_height_m = 1.0;
  std::string opened;
  c.camera_factory = [&](const std::string& dev, const CameraModel<double>& m, double, const std::string& video) {
    opened = dev;
    auto k = std::make_shared<int>(0);
    auto img = std::make_shared<std::vector<std::uint8_t>>();
    ffmpeg::LiveEncoderOptions eo;
    eo.width_px = m.width_px;
    eo.height_px = m.height_px;
    eo.encoder = "libx264";
    eo.record_path = video;
    return ffmpeg::encoding_source(
        [k, img, m](const std::uint8_t*& luma, int& stride, double& t) {
          if (*k >= 40) return false;
          *img = testing::render_luma(m.width_px, m.height_px, Sim2d(1.0, 0.0087 * *k, Eigen::Vector2d(3.0 * *k, 0)));
          luma = img->data();
          stride = m.width_px;
          t = std::round(*k / 30.0 * 1e6) * 1e-6;  // a camera clock in µs, as V4L2 gives it
          ++*k;
          return true;
        },
        eo);
  };
  std::atomic<bool> stop{false};
  const live::LiveSummary s = live::run(c, stop);
  CHECK(opened == "/dev/video-test");
  CHECK(s.pipeline.pairs == 39);
  CHECK(s.pipeline.valid == 39);
  // The recording has the stream itself: replaying it through FFmpeg gives the live estimates.
  REQUIRE(recorded::file_exists(dir + "/rec/video.h264"));
  CHECK(recorded::read_frames_pts(dir + "/rec/frames.pts").size() == 40);
  runtime::ReplayOptions ro;
  ro.source = "h264";
  ro.sources = runtime::registry_with({ffmpeg::add_sources});
  ro.estimator.fixed_height_m = 1.0;
  std::FILE* f = std::fopen((dir + "/replayed.csv").c_str(), "wb");
  runtime::write_estimate_header(f);
  runtime::replay(dir + "/rec", ro, [&](const EgoMotionEstimate& e) { runtime::write_estimate_row(f, e); });
  std::fclose(f);
  CHECK(slurp(dir + "/replayed.csv") == slurp(dir + "/est.csv"));
  // The motion is what was rendered: 0.0087 rad per frame at 30 fps.
  const auto est = scoring::read_estimates(dir + "/est.csv");
  CHECK(est.back().yaw_rate_rps == Approx(0.0087 * 30).epsilon(0.01));
}

TEST_CASE("An L3GD20H calibrated at the start: the prior is 0 to the mean's standard error, and the recording keeps it",
          "[live][i2c][calibration]") {
  const std::string rec = recording("live_i2c_cal_src", 1.0);
  const std::string out = testing::make_temp_dir("live_i2c_cal");
  live::LiveConfig c = stand_ins(rec, out + "/est.csv");
  auto dev = std::make_shared<VanishingGyro>();
  dev->part->bias_dps = Eigen::Vector3d(0.8, -0.5, 0.3);
  dev->part->noise_dps = 0.1;
  dev->part->t = monotonic_s();  // its virtual clock from now, so its samples reach the frames' times
  c.realtime = true;             // and the pipeline's waits for it are bounded
  c.i2c_device = dev;
  c.gyro.source = "i2c:/dev/i2c-1:0x6b";
  c.gyro.calibrate_s = 1.0;
  c.record_dir = out + "/rec";
  std::atomic<bool> stop{false};
  const live::LiveSummary s = live::run(c, stop);
  CHECK(s.gyro_samples > 0);
  const recorded::RecordedGyroCalibration cal = recorded::read_gyro_calibration(out + "/rec/gyro_calibration.csv");
  CHECK(cal.bias_rps.isZero());  // the driver subtracts the mean from every reading
  // The standard error of 1 s of 194 Hz samples with 0.1 °/s noise (0.0072 °/s), above the 0.005 floor.
  CHECK(cal.bias_sigma_rps * 180 / M_PI == Approx(0.1 / std::sqrt(194.0)).epsilon(0.35));
}
#endif
