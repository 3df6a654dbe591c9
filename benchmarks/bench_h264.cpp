// Cost of the motion-vector export: decoding the bundled sample's video.h264 (480×480, 600 frames)
// with AV_CODEC_FLAG2_EXPORT_MVS and converting every partition to egoflow's field, against a
// plain decode of the same stream in the same process; and the whole replay from video.h264.
// Last line: export_overhead=<extraction time / plain decode time − 1>.
#include <benchmark/benchmark.h>

#include <cstdio>
#include <map>

#include "egoflow/ffmpeg/h264_vectors.hpp"
#include "egoflow/ffmpeg/replay_source.hpp"
#include "egoflow/runtime/recording_sources.hpp"

namespace {
const std::string kSample = EGOFLOW_SAMPLE_DIR;
std::map<std::string, double> g_ms_per_frame;

void run_decode(benchmark::State& state, bool vectors) {
  std::size_t frames = 0, mvs = 0;
  for (auto _ : state) {
    egoflow::ffmpeg::H264Options o;
    o.format = "h264";
    auto src = vectors ? std::make_unique<egoflow::ffmpeg::H264VectorSource>(kSample + "/video.h264", o)
                       : egoflow::ffmpeg::H264VectorSource::plain_decoder(kSample + "/video.h264", o);
    egoflow::ffmpeg::VectorFrame f;
    while (src->next(f)) ++frames, mvs += f.vectors.size();
  }
  state.counters["frames_per_s"] = benchmark::Counter(double(frames), benchmark::Counter::kIsRate);
  state.counters["vectors_per_frame"] = double(mvs) / double(frames);
}
void BM_decode_plain(benchmark::State& s) { run_decode(s, false); }
void BM_decode_with_vectors(benchmark::State& s) { run_decode(s, true); }
BENCHMARK(BM_decode_plain)->Unit(benchmark::kMillisecond)->MinTime(2.0);
BENCHMARK(BM_decode_with_vectors)->Unit(benchmark::kMillisecond)->MinTime(2.0);

void BM_replay_h264(benchmark::State& state) {
  egoflow::runtime::ReplayOptions opt;
  opt.source = "h264";
  opt.sources = egoflow::runtime::registry_with({egoflow::ffmpeg::add_sources});
  std::size_t frames = 0;
  for (auto _ : state) frames += egoflow::runtime::replay(kSample, opt, [](const egoflow::EgoMotionEstimate&) {}).frames;
  state.counters["frames_per_s"] = benchmark::Counter(double(frames), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_replay_h264)->Unit(benchmark::kMillisecond)->MinTime(2.0);

class Collect : public benchmark::ConsoleReporter {
 public:
  void ReportRuns(const std::vector<Run>& runs) override {
    for (const auto& r : runs) g_ms_per_frame[r.run_name.function_name] = r.GetAdjustedRealTime();
    ConsoleReporter::ReportRuns(runs);
  }
};
}  // namespace

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  Collect rep;
  benchmark::RunSpecifiedBenchmarks(&rep);
  const auto a = g_ms_per_frame.find("BM_decode_plain"), b = g_ms_per_frame.find("BM_decode_with_vectors");
  if (a != g_ms_per_frame.end() && b != g_ms_per_frame.end())
    std::printf("export_overhead=%.3f (plain %.1f ms, with vectors %.1f ms per 600 frames)\n", b->second / a->second - 1.0,
                a->second, b->second);
  return 0;
}
