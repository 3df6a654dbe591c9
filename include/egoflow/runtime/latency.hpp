#pragma once
// egoflow::runtime::LatencyHistogram — the distribution of a live run's latencies (a frame's capture
// to its estimate leaving the sinks) in fixed memory: an hour at 30 fps must not grow the process,
// so no sample is kept, only 0.1-ms bins up to 2 s and an overflow count.
#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <cstdint>

namespace egoflow::runtime {

struct LatencyStats {
  std::size_t count = 0;  ///< frames measured (0: not measured, e.g. an unpaced file stand-in)
  double median_s = 0, p99_s = 0, max_s = 0;
  std::size_t over_range = 0;  ///< latencies beyond the histogram's 2 s (in max_s, at 2 s in the quantiles)
};

class LatencyHistogram {
 public:
  static constexpr double kBin_s = 1e-4;
  static constexpr std::size_t kBins = 20000;  // 0 .. 2 s

  /// A negative latency (a clock that jumped, a timestamp from the future) counts in bin 0.
  void add(double latency_s) noexcept {
    if (!std::isfinite(latency_s)) return;
    ++count_;
    max_s_ = std::max(max_s_, latency_s);
    const double b = std::floor(std::max(0.0, latency_s) / kBin_s);
    if (b >= double(kBins)) {
      ++over_;
      return;
    }
    ++bins_[std::size_t(b)];
  }

  /// The q-quantile (0 < q ≤ 1) to the bin's upper edge: never an understatement by more than 0.1 ms.
  double quantile(double q) const noexcept {
    if (count_ == 0) return 0;
    const double rank = std::ceil(q * double(count_));
    std::size_t seen = 0;
    for (std::size_t i = 0; i < kBins; ++i) {
      seen += bins_[i];
      if (double(seen) >= rank) return double(i + 1) * kBin_s;
    }
    return double(kBins) * kBin_s;  // in the overflow
  }

  LatencyStats stats() const noexcept {
    LatencyStats s;
    s.count = count_;
    if (count_ == 0) return s;
    s.median_s = quantile(0.5);
    s.p99_s = quantile(0.99);
    s.max_s = max_s_;
    s.over_range = over_;
    return s;
  }

 private:
  std::array<std::uint32_t, kBins> bins_{};
  std::size_t count_ = 0, over_ = 0;
  double max_s_ = 0;
};

}  // namespace egoflow::runtime
