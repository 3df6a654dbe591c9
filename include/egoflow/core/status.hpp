#pragma once
// Status codes shared by the core. The core never throws: every fallible call returns one of these
// next to its statistics (STYLE.md point 4).
#include <cstdint>

namespace egoflow {

enum class Status : std::uint8_t {
  ok = 0,
  // robust fit
  too_few_vectors,      ///< fewer usable vectors than the minimal sample
  degenerate,           ///< usable vectors, but all at one point (no rotation observable)
  no_consensus,         ///< no model reached the minimum inlier count
  non_finite_input,     ///< a vector flagged valid holds NaN or infinity
  workspace_too_small,  ///< the caller's workspace was sized for a smaller field
  // pipeline
  first_frame,          ///< no previous frame yet: nothing to estimate
  dropped_frame,        ///< frame interval spans missing frames; bridged by the gyro
  bad_time,             ///< frame time not after the previous one
  no_gyro,              ///< no gyro configured: rotation uncompensated
  stale_gyro,           ///< gyro samples do not cover the frame interval
  no_range,             ///< no usable range reading has ever arrived
  range_stale,          ///< last good range older than the allowed age
  range_out_of_bounds,  ///< range outside the sensor limits
  intra_frame,          ///< the frame was coded intra: no motion vectors
  refused_reference,    ///< vectors refer to a frame other than the previous one (B-frames)
  // frame sources
  bad_frame,  ///< image empty, not 8-bit grey or not the configured size; or decoded with errors (concealed)
};

constexpr const char* to_string(Status s) noexcept {
  switch (s) {
    case Status::ok:
      return "ok";
    case Status::too_few_vectors:
      return "too_few_vectors";
    case Status::degenerate:
      return "degenerate";
    case Status::no_consensus:
      return "no_consensus";
    case Status::non_finite_input:
      return "non_finite_input";
    case Status::workspace_too_small:
      return "workspace_too_small";
    case Status::first_frame:
      return "first_frame";
    case Status::dropped_frame:
      return "dropped_frame";
    case Status::bad_time:
      return "bad_time";
    case Status::no_gyro:
      return "no_gyro";
    case Status::stale_gyro:
      return "stale_gyro";
    case Status::no_range:
      return "no_range";
    case Status::range_stale:
      return "range_stale";
    case Status::range_out_of_bounds:
      return "range_out_of_bounds";
    case Status::intra_frame:
      return "intra_frame";
    case Status::refused_reference:
      return "refused_reference";
    case Status::bad_frame:
      return "bad_frame";
  }
  return "unknown";
}

}  // namespace egoflow
