#include "egoflow/runtime/options.hpp"

#include <Eigen/Core>
#include <algorithm>
#include <cstdio>

#include "egoflow/core/constants.hpp"

namespace egoflow::runtime {

namespace {

OptionValue num(double v) { return OptionValue{{v}, false, {}}; }
OptionValue flag(bool b) { return OptionValue{{}, b, {}}; }
OptionValue text(std::string t) { return OptionValue{{}, false, std::move(t)}; }

EstimatorOption number(std::string name, std::string unit, std::string help, double min, bool min_exclusive,
                       void (*apply)(ReplayOptions&, const OptionValue&), OptionValue (*get)(const ReplayOptions&)) {
  EstimatorOption o;
  o.name = std::move(name);
  o.kind = OptionKind::number;
  o.unit = std::move(unit);
  o.help = std::move(help);
  o.min = min;
  o.min_exclusive = min_exclusive;
  o.apply = apply;
  o.get = get;
  return o;
}

EstimatorOption boolean(std::string name, std::string help, void (*apply)(ReplayOptions&, const OptionValue&),
                        OptionValue (*get)(const ReplayOptions&)) {
  EstimatorOption o;
  o.name = std::move(name);
  o.kind = OptionKind::boolean;
  o.help = std::move(help);
  o.apply = apply;
  o.get = get;
  return o;
}

std::string rotation_matrix(const OptionValue& v) {
  Eigen::Matrix3d R;
  R << v.numbers[0], v.numbers[1], v.numbers[2], v.numbers[3], v.numbers[4], v.numbers[5], v.numbers[6], v.numbers[7],
      v.numbers[8];
  if ((R * R.transpose() - Eigen::Matrix3d::Identity()).norm() > 1e-6 || R.determinant() < 0)
    return "expected a rotation matrix (orthonormal, determinant +1)";
  return {};
}

std::vector<EstimatorOption> make_table() {
  std::vector<EstimatorOption> t;
  {
    EstimatorOption o;
    o.name = "model";
    o.kind = OptionKind::choice;
    o.help =
        "Motion model: se2 (the scale from the range) or similarity (the scale fitted: the vertical velocity from the field)";
    o.choices = {"se2", "similarity"};
    o.apply = [](ReplayOptions& r, const OptionValue& v) {
      r.estimator.model = v.text == "similarity" ? MotionModel::similarity : MotionModel::se2;
    };
    o.get = [](const ReplayOptions& r) { return text(r.estimator.model == MotionModel::similarity ? "similarity" : "se2"); };
    t.push_back(o);
  }
  t.push_back(boolean(
      "single_precision", "Run the core in single precision (as on the Pi)",
      [](ReplayOptions& r, const OptionValue& v) { r.single_precision = v.boolean; },
      [](const ReplayOptions& r) { return flag(r.single_precision); }));
  t.back().flag_aliases = {"--float"};
  t.back().yaml_aliases = {"estimator.float"};
  t.push_back(number(
      "fixed_height_m", "m", "A fixed height instead of the range sensor's (no range.csv needed); 0: the range sensor's", 0,
      false, [](ReplayOptions& r, const OptionValue& v) { r.estimator.fixed_height_m = v.numbers[0]; },
      [](const ReplayOptions& r) { return num(r.estimator.fixed_height_m); }));
  t.back().flag_aliases = {"--height"};
  t.push_back(number(
      "range_min_m", "m", "The range sensor's minimum: shorter readings are not heights (HRLV-EZ4: 0.30)", 0, false,
      [](ReplayOptions& r, const OptionValue& v) { r.estimator.range.min_range_m = v.numbers[0]; },
      [](const ReplayOptions& r) { return num(r.estimator.range.min_range_m); }));
  t.back().flag_aliases = {"--range-min"};
  t.back().yaml_aliases = {"range.min_m"};
  t.push_back(number(
      "range_max_m", "m", "The range sensor's maximum: readings at or beyond it mean no echo (HRLV-EZ4: 5.00)", 0, true,
      [](ReplayOptions& r, const OptionValue& v) { r.estimator.range.max_range_m = v.numbers[0]; },
      [](const ReplayOptions& r) { return num(r.estimator.range.max_range_m); }));
  t.back().flag_aliases = {"--range-max"};
  t.back().yaml_aliases = {"range.max_m"};
  t.push_back(boolean(
      "dequantise", "Fit rounded vectors (the Pi's 2 px) as the intervals they stand for, not as plain values",
      [](ReplayOptions& r, const OptionValue& v) { r.estimator.dequantise.enabled = v.boolean; },
      [](const ReplayOptions& r) { return flag(r.estimator.dequantise.enabled); }));
  t.back().flag_aliases = {"!--no-dequantise"};
  t.push_back(number(
      "vector_sigma_px", "px", "The encoder's vector error before rounding: the initial value of the one learnt from the data", 0,
      true, [](ReplayOptions& r, const OptionValue& v) { r.estimator.dequantise.noise_sigma_px = v.numbers[0]; },
      [](const ReplayOptions& r) { return num(r.estimator.dequantise.noise_sigma_px); }));
  t.back().flag_aliases = {"--vector-sigma"};
  t.push_back(boolean(
      "learn_vector_sigma", "Learn the encoder's vector error from the data (false: keep vector_sigma_px)",
      [](ReplayOptions& r, const OptionValue& v) { r.estimator.encoder_noise.estimate = v.boolean; },
      [](const ReplayOptions& r) { return flag(r.estimator.encoder_noise.estimate); }));
  t.back().flag_aliases = {"!--fixed-vector-sigma"};
  t.push_back(boolean(
      "ground_tilt",
      "Fit the ground's tilt in the level frame (attitude error, slope) with the motion (false: a plain similarity)",
      [](ReplayOptions& r, const OptionValue& v) { r.estimator.ground_tilt.enabled = v.boolean; },
      [](const ReplayOptions& r) { return flag(r.estimator.ground_tilt.enabled); }));
  t.back().flag_aliases = {"!--no-ground-tilt"};
  t.push_back(number(
      "slope_sigma_deg", "deg", "Prior sigma of the ground's slope (the attitude filter adds its own tilt sigma)", 0, false,
      [](ReplayOptions& r, const OptionValue& v) { r.estimator.ground_tilt.slope_sigma_rad = v.numbers[0] * kPi / 180; },
      [](const ReplayOptions& r) { return num(r.estimator.ground_tilt.slope_sigma_rad * 180 / kPi); }));
  t.back().flag_aliases = {"--slope-sigma"};
  t.push_back(boolean(
      "plain_fit_guard",
      "Fall back to plain least squares where the data do not support the interval or tilt fit (the interval fit's departure "
      "from it beyond z 3.09, one-sided 99.9 %; a tilt while the flight's evidence stays below chi2(2) 5.99)",
      [](ReplayOptions& r, const OptionValue& v) { r.estimator.plain_fit_guard.enabled = v.boolean; },
      [](const ReplayOptions& r) { return flag(r.estimator.plain_fit_guard.enabled); }));
  t.back().flag_aliases = {"!--no-plain-fit-guard"};
  t.push_back(boolean(
      "stationary", "Detect a still vehicle (velocity held at 0, the gyro's bias from the gyro)",
      [](ReplayOptions& r, const OptionValue& v) { r.estimator.stationary.enabled = v.boolean; },
      [](const ReplayOptions& r) { return flag(r.estimator.stationary.enabled); }));
  t.back().flag_aliases = {"!--no-stationary"};
  t.push_back(number(
      "yaw_sigma_floor_rad", "rad",
      "Floor on the per-frame sigma of the vision yaw increment (0: none, the sigma from the residuals clustered by tile)", 0,
      false, [](ReplayOptions& r, const OptionValue& v) { r.estimator.yaw.vision_sigma_floor_rad = v.numbers[0]; },
      [](const ReplayOptions& r) { return num(r.estimator.yaw.vision_sigma_floor_rad); }));
  t.back().flag_aliases = {"--yaw-sigma-floor"};
  {
    EstimatorOption o;
    o.name = "gyro_bias_dps";
    o.kind = OptionKind::numbers;
    o.count = 3;
    o.unit = "deg/s";
    o.help = "A known gyro calibration: what the gyro reads at rest, x, y, z in its own axes (with gyro_bias_sigma_dps)";
    o.apply = [](ReplayOptions& r, const OptionValue& v) {
      r.estimator.gyro_calibration.bias_rps = Eigen::Vector3d(v.numbers[0], v.numbers[1], v.numbers[2]) * (kPi / 180);
    };
    o.get = [](const ReplayOptions& r) {
      const Eigen::Vector3d b = r.estimator.gyro_calibration.bias_rps * (180 / kPi);
      return OptionValue{{b.x(), b.y(), b.z()}, false, {}};
    };
    o.yaml_aliases = {"gyro.bias_dps"};
    t.push_back(o);
  }
  t.push_back(number(
      "gyro_bias_sigma_dps", "deg/s", "The gyro calibration's sigma: the bias filters' prior (with gyro_bias_dps)", 0, true,
      [](ReplayOptions& r, const OptionValue& v) { r.estimator.gyro_calibration.bias_sigma_rps = v.numbers[0] * kPi / 180; },
      [](const ReplayOptions& r) { return num(r.estimator.gyro_calibration.bias_sigma_rps * 180 / kPi); }));
  t.back().yaml_aliases = {"gyro.bias_sigma_dps"};
  t.push_back(number(
      "gyro_time_offset_s", "s", "Camera clock = gyro clock + this", -HUGE_VAL, false,
      [](ReplayOptions& r, const OptionValue& v) { r.estimator.gyro_time_offset_s = v.numbers[0]; },
      [](const ReplayOptions& r) { return num(r.estimator.gyro_time_offset_s); }));
  t.back().flag_aliases = {"--gyro-time-offset-ms"};
  t.back().flag_alias_scale = 1e-3;
  t.back().yaml_aliases = {"gyro.time_offset_s"};
  {
    EstimatorOption o;
    o.name = "camera_R_gyro";
    o.kind = OptionKind::numbers;
    o.count = 9;
    o.help = "The rotation from the gyro's axes to the camera's, row by row";
    o.apply = [](ReplayOptions& r, const OptionValue& v) {
      Eigen::Matrix3d& R = r.estimator.camera_R_gyro;
      R << v.numbers[0], v.numbers[1], v.numbers[2], v.numbers[3], v.numbers[4], v.numbers[5], v.numbers[6], v.numbers[7],
          v.numbers[8];
    };
    o.get = [](const ReplayOptions& r) {
      OptionValue v;
      for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) v.numbers.push_back(r.estimator.camera_R_gyro(i, j));
      return v;
    };
    o.validate = rotation_matrix;
    o.yaml_aliases = {"gyro.camera_R_gyro"};
    t.push_back(o);
  }
  t.push_back(number(
      "vision_scale_sigma", "", "Prior sigma of the vision yaw's scale error, estimated against the gyro (0: not modelled)", 0,
      false, [](ReplayOptions& r, const OptionValue& v) { r.estimator.yaw.vision_scale_sigma = v.numbers[0]; },
      [](const ReplayOptions& r) { return num(r.estimator.yaw.vision_scale_sigma); }));
  t.push_back(number(
      "vision_coupling_sigma_s", "s",
      "Prior sigma of the vision yaw's motion-coupled error k (the field reads omega*(1 + s + k.v/h)); 0: not modelled", 0, false,
      [](ReplayOptions& r, const OptionValue& v) { r.estimator.yaw.vision_coupling_sigma_s = v.numbers[0]; },
      [](const ReplayOptions& r) { return num(r.estimator.yaw.vision_coupling_sigma_s); }));
  t.push_back(boolean(
      "heading_correction",
      "Correct the heading by what the bias learnt later says of it (false: the plain integral of the fused increments)",
      [](ReplayOptions& r, const OptionValue& v) { r.estimator.yaw.correct_heading = v.boolean; },
      [](const ReplayOptions& r) { return flag(r.estimator.yaw.correct_heading); }));
  t.back().flag_aliases = {"!--no-heading-correction"};
  t.push_back(boolean(
      "use_gyro", "Use the recording's gyro.csv (false: rotation uncompensated)",
      [](ReplayOptions& r, const OptionValue& v) { r.use_gyro = v.boolean; },
      [](const ReplayOptions& r) { return flag(r.use_gyro); }));
  t.back().flag_aliases = {"!--no-gyro"};
  t.back().replay_only = true;
  t.push_back(boolean(
      "use_attitude", "Use the recording's attitude.csv (false: the tilt integrated from the gyro)",
      [](ReplayOptions& r, const OptionValue& v) { r.use_attitude = v.boolean; },
      [](const ReplayOptions& r) { return flag(r.use_attitude); }));
  t.back().flag_aliases = {"!--no-attitude"};
  t.back().replay_only = true;
  return t;
}

std::string number_text(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%g", v);
  return b;
}

}  // namespace

const std::vector<EstimatorOption>& estimator_options() {
  static const std::vector<EstimatorOption> table = make_table();
  return table;
}

const EstimatorOption* find_estimator_option(const std::string& name) {
  for (const auto& o : estimator_options())
    if (o.name == name) return &o;
  return nullptr;
}

std::string expected_text(const EstimatorOption& o) {
  switch (o.kind) {
    case OptionKind::number:
      return "a number";
    case OptionKind::boolean:
      return "true or false";
    case OptionKind::choice: {
      std::string s;
      for (std::size_t i = 0; i < o.choices.size(); ++i)
        s += (i ? (i + 1 == o.choices.size() ? " or " : ", ") : "") + o.choices[i];
      return s;
    }
    case OptionKind::numbers:
      return std::to_string(o.count) + " numbers";
  }
  return {};
}

std::string check_option(const EstimatorOption& o, const OptionValue& v) {
  switch (o.kind) {
    case OptionKind::boolean:
      return {};
    case OptionKind::choice:
      if (std::find(o.choices.begin(), o.choices.end(), v.text) == o.choices.end())
        return "expected " + expected_text(o) + ", found '" + v.text + "'";
      return {};
    case OptionKind::number:
    case OptionKind::numbers: {
      const std::size_t want = o.kind == OptionKind::number ? 1 : o.count;
      if (v.numbers.size() != want)
        return "expected " + expected_text(o) + ", found " + std::to_string(v.numbers.size()) + " numbers";
      for (double x : v.numbers) {
        if (!std::isfinite(x)) return "expected a finite number, found " + number_text(x);
        if (x < o.min || (o.min_exclusive && x == o.min)) {
          const std::string what = o.min == 0
                                       ? (o.min_exclusive ? "a positive number" : "a non-negative number")
                                       : std::string(o.min_exclusive ? "a number above " : "a number from ") + number_text(o.min);
          return "expected " + what + ", found " + number_text(x);
        }
      }
      return o.validate ? o.validate(v) : std::string();
    }
  }
  return {};
}

std::string check_options(const ReplayOptions& r, const std::vector<std::string>& given) {
  const auto has = [&](const char* n) { return std::find(given.begin(), given.end(), n) != given.end(); };
  if (has("gyro_bias_dps") != has("gyro_bias_sigma_dps"))
    return "a gyro calibration needs both gyro_bias_dps (3 numbers) and gyro_bias_sigma_dps (> 0)";
  const RangeOptions& ro = r.estimator.range;
  if (!(ro.min_range_m >= 0 && ro.max_range_m > ro.min_range_m))
    return "range limits: expected 0 <= range_min_m < range_max_m, found " + number_text(ro.min_range_m) + " and " +
           number_text(ro.max_range_m);
  return {};
}

std::string to_string(const EstimatorOption& o, const OptionValue& v) {
  switch (o.kind) {
    case OptionKind::boolean:
      return v.boolean ? "true" : "false";
    case OptionKind::choice:
      return v.text;
    case OptionKind::number:
      return v.numbers.empty() ? "" : number_text(v.numbers[0]);
    case OptionKind::numbers: {
      std::string s = "[";
      for (std::size_t i = 0; i < v.numbers.size(); ++i) s += (i ? ", " : "") + number_text(v.numbers[i]);
      return s + "]";
    }
  }
  return {};
}

}  // namespace egoflow::runtime
