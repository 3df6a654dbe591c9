#pragma once
// Where estimates go: one interface, one file per kind, one registry of URI schemes. A sink gets
// every estimate in order; it must not block the pipeline (a UDP peer that is away costs a counted
// error, not a stall).
//   csv:PATH | csv:- | stdout     the estimate CSV (header, one flushed row per frame pair)
//   udp:HOST:PORT                 one datagram per frame pair: the CSV row
//   mavlink                       the MAVLink messages on the run's link (added by the program that
//                                 opened the link: mavlink/sink.hpp)
// The Python module's arrays are a sink too. A new sink: its file with an add_…(SinkRegistry&),
// and that call where the program builds its registry (standard_sinks, or its own).
#include <cstddef>
#include <memory>
#include <string>
#include <vector>

#include "egoflow/core/pipeline/estimate.hpp"
#include "egoflow/runtime/registry.hpp"

namespace egoflow::runtime {

class Sink {
 public:
  virtual ~Sink() = default;
  virtual void write(const EgoMotionEstimate& e) = 0;
  /// Everything written is in place when it returns (files closed or flushed).
  virtual void close() {}
  /// Estimates that could not be delivered (a refused datagram, a full disk).
  virtual std::size_t errors() const { return 0; }
};

/// The estimate CSV into a file ("-" or "stdout": standard output); throws SourceError naming the
/// path if it cannot be created. flush_each: every row leaves at once (live) instead of buffered.
std::unique_ptr<Sink> csv_sink(const std::string& path, bool flush_each);
/// The CSV row as a UDP datagram to HOST:PORT (IPv4, IPv6 or a name); throws SourceError naming
/// the address when it does not resolve.
std::unique_ptr<Sink> udp_sink(const std::string& host_port);
/// A sink from its URI (list above; "none": null). Throws SourceError with the expected forms.
std::unique_ptr<Sink> open_sink(const std::string& uri, bool flush_each = true);

/// The sinks by URI scheme (SchemeTable: "none" gives null, an unknown scheme lists the forms).
struct SinkRegistry {
  SchemeTable<Sink, EgoMotionEstimate> outputs{"output", ""};
};
/// csv:, stdout (and csv:-), udp:. flush_each: every CSV row leaves at once (live).
void add_standard_sinks(SinkRegistry& registry, bool flush_each);

/// Several sinks as one, in the order added.
class SinkSet final : public Sink {
 public:
  void add(std::unique_ptr<Sink> s) {
    if (s) sinks_.push_back(std::move(s));
  }
  bool empty() const noexcept { return sinks_.empty(); }
  void write(const EgoMotionEstimate& e) override {
    for (auto& s : sinks_) s->write(e);
  }
  void close() override {
    for (auto& s : sinks_) s->close();
  }
  std::size_t errors() const override {
    std::size_t n = 0;
    for (const auto& s : sinks_) n += s->errors();
    return n;
  }

 private:
  std::vector<std::unique_ptr<Sink>> sinks_;
};

/// Every sink of a run, opened by URI in the order given (live and replay alike).
inline SinkSet open_sinks(const SinkRegistry& registry, const std::vector<std::string>& uris, const OpenContext& ctx = {}) {
  SinkSet set;
  for (const auto& uri : uris) set.add(registry.outputs.open(uri, ctx));
  return set;
}

}  // namespace egoflow::runtime
