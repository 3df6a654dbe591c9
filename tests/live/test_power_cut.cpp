// A power cut while recording, for real: `egoflow live --record` on the bundled sample at the
// camera's pace, SIGKILLed at seeded moments spread over the run (the first second included);
// every cut recording must replay, holding every frame older than 1 s before the cut. And a full
// disk: the recording stops with a warning, the estimates do not.
#include <fcntl.h>
#include <signal.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <catch2/catch.hpp>
#include <cerrno>
#include <chrono>
#include <cstdlib>
#include <fstream>
#include <random>
#include <thread>

#include "egoflow/clock.hpp"
#include "egoflow/live/live.hpp"
#include "egoflow/runtime/recording_sources.hpp"
#include "support/recording_writer.hpp"

using namespace egoflow;
using Catch::Matchers::Contains;

namespace {

const std::string kSample = std::string(EGOFLOW_SOURCE_DIR) + "/data/sample";

std::string live_config(const std::string& dir) {
  const std::string path = dir + "/egoflow.yaml";
  std::ofstream(path) << "camera:\n  calibration: " << kSample << "/camera.yaml\n"
                      << "motion:\n  source: recording:" << kSample << "\n  realtime: true\n"
                      << "gyro:\n  source: file:" << kSample << "/gyro.csv\n"
                      << "range:\n  source: file:" << kSample << "/range.csv\n"
                      << "attitude:\n  source: file:" << kSample << "/attitude.csv\n"
                      << "output:\n  csv: none\n  status: off\n";
  return path;
}

double wall_s() {
  timespec ts{};
  clock_gettime(CLOCK_REALTIME, &ts);  // the clock of the files' mtimes
  return double(ts.tv_sec) + 1e-9 * double(ts.tv_nsec);
}

// The sample's files as the devices, in process (live_config() is the same for the tool).
live::LiveConfig sample_stand_ins(const std::string& record_dir) {
  live::LiveConfig c;
  live::use_recording_stand_ins(c, kSample);
  c.csv = "none";
  c.status = "off";
  c.record_dir = record_dir;
  return c;
}

pid_t spawn_live(const std::string& config, const std::string& record_dir, const std::string& log) {
  const pid_t pid = fork();
  if (pid == 0) {
    const int fd = ::open(log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    if (fd >= 0) {
      dup2(fd, 1);
      dup2(fd, 2);
    }
    // EGOFLOW_CUT_TOOL runs another build's tool instead (to watch an older writer fail this test).
    const char* other = std::getenv("EGOFLOW_CUT_TOOL");
    execl(other ? other : EGOFLOW_TOOL_PATH, "egoflow", "live", "-c", config.c_str(), "--record", record_dir.c_str(),
          (char*)nullptr);
    _exit(127);
  }
  return pid;
}

}  // namespace

TEST_CASE("egoflow live --record SIGKILLed at 10 moments: every cut recording replays all but its last second",
          "[live][cut][e2e]") {
  const std::vector<double> sample_t = recorded::read_frames_pts(kSample + "/frames.pts");
  const std::string base = testing::make_temp_dir("power_cut");
  const std::string config = live_config(base);
  // Seeded moments: three in the first second, seven over the rest of the first 12 s, mixed
  // over the two waves.
  std::mt19937 rng(28);
  std::vector<double> kill_after_s;
  for (int i = 0; i < 10; ++i)
    kill_after_s.push_back(i % 4 == 0 ? std::uniform_real_distribution<double>(0.2, 1.0)(rng)
                                      : std::uniform_real_distribution<double>(1.0, 12.0)(rng));
  struct Run {
    pid_t pid;
    double started_s, killed_s = 0, killed_wall_s = 0;
    std::string dir;
  };
  // Two waves of five at once (paced, each needs little CPU; ten at once starve a sanitizer build).
  std::vector<Run> runs;
  for (std::size_t wave = 0; wave < 2; ++wave) {
    const std::size_t first = runs.size();
    for (std::size_t i = first; i < first + kill_after_s.size() / 2; ++i) {
      const std::string dir = base + "/rec" + std::to_string(i);
      runs.push_back({spawn_live(config, dir, base + "/log" + std::to_string(i)), monotonic_s(), 0, 0, dir});
      REQUIRE(runs.back().pid > 0);
    }
    std::vector<std::size_t> order;
    for (std::size_t i = first; i < runs.size(); ++i) order.push_back(i);
    std::sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) {
      return runs[a].started_s + kill_after_s[a] < runs[b].started_s + kill_after_s[b];
    });
    for (std::size_t i : order) {
      const double at = runs[i].started_s + kill_after_s[i];
      while (monotonic_s() < at) std::this_thread::sleep_for(std::chrono::milliseconds(2));
      REQUIRE(kill(runs[i].pid, SIGKILL) == 0);
      runs[i].killed_s = monotonic_s();
      runs[i].killed_wall_s = wall_s();
    }
    for (std::size_t i = first; i < runs.size(); ++i) {
      int status = 0;
      REQUIRE(waitpid(runs[i].pid, &status, 0) == runs[i].pid);
      CHECK(WIFSIGNALED(status));  // killed, not ended on its own
    }
  }
  for (const Run& r : runs) {
    // The run's clock starts as it opens the recording, camera.yaml first: a frame t − t0 into the
    // run was captured at camera.yaml's time + (t − t0) or before. Those captured over a second
    // before the kill must be in the recording. (From the fork instead, a sanitizer build's slow
    // start would count against the writer.)
    // (The writer makes camera.yaml, then frames.pts: a kill between the two, which a sanitizer
    // build's slow start once met 0.2 ms after camera.yaml, leaves no recording yet.)
    struct stat st {
    }, pts{};
    const bool began = ::stat((r.dir + "/camera.yaml").c_str(), &st) == 0 && ::stat((r.dir + "/frames.pts").c_str(), &pts) == 0;
    const double ran_s =
        began ? r.killed_wall_s - (double(st.st_mtim.tv_sec) + 1e-9 * double(st.st_mtim.tv_nsec)) : r.killed_s - r.started_s;
    const std::size_t must = std::size_t(
        std::count_if(sample_t.begin(), sample_t.end(), [&](double t) { return t - sample_t.front() < ran_s - 1.0; }));
    INFO(r.dir << ": killed after " << ran_s << " s, must hold " << must << " frames");
    if (!began && ran_s < 2.0) continue;  // killed before it began recording
    REQUIRE(began);
    runtime::RunSummary sum;
    std::size_t estimates = 0;
    REQUIRE_NOTHROW(sum = runtime::replay(r.dir, {}, [&](const EgoMotionEstimate& e) { estimates += e.valid; }));
    CHECK(sum.frames >= must);
    CHECK(sum.frames < sample_t.size());
    CHECK(estimates + 1 >= std::min<std::size_t>(must, sum.frames));
    // A cut that fell between two records is a whole recording of fewer frames; one inside a record
    // says so once.
    for (const auto& w : sum.warnings)
      if (w.rfind("recording cut: ", 0) == 0) CHECK_THAT(w, Contains(r.dir));
  }
}

namespace {
// A disk that fills after `g_room` bytes: write(2) as the kernel gives it, then ENOSPC.
std::atomic<long> g_room{0};
long full_disk_write(int fd, const void* p, std::size_t n) {
  const long room = g_room.load();
  if (room <= 0) {
    errno = ENOSPC;
    return -1;
  }
  const long w = long(::write(fd, p, std::min<std::size_t>(n, std::size_t(room))));
  if (w > 0) g_room -= w;
  return w;
}
}  // namespace

TEST_CASE("A disk that fills while recording: the recording stops with a warning, what it holds replays", "[recording][cut]") {
  const CameraModel<double> cam = recorded::read_camera_yaml(kSample + "/camera.yaml");
  const std::string dir = testing::make_temp_dir("enospc") + "/rec";
  recorded::RecordingWriterOptions wo;
  wo.write_fn = full_disk_write;
  int said = 0;
  std::string said_what;
  wo.on_failure = [&](const std::string& w) {
    ++said;
    said_what = w;
  };
  g_room = 1 << 30;
  recorded::RecordingWriter rec(dir, cam, wo);
  const std::size_t frame_bytes = InlineVectorLayout::h264(cam.width_px, cam.height_px).bytes_per_frame();
  const std::vector<std::uint8_t> records(frame_bytes, 0x11);
  // 100 frames, flushed; then the disk has room for half a frame more.
  for (int k = 0; k < 100; ++k) {
    rec.frame(k / 30.0, k ? records.data() : nullptr);
    rec.gyro(k / 30.0, 0, 0, 0);
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(600));
  g_room = long(frame_bytes / 2);
  for (int k = 100; k < 200; ++k) {
    rec.frame(k / 30.0, records.data());
    rec.gyro(k / 30.0, 0, 0, 0);
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(600));
  CHECK(said == 1);
  CHECK_THAT(said_what, Contains("vectors.bin: No space left on device"));
  CHECK_THAT(rec.failure(), Contains("No space left on device"));
  for (int k = 200; k < 300; ++k) rec.frame(k / 30.0, records.data());  // returns at once, no growth
  CHECK_THROWS_WITH(rec.close(), Contains("No space left on device"));
  CHECK(said == 1);
  const recorded::RecordingIndex ix = recorded::index_recording(dir, true);
  CHECK(ix.frame_times_s.size() == 100);
  CHECK_THAT(ix.warning(), Contains("truncated frame"));
}

TEST_CASE("A full disk under egoflow live: the estimates keep flowing, the summary says what was lost", "[live][cut]") {
  // The kernel's own ENOSPC: the data files are /dev/full.
  const std::string dir = testing::make_temp_dir("devfull") + "/rec";
  REQUIRE(::mkdir(dir.c_str(), 0755) == 0);
  for (const char* f : {"vectors.bin", "gyro.csv", "range.csv", "attitude.csv"})
    REQUIRE(::symlink("/dev/full", (dir + "/" + f).c_str()) == 0);
  const live::LiveConfig c = sample_stand_ins(dir);
  std::atomic<bool> stop{false};
  std::size_t seen = 0;
  live::LiveSummary s;
  REQUIRE_NOTHROW(s = live::run(c, stop, [&](const EgoMotionEstimate& e) { seen += e.valid; }));
  CHECK(s.pipeline.pairs == 599);
  CHECK(seen == s.pipeline.valid);
  CHECK(s.pipeline.valid > 590);
  CHECK_THAT(s.recording_error, Contains("No space left on device"));
}

TEST_CASE("egoflow live refuses to record into a directory that holds a recording", "[live][cut]") {
  const live::LiveConfig c = sample_stand_ins(testing::make_temp_dir("refuse"));
  std::ofstream(c.record_dir + "/frames.pts") << "# timecode format v2\n0.000\n33.333\n33";
  std::atomic<bool> stop{false};
  CHECK_THROWS_WITH(live::run(c, stop), Contains(c.record_dir + ": holds a recording already (2 frames, cut at its end)") &&
                                            Contains("record into a new directory"));
}
