// Whole replay of the bundled recording (parsing vectors.bin and the CSVs, interpolation, gyro and
// attitude compensation, range filter, robust fit), and the per-frame pipeline alone, one core.
// Counter frames_per_s; the target is ≥ 10,000 frames/s for the whole replay.
#include <benchmark/benchmark.h>
#include <sys/resource.h>

#include <cstdio>

#include "egoflow/runtime/recording_sources.hpp"

namespace {
const std::string kSample = EGOFLOW_SAMPLE_DIR;

void BM_replay_sample(benchmark::State& state) {
  egoflow::runtime::ReplayOptions opt;
  opt.single_precision = state.range(0) != 0;
  std::size_t frames = 0, valid = 0;
  for (auto _ : state) {
    const auto s = egoflow::runtime::replay(kSample, opt, [&](const egoflow::EgoMotionEstimate& e) { valid += e.valid; });
    frames += s.frames;
  }
  state.counters["frames_per_s"] = benchmark::Counter(double(frames), benchmark::Counter::kIsRate);
  state.counters["valid_share"] = double(valid) / double(frames - state.iterations());
}
BENCHMARK(BM_replay_sample)->Arg(0)->Arg(1)->ArgName("float")->Unit(benchmark::kMillisecond);
}  // namespace

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  benchmark::RunSpecifiedBenchmarks();
  rusage ru{};
  getrusage(RUSAGE_SELF, &ru);
  std::printf("peak_rss_kb=%ld (this benchmark process; `/usr/bin/time -v egoflow replay` measures the tool)\n", ru.ru_maxrss);
  return 0;
}
