// egoflow.yaml: sections of `key: value` settings, read with yaml-cpp; every key is checked against
// the ones known here, and every error names the file and line.
#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <map>
#include <vector>

#include "egoflow/core/constants.hpp"
#include "egoflow/live/live.hpp"
#include "egoflow/runtime/options.hpp"

namespace egoflow::live {

namespace {

using recorded::FormatError;

struct Value {
  YAML::Node node;
  std::size_t line = 0;
};

// A node's text: a scalar's as written (quotes removed by the parser), "" for a null.
std::string text_of(const YAML::Node& n) { return n.IsScalar() ? n.Scalar() : std::string(); }

class Reader {
 public:
  Reader(std::string path, std::map<std::string, Value> values) : path_(std::move(path)), v_(std::move(values)) {}
  bool has(const std::string& key) const { return v_.count(key) != 0; }
  std::string str(const std::string& key, const std::string& def) const {
    if (!has(key)) return def;
    const Value& v = v_.at(key);
    if (!v.node.IsScalar() && !v.node.IsNull()) throw error(v, key + ": expected a single value");
    return text_of(v.node);
  }
  double num(const std::string& key, double def) const {
    if (!has(key)) return def;
    const Value& v = v_.at(key);
    return number(v, key, text_of(v.node));
  }
  bool flag(const std::string& key, bool def) const {
    if (!has(key)) return def;
    const Value& v = v_.at(key);
    const std::string t = text_of(v.node);
    if (t == "true" || t == "yes" || t == "on") return true;
    if (t == "false" || t == "no" || t == "off") return false;
    throw error(v, key + ": expected true or false, found '" + t + "'");
  }
  /// A list of text values, or one value as a list of one.
  std::vector<std::string> strings(const std::string& key) const {
    if (!has(key)) return {};
    const Value& v = v_.at(key);
    if (v.node.IsScalar()) return {text_of(v.node)};
    if (!v.node.IsSequence()) throw error(v, key + ": expected a value or a list [a, b]");
    std::vector<std::string> out;
    for (const auto& x : v.node) {
      if (!x.IsScalar()) throw error(v, key + ": expected a list of single values");
      out.push_back(text_of(x));
    }
    return out;
  }
  std::vector<double> numbers(const std::string& key, std::size_t n) const {
    const Value& v = v_.at(key);
    if (!v.node.IsSequence()) throw error(v, key + ": expected [" + std::to_string(n) + " numbers]");
    std::vector<double> out;
    for (const auto& x : v.node) out.push_back(number(v, key, text_of(x)));
    if (out.size() != n)
      throw error(v, key + ": expected " + std::to_string(n) + " numbers, found " + std::to_string(out.size()));
    return out;
  }
  FormatError error(const Value& v, const std::string& what) const {
    return FormatError(path_ + ":" + std::to_string(v.line) + ": " + what);
  }
  const Value& at(const std::string& key) const { return v_.at(key); }

 private:
  double number(const Value& v, const std::string& key, const std::string& t) const {
    char* end = nullptr;
    const double d = std::strtod(t.c_str(), &end);
    if (t.empty() || *end || !std::isfinite(d)) throw error(v, key + ": expected a number, found '" + t + "'");
    return d;
  }
  std::string path_;
  std::map<std::string, Value> v_;
};

// The sections and their keys: the live program's own, and every estimator option of the table
// (runtime::estimator_options(): estimator.<name>) with its older keys (range.min_m, gyro.bias_dps).
const std::map<std::string, std::vector<std::string>>& known_keys() {
  static const std::map<std::string, std::vector<std::string>> k = [] {
    std::map<std::string, std::vector<std::string>> m{
        {"camera", {"calibration", "camera_R_body"}},
        {"motion", {"source", "realtime", "pts_clock", "stride_px"}},
        {"gyro", {"source", "rate_hz", "bandwidth_hz", "full_scale_dps", "calibrate_s"}},
        {"range", {"source"}},
        {"attitude", {"source"}},
        {"output",
         {"csv", "udp", "sinks", "status", "mavlink", "mavlink_profile", "mavlink_signing_key", "mavlink_signing_link_id",
          "mavlink_signing_timestamp_file"}},
        {"mavlink", {"autopilot_system_id", "autopilot_component_id"}},
        {"record", {"dir"}},
        {"estimator", {}},
    };
    for (const auto& o : runtime::estimator_options()) {
      if (o.replay_only) continue;
      m["estimator"].push_back(o.name);
      for (const auto& a : o.yaml_aliases) m[a.substr(0, a.find('.'))].push_back(a.substr(a.find('.') + 1));
    }
    return m;
  }();
  return k;
}

std::string join(const std::vector<std::string>& v) {
  std::string s;
  for (const auto& x : v) s += (s.empty() ? "" : ", ") + x;
  return s;
}

// The estimator's options (runtime::estimator_options()): each only where the file sets it, as
// estimator.<name> or an older key, checked by the table, applied in its order.
void estimator_options(const Reader& r, runtime::ReplayOptions& opt) {
  using runtime::OptionKind;
  std::vector<std::string> given;
  std::size_t last_line = 0;
  const Value* last = nullptr;
  for (const auto& o : runtime::estimator_options()) {
    if (o.replay_only) continue;
    std::vector<std::string> keys{"estimator." + o.name};
    keys.insert(keys.end(), o.yaml_aliases.begin(), o.yaml_aliases.end());
    std::string key;
    for (const auto& k : keys) {
      if (!r.has(k)) continue;
      if (!key.empty()) throw r.error(r.at(k), k + ": the same option as " + key + " (set one of them)");
      key = k;
    }
    if (key.empty()) continue;
    const std::string short_key = key.substr(key.find('.') + 1);
    runtime::OptionValue v;
    switch (o.kind) {
      case OptionKind::number:
        v.numbers = {r.num(key, 0)};
        break;
      case OptionKind::boolean:
        v.boolean = r.flag(key, false);
        break;
      case OptionKind::choice:
        v.text = r.str(key, "");
        break;
      case OptionKind::numbers:
        v.numbers = r.numbers(key, o.count);
        break;
    }
    const std::string bad = runtime::check_option(o, v);
    if (!bad.empty()) throw r.error(r.at(key), short_key + ": " + bad);
    o.apply(opt, v);
    given.push_back(o.name);
    if (r.at(key).line >= last_line) last_line = r.at(key).line, last = &r.at(key);
  }
  // A rule between options is reported at the last line that set one of them.
  const std::string bad = runtime::check_options(opt, given);
  if (!bad.empty()) throw last ? r.error(*last, bad) : FormatError(bad);
}

}  // namespace

LiveConfig read_config(const std::string& path) {
  YAML::Node root;
  try {
    root = YAML::LoadFile(path);
  } catch (const YAML::BadFile&) {
    throw FormatError(path + ": cannot open the configuration");
  } catch (const YAML::Exception& e) {
    throw FormatError(path + ":" + std::to_string(e.mark.line + 1) + ":" + std::to_string(e.mark.column + 1) +
                      ": expected YAML: 'section:' lines with indented 'key: value' settings (yaml-cpp: " + e.msg + ")");
  }
  auto line_of = [](const YAML::Node& n) { return std::to_string(n.Mark().line + 1); };
  if (root.IsNull()) root = YAML::Node(YAML::NodeType::Map);  // an empty file: every default
  if (!root.IsMap())
    throw FormatError(path + ":" + line_of(root) + ": expected 'key: value' or 'section:', found '" + text_of(root) + "'");
  std::vector<std::string> sections;
  for (const auto& [name, keys] : known_keys()) sections.push_back(name);
  std::map<std::string, Value> values;
  for (const auto& sec : root) {
    const std::string name = sec.first.Scalar();
    const std::string at = path + ":" + line_of(sec.first) + ": ";
    const bool known = known_keys().count(name) != 0;
    if (sec.second.IsScalar()) {
      // A key at the top level: one that belongs in a section, or a section without its keys.
      if (known) throw FormatError(at + "'" + name + "' must be a section (its keys indented below it)");
      bool in_some = false;
      for (const auto& [s2, keys] : known_keys()) in_some = in_some || std::find(keys.begin(), keys.end(), name) != keys.end();
      if (in_some) throw FormatError(at + "'" + name + "' outside a section");
    }
    if (!known) throw FormatError(at + "unknown section '" + name + "' (sections: " + join(sections) + ")");
    if (sec.second.IsNull()) continue;
    if (!sec.second.IsMap()) throw FormatError(at + "'" + name + "' must be a section (its keys indented below it)");
    const auto& keys = known_keys().at(name);
    for (const auto& kv : sec.second) {
      const std::string key = kv.first.Scalar();
      if (std::find(keys.begin(), keys.end(), key) == keys.end())
        throw FormatError(path + ":" + line_of(kv.first) + ": unknown key '" + key + "' in section " + name +
                          " (keys: " + join(keys) + ")");
      values[name + "." + key] = Value{kv.second, std::size_t(kv.first.Mark().line + 1)};
    }
  }
  const Reader r(path, values);
  LiveConfig c;
  c.camera_path = r.str("camera.calibration", "");
  c.motion = r.str("motion.source", c.motion);
  c.realtime = r.flag("motion.realtime", false);
  const std::string pc = r.str("motion.pts_clock", "arrival");
  if (pc != "arrival" && pc != "sensors")
    throw r.error(r.at("motion.pts_clock"), "pts_clock: expected arrival or sensors, found '" + pc + "'");
  c.pts_on_arrival = pc == "arrival";
  if (r.has("motion.stride_px")) {
    const double st = r.num("motion.stride_px", 0);
    if (!(st >= 0 && st == std::floor(st) && st < 65536))
      throw r.error(r.at("motion.stride_px"),
                    "stride_px: expected a whole number of pixels (0: the width), found '" + r.str("motion.stride_px", "") + "'");
    c.frame_stride_px = int(st);
  }
  c.gyro.source = r.str("gyro.source", c.gyro.source);
  c.gyro.rate_hz = r.num("gyro.rate_hz", c.gyro.rate_hz);
  c.gyro.bandwidth_hz = r.num("gyro.bandwidth_hz", c.gyro.bandwidth_hz);
  c.gyro.full_scale_dps = int(r.num("gyro.full_scale_dps", c.gyro.full_scale_dps));
  c.gyro.calibrate_s = r.num("gyro.calibrate_s", 0);
  // A rotation given as 9 numbers, row by row.
  auto rotation = [&](const std::string& key, Eigen::Matrix3d& R) {
    if (!r.has(key)) return;
    const auto m = r.numbers(key, 9);
    R << m[0], m[1], m[2], m[3], m[4], m[5], m[6], m[7], m[8];
    if ((R * R.transpose() - Eigen::Matrix3d::Identity()).norm() > 1e-6 || R.determinant() < 0)
      throw r.error(r.at(key), key.substr(key.find('.') + 1) + ": expected a rotation matrix (orthonormal, determinant +1)");
  };
  rotation("camera.camera_R_body", c.camera_R_body);
  c.range = r.str("range.source", c.range);
  c.attitude = r.str("attitude.source", c.attitude);
  c.csv = r.str("output.csv", c.csv);
  c.udp = r.str("output.udp", c.udp);
  c.sinks = r.strings("output.sinks");
  c.status = r.str("output.status", c.status);
  c.mavlink = r.str("output.mavlink", c.mavlink);
  c.mavlink_profile = r.str("output.mavlink_profile", c.mavlink_profile);
  if (c.mavlink_profile != "px4" && c.mavlink_profile != "ardupilot" && c.mavlink_profile != "all")
    throw r.error(r.at("output.mavlink_profile"),
                  "mavlink_profile: expected px4, ardupilot or all, found '" + c.mavlink_profile + "'");
  c.mavlink_signing_key = r.str("output.mavlink_signing_key", "");
  if (c.mavlink_signing_key == "none") c.mavlink_signing_key.clear();
  c.mavlink_signing_timestamp_file = r.str("output.mavlink_signing_timestamp_file", "");
  // A MAVLink id: a whole number in [lo, 255].
  auto id = [&](const std::string& key, int lo, int fallback) {
    if (!r.has(key)) return fallback;
    const double v = r.num(key, 0);
    if (!(v >= lo && v <= 255 && v == std::floor(v)))
      throw r.error(r.at(key), key.substr(key.find('.') + 1) + ": expected a whole number from " + std::to_string(lo) +
                                   " to 255, found '" + r.str(key, "") + "'");
    return int(v);
  };
  c.mavlink_signing_link_id = id("output.mavlink_signing_link_id", 0, 0);
  c.autopilot_system_id = id("mavlink.autopilot_system_id", 1, -1);
  c.autopilot_component_id = id("mavlink.autopilot_component_id", 1, 1);
  if (c.status != "auto" && c.status != "on" && c.status != "off")
    throw r.error(r.at("output.status"), "status: expected auto, on or off, found '" + c.status + "'");
  c.record_dir = r.str("record.dir", "");
  if (c.record_dir == "none") c.record_dir.clear();
  estimator_options(r, c.pipeline);
  return c;
}

}  // namespace egoflow::live
