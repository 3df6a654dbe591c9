// The MAVLink sink's cost per frame interval (every message of a profile framed and handed to a
// link), against its peer in the same process: the estimate CSV row the live program also writes.
// Estimates are the bundled sample's, replayed once up front.
#include <benchmark/benchmark.h>

#include <vector>

#include "egoflow/mavlink/sink.hpp"
#include "egoflow/runtime/estimate_csv.hpp"
#include "egoflow/runtime/recording_sources.hpp"

using namespace egoflow;

namespace {

const std::vector<EgoMotionEstimate>& estimates() {
  static const std::vector<EgoMotionEstimate> e = [] {
    std::vector<EgoMotionEstimate> v;
    const runtime::ReplayOptions opt;
    runtime::replay(EGOFLOW_SAMPLE_DIR, opt, [&](const EgoMotionEstimate& x) { v.push_back(x); });
    return v;
  }();
  return e;
}

// A link that only counts (no system call: the sink's own work).
struct CountingLink final : mavlink::Link {
  std::size_t* bytes;
  explicit CountingLink(std::size_t* b) : bytes(b) {}
  bool send(const std::uint8_t*, std::size_t n) override {
    *bytes += n;
    return true;
  }
  std::size_t receive(std::uint8_t*, std::size_t, mavlink::Address&) override { return 0; }
};

void BM_MavlinkSink(benchmark::State& state) {
  const auto& est = estimates();
  std::size_t bytes = 0;
  mavlink::SinkOptions opt;
  opt.profile = mavlink::Profile(state.range(0));
  auto sink = mavlink::mavlink_sink(std::make_unique<CountingLink>(&bytes), opt);
  std::size_t k = 0;
  for (auto _ : state) {
    sink->write(est[k]);
    k = (k + 1) % est.size();
  }
  state.SetItemsProcessed(state.iterations());
  // Bytes per second at 30 fps (heartbeats included).
  state.counters["bytes_per_s_at_30fps"] = double(bytes) / double(state.iterations()) * 30.0;
}
BENCHMARK(BM_MavlinkSink)
    ->Arg(int(mavlink::Profile::px4))
    ->Arg(int(mavlink::Profile::ardupilot))
    ->Arg(int(mavlink::Profile::all));

void BM_CsvRow(benchmark::State& state) {
  const auto& est = estimates();
  char row[512];
  std::size_t k = 0, n = 0;
  for (auto _ : state) {
    n += runtime::format_estimate_row(row, sizeof row, est[k]);
    benchmark::DoNotOptimize(row);
    k = (k + 1) % est.size();
  }
  state.SetItemsProcessed(state.iterations());
  benchmark::DoNotOptimize(n);
}
BENCHMARK(BM_CsvRow);

}  // namespace

BENCHMARK_MAIN();
