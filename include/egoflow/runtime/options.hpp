#pragma once
// One table of the estimator's options. Replay's flags, egoflow.yaml's keys and Python's keywords
// (replay() and EgoMotionEstimator) are made from it: each option's name, kind, unit, help and
// checks are here once. The name is Python's keyword and the key in egoflow.yaml's `estimator`
// section; the flag is `--` and the name with dashes. Names the front ends had before the table
// stay as aliases (replay's `--vector-sigma`, egoflow.yaml's `range.min_m`, …).
//
// Every front end applies only the options it was given, in the table's order, so a default is
// never converted and written back (which could move a last bit).
#include <cmath>
#include <cstddef>
#include <string>
#include <vector>

#include "egoflow/runtime/recording_sources.hpp"

namespace egoflow::runtime {

enum class OptionKind {
  number,   ///< one number in `unit`
  boolean,  ///< true or false (a flag: --name sets true, --no-name false)
  choice,   ///< one of `choices`
  numbers,  ///< `count` numbers (a 3-vector, a rotation matrix row by row)
};

/// An option's value as a front end read it.
struct OptionValue {
  std::vector<double> numbers;  ///< number: one; numbers: `count`
  bool boolean = false;
  std::string text;  ///< choice
};

struct EstimatorOption {
  std::string name;  ///< Python's keyword, egoflow.yaml's estimator.<name>, replay's --<name with dashes>
  OptionKind kind = OptionKind::number;
  std::string unit;  ///< of the value as given ("" for none)
  std::string help;
  std::size_t count = 1;             ///< numbers: how many
  std::vector<std::string> choices;  ///< choice
  double min = -HUGE_VAL;            ///< number(s): the least value accepted …
  bool min_exclusive = false;        ///< … itself excluded
  bool replay_only = false;          ///< of replay() and `egoflow replay` only (which recorded files to use)
  /// Replay's older flags for it: "--x" takes the value (a boolean: sets true), "!--x" sets a boolean
  /// false; a number's alias value × flag_alias_scale is in `unit` (--gyro-time-offset-ms: 1e-3).
  std::vector<std::string> flag_aliases;
  double flag_alias_scale = 1;
  /// egoflow.yaml's older keys for it, "section.key" (range.min_m).
  std::vector<std::string> yaml_aliases;
  void (*apply)(ReplayOptions&, const OptionValue&) = nullptr;
  /// The value in default options (help texts, Python's docs).
  OptionValue (*get)(const ReplayOptions&) = nullptr;
  /// A check beyond kind and range (a rotation matrix): empty or what was expected.
  std::string (*validate)(const OptionValue&) = nullptr;
};

/// The table, in the order options are applied.
const std::vector<EstimatorOption>& estimator_options();
/// The option named `name` (or null).
const EstimatorOption* find_estimator_option(const std::string& name);

/// Empty, or what was expected of the value ("expected a positive number, found -1").
std::string check_option(const EstimatorOption& option, const OptionValue& value);
/// The rules between options, given the names set: a gyro calibration needs both gyro_bias_dps and
/// gyro_bias_sigma_dps; 0 <= range_min_m < range_max_m. Empty, or what is wrong.
std::string check_options(const ReplayOptions& options, const std::vector<std::string>& given);
/// An option's value as text, for help ("0.25", "true", "se2", "[0, 0, 0]").
std::string to_string(const EstimatorOption& option, const OptionValue& value);
/// The front ends' words for a kind: "a number", "true or false", "se2 or similarity", "3 numbers".
std::string expected_text(const EstimatorOption& option);

}  // namespace egoflow::runtime
