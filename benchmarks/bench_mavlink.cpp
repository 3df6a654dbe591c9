// The MAVLink sink's cost per frame interval (every message of a profile framed and handed to a
// link), against its peer in the same process: the estimate CSV row the live program also writes.
// And MAVLink 2 signing's cost per message, against the same message framed or parsed unsigned.
// Estimates are the bundled sample's, replayed once up front.
#include <benchmark/benchmark.h>

#include <vector>

#include "egoflow/mavlink/connection.hpp"
#include "egoflow/mavlink/signing.hpp"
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
  mavlink::ConnectionOptions co;
  if (state.range(1)) co.signing_key = mavlink::key_from_passphrase("bench");  // signed, timestamp not kept
  auto sink = mavlink::mavlink_sink(std::make_shared<mavlink::Connection>(std::make_unique<CountingLink>(&bytes), co), opt);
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
    ->ArgNames({"profile", "signed"})
    ->Args({int(mavlink::Profile::px4), 0})
    ->Args({int(mavlink::Profile::ardupilot), 0})
    ->Args({int(mavlink::Profile::all), 0})
    ->Args({int(mavlink::Profile::px4), 1})
    ->Args({int(mavlink::Profile::all), 1});

// One message framed: unsigned (the peer), and signed (SHA-256, Nettle): the signing's
// own cost per message is the difference. OPTICAL_FLOW_RAD, the px4 profile's largest per-frame message.
void BM_Frame(benchmark::State& state) {
  const bool sign = state.range(0) != 0;
  mavlink::FlowReport r = mavlink::make_report(estimates()[10], mavlink::SinkOptions{}.camera_R_body);
  const mavlink::Payload p = mavlink::pack_optical_flow_rad(r, 0);
  mavlink::Signer signer(mavlink::key_from_passphrase("bench"));
  std::uint8_t out[mavlink::kMaxFrame];
  std::uint64_t ts = mavlink::signing_clock_now();
  std::uint8_t seq = 0;
  for (auto _ : state) {
    const std::size_t n = sign ? mavlink::encode_v2_signed(out, seq++, 1, 191, mavlink::msg::optical_flow_rad, p, signer, 0, ++ts)
                               : mavlink::encode_v2(out, seq++, 1, 191, mavlink::msg::optical_flow_rad, p);
    benchmark::DoNotOptimize(n);
    benchmark::DoNotOptimize(out);
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_Frame)->Arg(0)->Arg(1);

// One message parsed: without a key (the peer), and with its signature checked.
void BM_Parse(benchmark::State& state) {
  const bool verify = state.range(0) != 0;
  mavlink::FlowReport r = mavlink::make_report(estimates()[10], mavlink::SinkOptions{}.camera_R_body);
  mavlink::Signer signer(mavlink::key_from_passphrase("bench"));
  std::uint8_t frame[mavlink::kMaxFrame];
  const std::size_t n = mavlink::encode_v2_signed(frame, 0, 1, 191, mavlink::msg::optical_flow_rad,
                                                  mavlink::pack_optical_flow_rad(r, 0), signer, 0, 1);
  mavlink::Parser parser;
  if (verify) parser.verify_with(&signer);
  std::size_t good = 0;
  for (auto _ : state)
    parser.feed(frame, n, [&](const mavlink::Packet& pk) { good += pk.signature != mavlink::Packet::Signature::bad; });
  if (good != std::size_t(state.iterations())) state.SkipWithError("a frame did not parse");
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_Parse)->Arg(0)->Arg(1);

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
