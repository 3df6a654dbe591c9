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
  c.motion = "recording:" + kSample;
  c.gyro.source = "file:" + kSample + "/gyro.csv";
  c.range = "file:" + kSample + "/range.csv";
  c.attitude = "file:" + kSample + "/attitude.csv";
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
// path itself (what syncing there would cost). Arg: 0 egoflow, 1 stdio, 2 write + fdatasync.
void BM_record_frame(benchmark::State& state) {
  char tmpl[] = "/tmp/egoflow_bench_record_XXXXXX";
  const std::string dir = mkdtemp(tmpl);
  egoflow::CameraModel<double> cam;
  cam.width_px = cam.height_px = 480;
  cam.fx = cam.fy = 400;
  cam.cx = cam.cy = 240;
  cam.fps = 30;
  const std::size_t bytes = egoflow::InlineVectorLayout{480, 480, 16}.bytes_per_frame();
  const std::vector<std::uint8_t> records(bytes, 0x21);
  std::unique_ptr<egoflow::recorded::RecordingWriter> w;
  std::FILE *pts = nullptr, *vec = nullptr;
  int fd_pts = -1, fd_vec = -1;
  if (state.range(0) == 0) w = std::make_unique<egoflow::recorded::RecordingWriter>(dir + "/rec", cam);
  if (state.range(0) == 1) {
    pts = std::fopen((dir + "/frames.pts").c_str(), "wb");
    vec = std::fopen((dir + "/vectors.bin").c_str(), "wb");
  }
  if (state.range(0) == 2) {
    fd_pts = ::open((dir + "/frames.pts").c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    fd_vec = ::open((dir + "/vectors.bin").c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  }
  double t = 0;
  std::size_t k = 0;
  for (auto _ : state) {
    t += 1.0 / 30;
    if (w) {
      w->frame(t, records.data());
    } else if (pts) {
      std::fprintf(pts, "%.3f\n", t * 1e3);
      std::fwrite(records.data(), 1, bytes, vec);
      if (++k % 15 == 0) {
        std::fflush(pts);
        std::fflush(vec);
      }
    } else {
      char line[32];
      const int n = std::snprintf(line, sizeof line, "%.3f\n", t * 1e3);
      benchmark::DoNotOptimize(::write(fd_vec, records.data(), bytes));
      benchmark::DoNotOptimize(::write(fd_pts, line, std::size_t(n)));
      ::fdatasync(fd_vec);
      ::fdatasync(fd_pts);
    }
  }
  if (w) w->close();
  if (pts) std::fclose(pts), std::fclose(vec);
  if (fd_pts >= 0) ::close(fd_pts), ::close(fd_vec);
  state.SetBytesProcessed(std::int64_t(state.iterations()) * std::int64_t(bytes));
}
BENCHMARK(BM_record_frame)->Arg(0)->Arg(1)->Arg(2)->ArgName("writer")->Unit(benchmark::kMicrosecond)->MinTime(1.0);

// The same at 1 kHz (33 times a camera's rate, so the writer's thread keeps up as it does live):
// only the frame call is timed. Arg: 0 egoflow, 1 stdio.
void BM_record_frame_paced(benchmark::State& state) {
  char tmpl[] = "/tmp/egoflow_bench_record_XXXXXX";
  const std::string dir = mkdtemp(tmpl);
  egoflow::CameraModel<double> cam;
  cam.width_px = cam.height_px = 480;
  cam.fx = cam.fy = 400;
  cam.cx = cam.cy = 240;
  cam.fps = 30;
  const std::size_t bytes = egoflow::InlineVectorLayout{480, 480, 16}.bytes_per_frame();
  const std::vector<std::uint8_t> records(bytes, 0x21);
  std::unique_ptr<egoflow::recorded::RecordingWriter> w;
  std::FILE *pts = nullptr, *vec = nullptr;
  if (state.range(0) == 0) {
    w = std::make_unique<egoflow::recorded::RecordingWriter>(dir + "/rec", cam);
  } else {
    pts = std::fopen((dir + "/frames.pts").c_str(), "wb");
    vec = std::fopen((dir + "/vectors.bin").c_str(), "wb");
  }
  double t = 0;
  std::size_t k = 0;
  auto next = std::chrono::steady_clock::now();
  for (auto _ : state) {
    next += std::chrono::milliseconds(1);
    std::this_thread::sleep_until(next);
    t += 1.0 / 30;
    const double s = seconds_of([&] {
      if (w) {
        w->frame(t, records.data());
      } else {
        std::fprintf(pts, "%.3f\n", t * 1e3);
        std::fwrite(records.data(), 1, bytes, vec);
        if (++k % 15 == 0) {
          std::fflush(pts);
          std::fflush(vec);
        }
      }
    });
    state.SetIterationTime(s);
  }
  if (w) w->close();
  if (pts) std::fclose(pts), std::fclose(vec);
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
