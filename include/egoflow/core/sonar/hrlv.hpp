#pragma once
// The MaxBotix HRLV-MaxSonar-EZ4 (MB1043) range finder's outputs, decoded (no I/O): the serial
// line `R####\r` (range in mm, 9600 8N1) and the pulse width (1 µs per mm). The part reports
// 300 mm for anything closer and 5000 mm when no target is detected; readings carry a status.
#include <cstddef>

#include "egoflow/core/sensors/samples.hpp"

namespace egoflow::sonar {

constexpr int kHrlvMinMm = 300;   ///< closer targets read 300
constexpr int kHrlvMaxMm = 5000;  ///< "no target"
constexpr double kHrlvPulseUsPerMm = 1.0;

/// Status of a range in mm as the HRLV reports it.
constexpr RangeStatus classify_hrlv_mm(int mm) noexcept {
  if (mm < 0 || mm > 9999) return RangeStatus::garbled;
  if (mm >= kHrlvMaxMm) return RangeStatus::no_echo;
  if (mm <= kHrlvMinMm) return RangeStatus::below_minimum;
  return RangeStatus::good;
}

/// Decodes one serial line without its terminating '\r': exactly 'R' and four digits. Anything
/// else is garbled (range_m is then 0).
constexpr RangeStatus parse_hrlv_line(const char* s, std::size_t n, double& range_m) noexcept {
  range_m = 0;
  if (n != 5 || s[0] != 'R') return RangeStatus::garbled;
  int mm = 0;
  for (std::size_t i = 1; i < 5; ++i) {
    if (s[i] < '0' || s[i] > '9') return RangeStatus::garbled;
    mm = mm * 10 + (s[i] - '0');
  }
  range_m = mm / 1000.0;
  return classify_hrlv_mm(mm);
}

}  // namespace egoflow::sonar
