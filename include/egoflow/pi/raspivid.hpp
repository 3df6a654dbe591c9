#pragma once
// egoflow::pi — the Pi encoder's motion vectors live, from `raspivid -x VECTORS -pts PTS`
// written into pipes or FIFOs (legacy Raspberry Pi OS, the firmware camera stack):
//
//   mkfifo /run/egoflow/vectors /run/egoflow/pts
//   raspivid -t 0 -w 480 -h 480 -fps 30 -o /dev/null -x /run/egoflow/vectors -pts /run/egoflow/pts &
//
// The vectors arrive in the layout of vectors.bin ((mbx+1)·mby records of {int8 x, int8 y,
// uint16 sad} per frame); the times in the -pts format. As in the recording format, the first
// frame has no vectors and block k belongs to frame k + 1. Without a pts stream, frames are
// stamped when their vectors arrive (CLOCK_MONOTONIC).
//
// MMAL directly (/opt/vc) is not built: its headers are not on Debian 12 or Raspberry Pi OS
// bookworm, where the camera goes through libcamera and the live path is an H.264 stream.
#include <memory>
#include <string>

#include "egoflow/core/geometry/camera.hpp"
#include "egoflow/runtime/source.hpp"

namespace egoflow::pi {

struct RaspividOptions {
  std::string vectors_path;   ///< FIFO, pipe, "-" (stdin) or file
  std::string pts_path;       ///< empty: stamp on arrival
  double clock_origin_s = 0;  ///< subtracted from arrival times (CLOCK_MONOTONIC)
  double pts_offset_s = 0;    ///< added to -pts times
  /// raspivid counts -pts from its own start: put the first frame at its arrival on the
  /// monotonic clock (off when the pts already share the sensors' clock, e.g. file stand-ins).
  bool align_pts_to_arrival = true;
};

/// Throws runtime::SourceError naming a path that cannot be opened.
std::unique_ptr<runtime::MotionSource> open_raspivid(const RaspividOptions& opt, const CameraModel<double>& cam);

}  // namespace egoflow::pi
