#pragma once
// One table from a URI (`scheme:rest`) to a source, with one set of error messages. Each backend
// (or the program that links it) adds its schemes; a scheme a build left out is added as missing,
// so its URI gets "this build has no … component" instead of "unknown".
//   motion    raspivid:VECTORS[:PTS]  camera:DEVICE  recording:DIR
//   gyro      i2c:BUS[:ADDRESS]  file:PATH        range  serial:PORT  pwm:CHIP:LINE[:TRIGGER]  file:PATH
//   attitude  file:PATH                           any    none (no source)
#include <functional>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "egoflow/pipeline/camera.hpp"
#include "egoflow/runtime/pipeline.hpp"

namespace egoflow::runtime {

/// What every source of one run shares.
struct OpenContext {
  double clock_origin_s = 0;  ///< the run's clock is CLOCK_MONOTONIC − this (devices stamp on it)
  bool realtime = false;      ///< file stand-ins deliver at their own times instead of on demand
  /// Monotonic time at which a stand-in plays its time t (realtime only).
  std::function<double(double)> wall_of = [](double t) { return t; };
  const CameraModel<double>* camera = nullptr;  ///< motion sources
  std::string record_dir;                       ///< a recording of this run goes here (empty: none)
};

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

  explicit SchemeTable(std::string kind) : kind_(std::move(kind)) {}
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
      if (!e.factory) throw SourceError(kind_ + " source '" + uri + "': " + e.missing);
      return e.factory(rest, ctx, hook);
    }
    throw SourceError(kind_ + " source '" + uri + "': expected " + expected());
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

/// Every kind of source a run opens. `recording_registry()` (recording_sources.hpp) has the
/// recording stand-ins; the live program adds the devices its build has.
struct SourceRegistry {
  SchemeTable<MotionSource, MotionFrame> motion{"motion"};
  SchemeTable<GyroStream, GyroSample> gyro{"gyro"};
  SchemeTable<RangeStream, RangeSample> range{"range"};
  SchemeTable<AttitudeStream, AttitudeSample> attitude{"attitude"};
};

}  // namespace egoflow::runtime
