// The live loop's cost beyond the estimator: `egoflow live` with file stand-ins for the devices
// (three sensor threads, their queues, a CSV line per frame, optionally UDP and a recording)
// against `replay` of the same recording in the same process — the same pipeline and estimator,
// so the difference is what the live program adds per frame. Single precision, as on the Pi.
#include <benchmark/benchmark.h>
#include <fcntl.h>
#include <sys/resource.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "egoflow/live/live.hpp"
#include "egoflow/recorded/recording.hpp"

namespace {
const std::string kSample = EGOFLOW_SAMPLE_DIR;

double seconds_of(const std::function<void()>& f) {
  const auto t0 = std::chrono::steady_clock::now();
  f();
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

// The sample's files standing in for the camera and the sensors; CSV to /dev/null, single precision;
// outputs >= 1 adds UDP to the discard port.
egoflow::live::LiveConfig stand_ins(std::int64_t outputs) {
  egoflow::live::LiveConfig c;
  egoflow::live::use_recording_stand_ins(c, kSample);
  c.csv = "/dev/null";
  c.status = "off";
  c.pipeline.single_precision = true;
  if (outputs >= 1) c.udp = "127.0.0.1:9";  // discard
  return c;
}

// Arg 0: CSV only; 1: + UDP; 2: + UDP + recording.
void BM_live_vs_replay(benchmark::State& state) {
  egoflow::live::LiveConfig c = stand_ins(state.range(0));
  char tmpl[] = "/tmp/egoflow_bench_live_XXXXXX";
  const std::string rec_base = state.range(0) >= 2 ? std::string(mkdtemp(tmpl)) : std::string();
  int recordings = 0;
  egoflow::runtime::ReplayOptions ro;
  ro.single_precision = true;
  std::atomic<bool> stop{false};
  double live_s = 0, replay_s = 0;
  std::size_t frames = 0;
  for (auto _ : state) {
    if (!rec_base.empty()) c.record_dir = rec_base + "/rec" + std::to_string(recordings++);  // live refuses a used one
    const double l = seconds_of([&] { frames += egoflow::live::run(c, stop).pipeline.frames; });
    const double r = seconds_of([&] { egoflow::runtime::replay(kSample, ro, [](const egoflow::EgoMotionEstimate&) {}); });
    live_s += l;
    replay_s += r;
    state.SetIterationTime(l);
  }
  const double n = double(frames);
  state.counters["live_us_per_frame"] = 1e6 * live_s / n;
  state.counters["replay_us_per_frame"] = 1e6 * replay_s / n;
  state.counters["overhead_us_per_frame"] = 1e6 * (live_s - replay_s) / n;
  state.counters["live_over_replay"] = live_s / replay_s;
}
BENCHMARK(BM_live_vs_replay)
    ->Arg(0)
    ->Arg(1)
    ->Arg(2)
    ->ArgName("outputs")
    ->UseManualTime()
    ->Unit(benchmark::kMillisecond)
    ->MinTime(2.0);
// At the camera's own pace (30 fps, the stand-ins paced to their timestamps like devices): the
// latency from a frame's capture to its estimate out of every sink, and the CPU share of the whole
// process (three sensor threads, the pipeline, the sinks) over the 20-s flight. Arg: as above.
void BM_live_paced(benchmark::State& state) {
  egoflow::live::LiveConfig c = stand_ins(state.range(0));
  c.realtime = true;
  if (state.range(0) >= 3) c.mavlink = "udp:127.0.0.1:9";
  std::atomic<bool> stop{false};
  egoflow::live::LiveSummary s;
  for (auto _ : state) {
    try {
      s = egoflow::live::run(c, stop);
    } catch (const std::exception& e) {
      state.SkipWithError(e.what());  // e.g. a build without the mavlink component
      return;
    }
    state.SetIterationTime(s.wall_s);
  }
  state.counters["latency_median_ms"] = 1e3 * s.latency.median_s;
  state.counters["latency_p99_ms"] = 1e3 * s.latency.p99_s;
  state.counters["latency_max_ms"] = 1e3 * s.latency.max_s;
  state.counters["cpu_pct_of_one_core"] = 100.0 * s.cpu_s / s.wall_s;
  state.counters["frames"] = double(s.pipeline.frames);
}
// 0: CSV; 1: + UDP; 3: + UDP + MAVLink (all profile).
BENCHMARK(BM_live_paced)->Arg(0)->Arg(3)->ArgName("outputs")->Iterations(1)->UseManualTime()->Unit(benchmark::kSecond);
// The recording's cost on the frame path: one frame's pts line and raspivid-layout vectors
// (480×480: 3,720 bytes) handed to egoflow's RecordingWriter (appended to memory; its thread writes
// whole records every 0.25 s and fdatasyncs), against the peers in the same process: stdio
// (fwrite + the fflush twice a second the writer did before) and write + fdatasync on the frame
// path itself (what syncing there would cost).
enum class FrameWriter { egoflow = 0, stdio = 1, write_fdatasync = 2 };

// One of the three writers over a fresh directory, one frame at a time.
class RecordFrames {
 public:
  explicit RecordFrames(FrameWriter kind) : kind_(kind), records_(bytes(), 0x21) {
    char tmpl[] = "/tmp/egoflow_bench_record_XXXXXX";
    const std::string dir = mkdtemp(tmpl);
    if (kind == FrameWriter::egoflow) {
      egoflow::CameraModel<double> cam;
      cam.width_px = cam.height_px = 480;
      cam.fx = cam.fy = 400;
      cam.cx = cam.cy = 240;
      cam.fps = 30;
      w_ = std::make_unique<egoflow::recorded::RecordingWriter>(dir + "/rec", cam);
    } else if (kind == FrameWriter::stdio) {
      pts_ = std::fopen((dir + "/frames.pts").c_str(), "wb");
      vec_ = std::fopen((dir + "/vectors.bin").c_str(), "wb");
    } else {
      fd_pts_ = ::open((dir + "/frames.pts").c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
      fd_vec_ = ::open((dir + "/vectors.bin").c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    }
  }
  ~RecordFrames() {
    if (w_) w_->close();
    if (pts_) std::fclose(pts_), std::fclose(vec_);
    if (fd_pts_ >= 0) ::close(fd_pts_), ::close(fd_vec_);
  }
  static std::size_t bytes() { return egoflow::InlineVectorLayout::h264(480, 480).bytes_per_frame(); }
  void frame() {
    t_ += 1.0 / 30;
    if (kind_ == FrameWriter::egoflow) {
      w_->frame(t_, records_.data());
    } else if (kind_ == FrameWriter::stdio) {
      std::fprintf(pts_, "%.3f\n", t_ * 1e3);
      std::fwrite(records_.data(), 1, records_.size(), vec_);
      if (++k_ % 15 == 0) {
        std::fflush(pts_);
        std::fflush(vec_);
      }
    } else {
      char line[32];
      const int n = std::snprintf(line, sizeof line, "%.3f\n", t_ * 1e3);
      benchmark::DoNotOptimize(::write(fd_vec_, records_.data(), records_.size()));
      benchmark::DoNotOptimize(::write(fd_pts_, line, std::size_t(n)));
      ::fdatasync(fd_vec_);
      ::fdatasync(fd_pts_);
    }
  }

 private:
  FrameWriter kind_;
  std::vector<std::uint8_t> records_;
  std::unique_ptr<egoflow::recorded::RecordingWriter> w_;
  std::FILE *pts_ = nullptr, *vec_ = nullptr;
  int fd_pts_ = -1, fd_vec_ = -1;
  double t_ = 0;
  std::size_t k_ = 0;
};

// Flat out. Arg: 0 egoflow, 1 stdio, 2 write + fdatasync.
void BM_record_frame(benchmark::State& state) {
  RecordFrames rec(FrameWriter(state.range(0)));
  for (auto _ : state) rec.frame();
  state.SetBytesProcessed(std::int64_t(state.iterations()) * std::int64_t(RecordFrames::bytes()));
}
BENCHMARK(BM_record_frame)->Arg(0)->Arg(1)->Arg(2)->ArgName("writer")->Unit(benchmark::kMicrosecond)->MinTime(1.0);

// At 1 kHz (33 times a camera's rate, so the writer's thread keeps up as it does live): only the
// frame call is timed. Arg: 0 egoflow, 1 stdio.
void BM_record_frame_paced(benchmark::State& state) {
  RecordFrames rec(FrameWriter(state.range(0)));
  auto next = std::chrono::steady_clock::now();
  for (auto _ : state) {
    next += std::chrono::milliseconds(1);
    std::this_thread::sleep_until(next);
    state.SetIterationTime(seconds_of([&] { rec.frame(); }));
  }
}
BENCHMARK(BM_record_frame_paced)
    ->Arg(0)
    ->Arg(1)
    ->ArgName("writer")
    ->UseManualTime()
    ->Unit(benchmark::kMicrosecond)
    ->Iterations(3000);
}  // namespace

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  benchmark::RunSpecifiedBenchmarks();
  rusage ru{};
  getrusage(RUSAGE_SELF, &ru);
  std::printf("peak_rss_kb=%ld (this process; `/usr/bin/time -v egoflow live` measures the tool)\n", ru.ru_maxrss);
  return 0;
}
