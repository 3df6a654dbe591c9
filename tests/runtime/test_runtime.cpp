// The runtime layer on its own: typed channels, the URI registry's messages, the sinks, and the
// pipeline over in-memory streams equal to the replay of the same recording.
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <catch2/catch.hpp>
#include <cmath>
#include <fstream>
#include <iterator>
#include <thread>

#include "egoflow/runtime/channel.hpp"
#include "egoflow/runtime/estimate_csv.hpp"
#include "egoflow/runtime/recording_sources.hpp"
#include "egoflow/runtime/registry.hpp"
#include "egoflow/runtime/sink.hpp"
#include "support/recording_writer.hpp"
#include "support/udp.hpp"

using namespace egoflow;
using Catch::Contains;

namespace {

std::size_t lines_of(const std::string& s) { return std::size_t(std::count(s.begin(), s.end(), '\n')); }

std::string slurp(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(f), {});
}

// Samples from memory, as a user's own sensor code would hand them over.
template <class Sample>
class VectorStream final : public runtime::SampleStream<Sample> {
 public:
  explicit VectorStream(std::vector<Sample> s) : s_(std::move(s)) {}
  runtime::Pull next(Sample& out) override {
    if (i_ == s_.size()) return runtime::Pull::end;
    out = s_[i_++];
    return runtime::Pull::sample;
  }

 private:
  std::vector<Sample> s_;
  std::size_t i_ = 0;
};

const testing::Trajectory kFlight = [](double t) {
  testing::Pose p;
  p.centre_w = Eigen::Vector3d(0.3 * t, 0.05 * t, -1.2);
  p.yaw = 0.1 * t;
  return p;
};

}  // namespace

TEST_CASE("a device channel drops the oldest sample when full and says how many", "[runtime]") {
  runtime::SampleChannel<RangeSample> ch(true, 0.0);
  const std::size_t n = runtime::SampleChannel<RangeSample>::kCapacity + 10;
  for (std::size_t i = 0; i < n; ++i) ch.push(RangeSample{double(i), 1.0, i % 2 ? RangeStatus::no_echo : RangeStatus::good});
  const runtime::StreamHealth h = ch.health();
  CHECK(h.samples == n);
  CHECK(h.dropped == 10);
  RangeSample s;
  REQUIRE(ch.next(s) == runtime::Pull::sample);
  CHECK(s.t_s == 10.0);                  // the ten oldest went
  CHECK(s.status == RangeStatus::good);  // the status travels with the sample
  REQUIRE(ch.next(s) == runtime::Pull::sample);
  CHECK(s.status == RangeStatus::no_echo);
  std::size_t left = 0;
  while (ch.next(s) == runtime::Pull::sample) ++left;
  CHECK(left == runtime::SampleChannel<RangeSample>::kCapacity - 2);
  CHECK(ch.next(s) == runtime::Pull::later);  // nothing yet, not the end
  ch.finish();
  CHECK(ch.next(s) == runtime::Pull::end);
}

TEST_CASE("a file channel loses nothing: the producer waits for the consumer", "[runtime]") {
  const std::size_t n = 3 * runtime::SampleChannel<GyroSample>::kCapacity;
  runtime::ThreadedStream<GyroSample> stream(false, 0.0, {}, [n](auto& ch, const std::atomic<bool>& stop) {
    for (std::size_t i = 0; i < n && !stop; ++i) ch.push(GyroSample{double(i), Eigen::Vector3d(double(i), 0, 0)});
    ch.set_status("end of file");
  });
  GyroSample g;
  std::size_t k = 0;
  bool in_order = true;
  while (stream.next(g) == runtime::Pull::sample) {
    in_order = in_order && g.t_s == double(k) && g.rate_rps.x() == double(k);
    ++k;
    if (k % 1000 == 0) std::this_thread::sleep_for(std::chrono::milliseconds(1));  // a slow consumer
  }
  CHECK(in_order);
  CHECK(k == n);
  CHECK(stream.health().dropped == 0);
  CHECK(stream.health().status == "end of file");
}

TEST_CASE("a producer that throws leaves its message as the stream's status", "[runtime]") {
  runtime::ThreadedStream<AttitudeSample> stream(false, 0.0, {}, [](auto& ch, const std::atomic<bool>&) {
    ch.push(AttitudeSample{0.0, 0.1, 0.2});
    throw std::runtime_error("attitude.csv:3: expected 3 columns");
  });
  AttitudeSample a;
  CHECK(stream.next(a) == runtime::Pull::sample);
  CHECK(stream.next(a) == runtime::Pull::end);
  CHECK(stream.health().status == "error: attitude.csv:3: expected 3 columns");
}

TEST_CASE("the registry: one message per kind for unknown, missing and malformed URIs", "[runtime][registry]") {
  runtime::SourceRegistry reg;
  runtime::add_recording_stand_ins(reg);
  reg.gyro.add_missing("i2c", "i2c:BUS[:ADDRESS]", "this build has no i2c component");
  const runtime::OpenContext ctx;
  CHECK(reg.gyro.open("none", ctx) == nullptr);
  CHECK(reg.gyro.open("", ctx) == nullptr);
  CHECK_THROWS_WITH(reg.gyro.open("spi:0", ctx), "gyro source 'spi:0': expected file:PATH, i2c:BUS[:ADDRESS] or none");
  CHECK_THROWS_WITH(reg.gyro.open("i2c:/dev/i2c-1", ctx), "gyro source 'i2c:/dev/i2c-1': this build has no i2c component");
  CHECK_THROWS_WITH(reg.range.open("file:/nonexistent/range.csv", ctx), Contains("/nonexistent/range.csv"));
  CHECK_THROWS_WITH(reg.motion.open("recording:/x", ctx), Contains("no camera model"));
  // A scheme added later replaces the earlier one (a program can put its own file reader in).
  bool used = false;
  reg.attitude.add("file", "file:PATH", [&](const std::string&, const runtime::OpenContext&, const auto&) {
    used = true;
    return std::unique_ptr<runtime::AttitudeStream>();
  });
  reg.attitude.open("file:a.csv", ctx);
  CHECK(used);
  CHECK(reg.attitude.expected() == "file:PATH or none");
}

TEST_CASE("the pipeline over in-memory streams equals the replay of the same recording", "[runtime][e2e]") {
  const std::string dir = testing::make_temp_dir("runtime_mem");
  testing::write_recording(dir, kFlight, 2.0);
  std::string via_replay, via_memory;
  char row[512];
  const runtime::ReplayOptions defaults;
  runtime::replay(dir, defaults,
                  [&](const EgoMotionEstimate& e) { via_replay.append(row, runtime::format_estimate_row(row, sizeof row, e)); });

  // The same data read by the user's own code and handed over as typed samples.
  auto read_all = [](const std::string& path, const std::vector<std::string>& header) {
    recorded::CsvReader r(path, header);
    std::vector<std::vector<double>> rows;
    for (std::vector<double> v; r.next(v);) rows.push_back(v);
    return rows;
  };
  std::vector<GyroSample> gyro;
  for (const auto& v : read_all(dir + "/gyro.csv", recorded::gyro_header()))
    gyro.push_back({v[0], Eigen::Vector3d(v[1], v[2], v[3])});
  std::vector<RangeSample> range;
  for (const auto& v : read_all(dir + "/range.csv", recorded::range_header())) range.push_back({v[0], v[1], RangeStatus::good});
  std::vector<AttitudeSample> att;
  for (const auto& v : read_all(dir + "/attitude.csv", recorded::attitude_header())) att.push_back({v[0], v[1], v[2]});
  const CameraModel<double> cam = recorded::read_camera_yaml(dir + "/camera.yaml");
  runtime::PipelineSources src;
  src.motion = runtime::vectors_source(dir, cam, recorded::read_frames_pts(dir + "/frames.pts"));
  src.gyro = std::make_unique<VectorStream<GyroSample>>(gyro);
  src.range = std::make_unique<VectorStream<RangeSample>>(range);
  src.attitude = std::make_unique<VectorStream<AttitudeSample>>(att);
  const runtime::RunSummary s = runtime::run_pipeline(cam, std::move(src), {}, [&](const EgoMotionEstimate& e) {
    via_memory.append(row, runtime::format_estimate_row(row, sizeof row, e));
  });
  CHECK(s.pairs == 60);
  CHECK(s.valid == 60);
  CHECK(via_memory == via_replay);

  // Without range and without a fixed height there is no run.
  runtime::PipelineSources no_range;
  no_range.motion = runtime::vectors_source(dir, cam, recorded::read_frames_pts(dir + "/frames.pts"));
  CHECK_THROWS_WITH(runtime::run_pipeline(cam, std::move(no_range), {}, {}), Contains("no range source"));
}

namespace {
// What a new motion source's file holds: the source (here the recording's own vectors, counted)
// and its add_sources.
int g_opened = 0;
void add_counted_sources(runtime::SourceRegistry& reg) {
  reg.motion.add("counted", "counted[:FILE]", [](const std::string& rest, const runtime::OpenContext& ctx, const auto&) {
    ++g_opened;
    const std::string dir = rest.empty() ? ctx.recording_dir : rest;
    return runtime::vectors_source(dir, *ctx.camera, ctx.frame_times_s);
  });
}
}  // namespace

TEST_CASE("A new motion source is one registration: replay opens it by URI with the recording's camera and clock",
          "[runtime][registry]") {
  const std::string dir = testing::make_temp_dir("runtime_new_source");
  testing::write_recording(dir, kFlight, 1.0);
  std::string want, got;
  char row[512];
  runtime::replay(dir, {},
                  [&](const EgoMotionEstimate& e) { want.append(row, runtime::format_estimate_row(row, sizeof row, e)); });
  runtime::ReplayOptions opt;
  opt.sources = runtime::registry_with({add_counted_sources});
  opt.source = "counted";
  runtime::replay(dir, opt,
                  [&](const EgoMotionEstimate& e) { got.append(row, runtime::format_estimate_row(row, sizeof row, e)); });
  CHECK(g_opened == 1);
  CHECK(got == want);
  opt.source = "counted:" + dir;  // a FILE (here: a directory) given
  got.clear();
  runtime::replay(dir, opt,
                  [&](const EgoMotionEstimate& e) { got.append(row, runtime::format_estimate_row(row, sizeof row, e)); });
  CHECK(got == want);
  // The registry without it lists what it has; h264 without the ffmpeg component says so.
  opt.sources = runtime::registry_with();
  CHECK_THROWS_WITH(runtime::replay(dir, opt, {}), Contains("motion source 'counted:" + dir + "': expected vectors[:FILE]"));
  opt.source = "h264";
  CHECK_THROWS_WITH(runtime::replay(dir, opt, {}), Contains("has not added the ffmpeg component's sources"));
}

TEST_CASE("A recording cut before its first frame replays as no frames, through every source of the registry",
          "[runtime][registry]") {
  const std::string dir = testing::make_temp_dir("runtime_cut_empty");
  testing::write_recording(dir, kFlight, 1.0);
  { std::ofstream(dir + "/frames.pts", std::ios::trunc) << "# timecode format v2\n"; }
  { std::ofstream(dir + "/vectors.bin", std::ios::trunc | std::ios::binary); }
  for (const char* source : {"vectors", "counted"}) {
    INFO(source);
    runtime::ReplayOptions opt;
    opt.source = source;
    opt.sources = runtime::registry_with({add_counted_sources});
    runtime::RunSummary s;
    REQUIRE_NOTHROW(s = runtime::replay(dir, opt, {}));
    CHECK(s.frames == 0);
    REQUIRE(!s.warnings.empty());
    CHECK(s.warnings.front().rfind("recording cut: ", 0) == 0);
  }
}

TEST_CASE("A new sink is one registration: open_sinks opens it by URI beside the standard ones", "[runtime][sink]") {
  const std::string dir = testing::make_temp_dir("runtime_sinks");
  // What a new sink's file holds: the class and its add_… call (here inline).
  struct Counter final : runtime::Sink {
    explicit Counter(int* n) : n_(n) {}
    void write(const EgoMotionEstimate&) override { ++*n_; }
    int* n_;
  };
  int count = 0;
  runtime::SinkRegistry reg;
  runtime::add_standard_sinks(reg, false);
  reg.outputs.add("count", "count", [&count](const std::string&, const runtime::OpenContext&, const auto&) {
    return std::unique_ptr<runtime::Sink>(new Counter(&count));
  });
  runtime::SinkSet sinks = runtime::open_sinks(reg, {"count", "none", "csv:" + dir + "/e.csv", "count"});
  EgoMotionEstimate e;
  sinks.write(e);
  sinks.write(e);
  sinks.close();
  CHECK(count == 4);  // two sinks of the new kind, two estimates each
  CHECK(lines_of(slurp(dir + "/e.csv")) == 3);
  CHECK_THROWS_WITH(runtime::open_sinks(reg, {"csv:" + dir + "/x.csv", "lidar:1"}),
                    Contains("output 'lidar:1': expected csv:PATH, stdout, udp:HOST:PORT, count or none"));
}

TEST_CASE("sinks: the CSV file, UDP datagrams and the errors of a bad URI", "[runtime][sink]") {
  const std::string dir = testing::make_temp_dir("runtime_sink");
  EgoMotionEstimate e;
  e.t_s = 1.25;
  e.velocity_mps = Eigen::Vector2d(0.5, -0.25);
  e.valid = true;
  char row[512];
  const std::string expect_row(row, runtime::format_estimate_row(row, sizeof row, e));
  {
    auto csv = runtime::open_sink("csv:" + dir + "/e.csv");
    csv->write(e);
    csv->write(e);
    csv->close();
    CHECK(csv->errors() == 0);
  }
  CHECK(slurp(dir + "/e.csv") == std::string(runtime::estimate_header()) + expect_row + expect_row);
  CHECK(runtime::open_sink("none") == nullptr);
  CHECK_THROWS_WITH(runtime::open_sink("csv:" + dir + "/no/such/dir/e.csv"), Contains("no/such/dir/e.csv: cannot create"));
  CHECK_THROWS_WITH(runtime::open_sink("tcp:localhost:1"), Contains("expected csv:PATH"));
  CHECK_THROWS_WITH(runtime::open_sink("udp:localhost"), Contains("expected host:port"));

  // UDP: one datagram per estimate, the CSV row.
  const testing::LoopbackSocket sock = testing::bind_loopback_udp();
  REQUIRE(sock.fd >= 0);
  const int rx = sock.fd;
  auto udp = runtime::open_sink("udp:127.0.0.1:" + std::to_string(sock.port()));
  runtime::SinkSet set;
  set.add(std::move(udp));
  set.write(e);
  char buf[600];
  const ssize_t n = ::recv(rx, buf, sizeof buf, 0);
  ::close(rx);
  REQUIRE(n > 0);
  CHECK(std::string(buf, std::size_t(n)) == expect_row);
  CHECK(set.errors() == 0);
}

TEST_CASE("file stand-ins through the registry deliver the file's samples and record each", "[runtime][registry]") {
  const std::string dir = testing::make_temp_dir("runtime_stand_in");
  testing::write_recording(dir, kFlight, 1.0);
  runtime::SourceRegistry reg;
  runtime::add_recording_stand_ins(reg);
  std::vector<GyroSample> recorded_samples;
  auto s = reg.gyro.open("file:" + dir + "/gyro.csv", runtime::OpenContext{},
                         [&](const GyroSample& g) { recorded_samples.push_back(g); });
  auto direct = runtime::gyro_file(dir + "/gyro.csv");
  GyroSample a, b;
  std::size_t n = 0;
  bool same = true;
  while (s->next(a) == runtime::Pull::sample) {
    same = same && direct->next(b) == runtime::Pull::sample && a.t_s == b.t_s && a.rate_rps == b.rate_rps;
    ++n;
  }
  CHECK(same);
  CHECK(direct->next(b) == runtime::Pull::end);
  CHECK(n > 100);
  CHECK(recorded_samples.size() == n);
  CHECK(s->health().status == "end of file");
}
