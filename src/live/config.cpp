// egoflow.yaml: a two-level subset of YAML (sections of `key: value` scalars, `#` comments).
// Written here rather than taken from a YAML library: none is among the project's dependencies,
// OpenCV's FileStorage would map OpenCV into the sensor process, and the subset needs no more.
#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <map>
#include <sstream>
#include <vector>

#include "egoflow/live/live.hpp"

namespace egoflow::live {

namespace {

using recorded::FormatError;

std::string trim(const std::string& s) {
  const auto a = s.find_first_not_of(" \t\r");
  if (a == std::string::npos) return "";
  const auto b = s.find_last_not_of(" \t\r");
  return s.substr(a, b - a + 1);
}

struct Value {
  std::string text;
  std::size_t line = 0;
};

class Reader {
 public:
  Reader(std::string path, std::map<std::string, Value> values) : path_(std::move(path)), v_(std::move(values)) {}
  bool has(const std::string& key) const { return v_.count(key) != 0; }
  std::string str(const std::string& key, const std::string& def) const { return has(key) ? v_.at(key).text : def; }
  double num(const std::string& key, double def) const {
    if (!has(key)) return def;
    const Value& v = v_.at(key);
    char* end = nullptr;
    const double d = std::strtod(v.text.c_str(), &end);
    if (v.text.empty() || *end || !std::isfinite(d)) throw error(v, key + ": expected a number, found '" + v.text + "'");
    return d;
  }
  bool flag(const std::string& key, bool def) const {
    if (!has(key)) return def;
    const Value& v = v_.at(key);
    if (v.text == "true" || v.text == "yes" || v.text == "on") return true;
    if (v.text == "false" || v.text == "no" || v.text == "off") return false;
    throw error(v, key + ": expected true or false, found '" + v.text + "'");
  }
  std::vector<double> numbers(const std::string& key, std::size_t n) const {
    const Value& v = v_.at(key);
    std::string body = v.text;
    if (body.size() < 2 || body.front() != '[' || body.back() != ']')
      throw error(v, key + ": expected [" + std::to_string(n) + " numbers]");
    std::stringstream ss(body.substr(1, body.size() - 2));
    std::vector<double> out;
    std::string tok;
    while (std::getline(ss, tok, ',')) {
      tok = trim(tok);
      char* end = nullptr;
      const double d = std::strtod(tok.c_str(), &end);
      if (tok.empty() || *end || !std::isfinite(d)) throw error(v, key + ": expected a number, found '" + tok + "'");
      out.push_back(d);
    }
    if (out.size() != n)
      throw error(v, key + ": expected " + std::to_string(n) + " numbers, found " + std::to_string(out.size()));
    return out;
  }
  FormatError error(const Value& v, const std::string& what) const {
    return FormatError(path_ + ":" + std::to_string(v.line) + ": " + what);
  }
  const Value& at(const std::string& key) const { return v_.at(key); }

 private:
  std::string path_;
  std::map<std::string, Value> v_;
};

const std::map<std::string, std::vector<std::string>>& known_keys() {
  static const std::map<std::string, std::vector<std::string>> k{
      {"camera", {"calibration", "camera_R_body"}},
      {"motion", {"source", "realtime", "pts_clock"}},
      {"gyro", {"source", "rate_hz", "bandwidth_hz", "full_scale_dps", "calibrate_s", "camera_R_gyro", "time_offset_s"}},
      {"range", {"source", "min_m", "max_m"}},
      {"attitude", {"source"}},
      {"output", {"csv", "udp", "status", "mavlink", "mavlink_profile"}},
      {"record", {"dir"}},
      {"estimator", {"model", "fixed_height_m", "float"}},
  };
  return k;
}

std::string join(const std::vector<std::string>& v) {
  std::string s;
  for (const auto& x : v) s += (s.empty() ? "" : ", ") + x;
  return s;
}

}  // namespace

LiveConfig read_config(const std::string& path) {
  std::FILE* f = std::fopen(path.c_str(), "rb");
  if (!f) throw FormatError(path + ": cannot open the configuration");
  std::map<std::string, Value> values;
  std::string line, section;
  std::size_t n = 0;
  try {
    while (recorded::read_line(f, line)) {
      ++n;
      const auto hash = line.find('#');
      const std::string body = hash == std::string::npos ? line : line.substr(0, hash);
      const std::string t = trim(body);
      if (t.empty() || t == "---") continue;
      const auto colon = t.find(':');
      if (colon == std::string::npos)
        throw FormatError(path + ":" + std::to_string(n) + ": expected 'key: value' or 'section:', found '" + t + "'");
      const std::string key = trim(t.substr(0, colon)), value = trim(t.substr(colon + 1));
      const bool indented = body[0] == ' ' || body[0] == '\t';
      if (!indented) {
        if (!value.empty())
          throw FormatError(path + ":" + std::to_string(n) + ": '" + key + "' must be a section (its keys indented below it)");
        std::vector<std::string> sections;
        for (const auto& [s, keys] : known_keys()) sections.push_back(s);
        if (!known_keys().count(key))
          throw FormatError(path + ":" + std::to_string(n) + ": unknown section '" + key + "' (sections: " + join(sections) +
                            ")");
        section = key;
        continue;
      }
      if (section.empty()) throw FormatError(path + ":" + std::to_string(n) + ": '" + key + "' outside a section");
      const auto& keys = known_keys().at(section);
      if (std::find(keys.begin(), keys.end(), key) == keys.end())
        throw FormatError(path + ":" + std::to_string(n) + ": unknown key '" + key + "' in section " + section +
                          " (keys: " + join(keys) + ")");
      std::string v = value;
      if (v.size() >= 2 && (v.front() == '"' || v.front() == '\'') && v.back() == v.front()) v = v.substr(1, v.size() - 2);
      values[section + "." + key] = Value{v, n};
    }
  } catch (...) {
    std::fclose(f);
    throw;
  }
  std::fclose(f);
  const Reader r(path, values);
  LiveConfig c;
  c.camera_path = r.str("camera.calibration", "");
  c.motion = r.str("motion.source", c.motion);
  c.realtime = r.flag("motion.realtime", false);
  const std::string pc = r.str("motion.pts_clock", "arrival");
  if (pc != "arrival" && pc != "sensors")
    throw r.error(r.at("motion.pts_clock"), "pts_clock: expected arrival or sensors, found '" + pc + "'");
  c.pts_on_arrival = pc == "arrival";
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
  rotation("gyro.camera_R_gyro", c.pipeline.estimator.camera_R_gyro);
  rotation("camera.camera_R_body", c.camera_R_body);
  c.pipeline.estimator.gyro_time_offset_s = r.num("gyro.time_offset_s", 0);
  c.range = r.str("range.source", c.range);
  // The range sensor's limits (defaults: the HRLV-EZ4's 0.30 m and 5.00 m = no echo).
  RangeOptions& ro = c.pipeline.estimator.range;
  ro.min_range_m = r.num("range.min_m", ro.min_range_m);
  ro.max_range_m = r.num("range.max_m", ro.max_range_m);
  if (!(ro.min_range_m >= 0 && ro.max_range_m > ro.min_range_m))
    throw r.error(r.has("range.max_m") ? r.at("range.max_m") : r.at("range.min_m"),
                  "range limits: expected 0 <= min_m < max_m, found " + std::to_string(ro.min_range_m) + " and " +
                      std::to_string(ro.max_range_m));
  c.attitude = r.str("attitude.source", c.attitude);
  c.csv = r.str("output.csv", c.csv);
  c.udp = r.str("output.udp", c.udp);
  c.status = r.str("output.status", c.status);
  c.mavlink = r.str("output.mavlink", c.mavlink);
  c.mavlink_profile = r.str("output.mavlink_profile", c.mavlink_profile);
  if (c.mavlink_profile != "px4" && c.mavlink_profile != "ardupilot" && c.mavlink_profile != "all")
    throw r.error(r.at("output.mavlink_profile"),
                  "mavlink_profile: expected px4, ardupilot or all, found '" + c.mavlink_profile + "'");
  if (c.status != "auto" && c.status != "on" && c.status != "off")
    throw r.error(r.at("output.status"), "status: expected auto, on or off, found '" + c.status + "'");
  c.record_dir = r.str("record.dir", "");
  if (c.record_dir == "none") c.record_dir.clear();
  const std::string model = r.str("estimator.model", "se2");
  if (model != "se2" && model != "similarity")
    throw r.error(r.at("estimator.model"), "model: expected se2 or similarity, found '" + model + "'");
  c.pipeline.estimator.model = model == "similarity" ? MotionModel::similarity : MotionModel::se2;
  c.pipeline.fixed_height_m = r.num("estimator.fixed_height_m", 0);
  c.pipeline.single_precision = r.flag("estimator.float", false);
  return c;
}

}  // namespace egoflow::live
