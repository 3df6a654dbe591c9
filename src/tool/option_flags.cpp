// Replay's estimator flags, made from runtime::estimator_options(): --<name with dashes> for each
// option, its older flags as aliases (--vector-sigma, --no-dequantise, --gyro-time-offset-ms).
#include <cstdio>
#include <map>
#include <memory>
#include <string>

#include "commands.hpp"
#include "egoflow/runtime/options.hpp"

namespace egoflow::tool {

namespace {
std::string flag_of(const std::string& name) {
  std::string f = "--" + name;
  for (auto& c : f)
    if (c == '_') c = '-';
  return f;
}
std::string number_text(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%g", v);
  return b;
}
std::string help_of(const runtime::EstimatorOption& o) {
  static const runtime::ReplayOptions defaults;
  std::string h = o.help;
  if (!o.unit.empty()) h += "; " + o.unit;
  return h + " (default " + runtime::to_string(o, o.get(defaults)) + ")";
}
}  // namespace

void add_estimator_flags(CLI::App* cmd, const std::shared_ptr<GivenOptions>& given) {
  using runtime::OptionKind;
  using runtime::OptionValue;
  for (const auto& o : runtime::estimator_options()) {
    const std::string name = o.name;
    std::string names = flag_of(name);
    double scale = 1;
    std::string scaled_alias;
    for (const auto& a : o.flag_aliases) {
      if (o.kind == OptionKind::number && o.flag_alias_scale != 1)
        scaled_alias = a;
      else
        names += "," + a;
    }
    auto put = [given, name](OptionValue v) { (*given)[name] = std::move(v); };
    switch (o.kind) {
      case OptionKind::boolean:
        // A "!--no-x" name counts negative: the flag given last decides.
        cmd->add_flag_function(
            names,
            [put](std::int64_t n) {
              put(OptionValue{{}, n > 0, {}});
            },
            help_of(o));
        break;
      case OptionKind::choice:
        cmd->add_option_function<std::string>(
               names,
               [put](const std::string& v) {
                 put(OptionValue{{}, false, v});
               },
               help_of(o))
            ->check(CLI::IsMember(o.choices));
        break;
      case OptionKind::number:
        cmd->add_option_function<double>(
            names,
            [put](const double& v) {
              put(OptionValue{{v}, false, {}});
            },
            help_of(o));
        if (!scaled_alias.empty()) {
          scale = o.flag_alias_scale;
          cmd->add_option_function<double>(
              scaled_alias,
              [put, scale](const double& v) {
                put(OptionValue{{v * scale}, false, {}});
              },
              "The same as " + flag_of(name) + " in another unit (the value × " + number_text(scale) + " is in " + o.unit + ")");
        }
        break;
      case OptionKind::numbers:
        cmd->add_option_function<std::vector<double>>(
               names,
               [put](const std::vector<double>& v) {
                 put(OptionValue{v, false, {}});
               },
               help_of(o) + ": " + std::to_string(o.count) + " numbers, comma-separated")
            ->delimiter(',')
            ->expected(int(o.count));
        break;
    }
  }
}

void apply_estimator_flags(const GivenOptions& given, runtime::ReplayOptions& opt) {
  std::vector<std::string> names;
  for (const auto& o : runtime::estimator_options()) {
    const auto it = given.find(o.name);
    if (it == given.end()) continue;
    const std::string bad = runtime::check_option(o, it->second);
    if (!bad.empty()) throw CLI::ValidationError(flag_of(o.name), bad);
    o.apply(opt, it->second);
    names.push_back(o.name);
  }
  const std::string bad = runtime::check_options(opt, names);
  if (!bad.empty()) throw CLI::ValidationError("estimator options", bad);
}

}  // namespace egoflow::tool
