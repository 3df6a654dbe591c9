#pragma once
// CLOCK_MONOTONIC in seconds: the clock every live source stamps with (V4L2 buffer timestamps,
// libgpiod edge events, the drivers' read times), so their samples can be compared.
#include <time.h>

namespace egoflow {

inline double monotonic_s() noexcept {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return double(ts.tv_sec) + 1e-9 * double(ts.tv_nsec);
}

}  // namespace egoflow
