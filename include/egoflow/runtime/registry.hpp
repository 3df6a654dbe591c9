#pragma once
// One table from a URI (`scheme:rest`) to a source, with one set of error messages. Each backend
// (or the program that links it) adds its schemes; a scheme a build left out is added as missing,
// so its URI gets "this build has no … component" instead of "unknown".
//   motion    vectors[:FILE]  h264[:FILE]  frames[:FILE] (a recording's own files without FILE)
//             i420[:FILE]  raspivid:VECTORS[:PTS]  rpicam:VIDEO:PTS  rpicam-yuv:FRAMES:PTS
//             camera:DEVICE  recording:DIR
//   gyro      i2c:BUS[:ADDRESS]  file:PATH        range  serial:PORT  pwm:CHIP:LINE[:TRIGGER]  file:PATH
//   attitude  file:PATH                           any    none (no source)
#include <functional>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "egoflow/core/geometry/camera.hpp"
#include "egoflow/runtime/source.hpp"

namespace egoflow::runtime {

/// What every source of one run shares.
struct OpenContext {
  double clock_origin_s = 0;  ///< the run's clock is CLOCK_MONOTONIC − this (devices stamp on it)
  bool realtime = false;      ///< file stand-ins deliver at their own times instead of on demand
  /// Monotonic time at which a stand-in plays its time t (realtime only).
  std::function<double(double)> wall_of = [](double t) { return t; };
  const CameraModel<double>* camera = nullptr;  ///< motion sources
  std::string record_dir;                       ///< a recording of this run goes here (empty: none)
  /// Frame-time streams counted from their writer's start (raspivid -pts, rpicam-vid --save-pts):
  /// the first frame at its arrival (egoflow.yaml motion.pts_clock: arrival). False: the times are
  /// on the sensors' clock already (pts_clock: sensors).
  bool pts_on_arrival = true;
  /// Raw frames' line stride in pixels (rpicam-vid --codec yuv420: libcamera's choice; 0: the width).
  int frame_stride_px = 0;
  /// A replay's recording: `vectors`, `h264` and `frames` without a FILE read its vectors.bin or
  /// video.h264, and every motion source takes its frame times from its frames.pts.
  std::string recording_dir;
  std::vector<double> frame_times_s;
};

/// The file `name` of the context's recording, for a motion source `scheme` given without a FILE.
inline std::string recording_file(const OpenContext& ctx, const std::string& scheme, const std::string& name) {
  if (ctx.recording_dir.empty())
    throw SourceError("motion source '" + scheme + "': no FILE given and no recording to take " + name + " from (" + scheme +
                      ":FILE)");
  return ctx.recording_dir + "/" + name;
}

/// scheme and rest of `scheme:rest` (no colon: the whole URI is the scheme).
inline std::pair<std::string, std::string> split_uri(const std::string& uri) {
  const auto c = uri.find(':');
  if (c == std::string::npos) return {uri, ""};
  return {uri.substr(0, c), uri.substr(c + 1)};
}

/// The sources of one kind ("motion", "gyro", ...): Product is MotionSource or SampleStream<T>.
/// Factories get the URI's rest, the context and a hook to call for each sample or frame as it
/// is delivered (recording), and throw SourceError (or the backend's own error) naming the URI.
template <class Product, class Delivered>
class SchemeTable {
 public:
  using Hook = std::function<void(const Delivered&)>;
  using Factory = std::function<std::unique_ptr<Product>(const std::string& rest, const OpenContext&, const Hook&)>;

  /// kind names the table in messages: "gyro" gives "gyro source 'x': …", with noun "" just "x".
  explicit SchemeTable(std::string kind, std::string noun = " source") : kind_(std::move(kind) + noun) {}
  /// usage: the URI's form for messages, e.g. "i2c:BUS[:ADDRESS]". A later add replaces.
  void add(const std::string& scheme, const std::string& usage, Factory f) { put({scheme, usage, std::move(f), {}}); }
  /// A scheme this build does not have, and why (e.g. "this build has no i2c component").
  void add_missing(const std::string& scheme, const std::string& usage, const std::string& why) { put({scheme, usage, {}, why}); }
  bool has(const std::string& scheme) const {
    for (const auto& e : entries_)
      if (e.scheme == scheme && e.factory) return true;
    return false;
  }
  /// "none" (or empty) gives null; an unknown scheme or a missing one throws SourceError.
  std::unique_ptr<Product> open(const std::string& uri, const OpenContext& ctx, const Hook& hook = {}) const {
    const auto [scheme, rest] = split_uri(uri);
    if (uri.empty() || uri == "none") return nullptr;
    for (const auto& e : entries_) {
      if (e.scheme != scheme) continue;
      if (!e.factory) throw SourceError(kind_ + " '" + uri + "': " + e.missing);
      return e.factory(rest, ctx, hook);
    }
    throw SourceError(kind_ + " '" + uri + "': expected " + expected());
  }
  /// The forms this table knows, for messages: "a, b or none".
  std::string expected() const {
    std::string s;
    for (const auto& e : entries_) s += (s.empty() ? "" : ", ") + e.usage;
    return s + (s.empty() ? "none" : " or none");
  }

 private:
  struct Entry {
    std::string scheme, usage;
    Factory factory;
    std::string missing;
  };
  void put(Entry e) {
    for (auto& x : entries_)
      if (x.scheme == e.scheme) {
        x = std::move(e);
        return;
      }
    entries_.push_back(std::move(e));
  }
  std::string kind_;
  std::vector<Entry> entries_;
};

/// Every kind of source a run opens: one registry for replay, live and Python. Each component adds
/// its schemes with its own add_sources(registry) (runtime::add_recording_stand_ins, ffmpeg::,
/// opencv::, the live program's devices); a program calls the ones it links, one line each.
struct SourceRegistry {
  SchemeTable<MotionSource, MotionFrame> motion{"motion"};
  SchemeTable<GyroStream, GyroSample> gyro{"gyro"};
  SchemeTable<RangeStream, RangeSample> range{"range"};
  SchemeTable<AttitudeStream, AttitudeSample> attitude{"attitude"};
};

}  // namespace egoflow::runtime
