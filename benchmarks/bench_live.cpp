// The live loop's cost beyond the estimator: `egoflow live` with file stand-ins for the devices
// (three sensor threads, their queues, a CSV line per frame, optionally UDP and a recording)
// against `replay` of the same recording in the same process — the same pipeline and estimator,
// so the difference is what the live program adds per frame. Single precision, as on the Pi.
#include <benchmark/benchmark.h>
#include <sys/resource.h>

#include <atomic>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <string>

#include "egoflow/live/live.hpp"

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
  if (state.range(0) >= 2) c.record_dir = std::string(mkdtemp(tmpl)) + "/rec";
  egoflow::runtime::ReplayOptions ro;
  ro.single_precision = true;
  std::atomic<bool> stop{false};
  double live_s = 0, replay_s = 0;
  std::size_t frames = 0;
  for (auto _ : state) {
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
}  // namespace

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  benchmark::RunSpecifiedBenchmarks();
  rusage ru{};
  getrusage(RUSAGE_SELF, &ru);
  std::printf("peak_rss_kb=%ld (this process; `/usr/bin/time -v egoflow live` measures the tool)\n", ru.ru_maxrss);
  return 0;
}
