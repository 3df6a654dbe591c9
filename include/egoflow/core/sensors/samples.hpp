#pragma once
// What the sensors deliver, each with its time on the clock the camera frames use (seconds) and,
// where a reading can be something other than a measurement, its status.
#include <Eigen/Core>
#include <cmath>
#include <cstdint>

namespace egoflow {

struct GyroSample {
  double t_s = 0;
  Eigen::Vector3d rate_rps = Eigen::Vector3d::Zero();  ///< in the gyro's frame
};

/// Range reading status (ArduPilot style: a reading is never just a number).
enum class RangeStatus : std::uint8_t { good, no_echo, below_minimum, timeout, garbled, not_finite };

constexpr const char* to_string(RangeStatus s) noexcept {
  switch (s) {
    case RangeStatus::good:
      return "good";
    case RangeStatus::no_echo:
      return "no_echo";
    case RangeStatus::below_minimum:
      return "below_minimum";
    case RangeStatus::timeout:
      return "timeout";
    case RangeStatus::garbled:
      return "garbled";
    case RangeStatus::not_finite:
      return "not_finite";
  }
  return "unknown";
}

struct RangeSample {
  double t_s = 0;
  double range_m = 0;  ///< along the optical axis
  RangeStatus status = RangeStatus::good;
};

struct AttitudeSample {
  double t_s = 0;
  double roll_rad = 0;
  double pitch_rad = 0;
};

/// A sample that can be used at all: a finite time and finite values.
inline bool is_finite(const GyroSample& s) noexcept { return std::isfinite(s.t_s) && s.rate_rps.allFinite(); }
inline bool is_finite(const AttitudeSample& s) noexcept {
  return std::isfinite(s.t_s) && std::isfinite(s.roll_rad) && std::isfinite(s.pitch_rad);
}

}  // namespace egoflow
