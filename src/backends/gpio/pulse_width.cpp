#include "egoflow/gpio/pulse_width.hpp"

#include <cmath>

#include "egoflow/core/sonar/hrlv.hpp"

namespace egoflow::gpio {

HrlvPulseWidth::HrlvPulseWidth(std::unique_ptr<EdgeSource> edges, const PulseWidthOptions& opt)
    : edges_(std::move(edges)), opt_(opt) {}

RangeSample HrlvPulseWidth::read() {
  RangeSample out;
  out.status = RangeStatus::timeout;
  Edge e;
  double waited = 0;
  while (waited < opt_.timeout_s) {
    const double step = opt_.timeout_s - waited;
    const int r = edges_->wait(step, e);
    if (r < 0) {
      message_ = "pulse width: " + edges_->message();
      return out;
    }
    if (r == 0) break;
    if (e.rising) {
      // A rise without a fall before it: the previous pulse was lost; start again here.
      have_rise_ = true;
      rise_t_ = e.t_s;
      continue;
    }
    if (!have_rise_) continue;  // a fall first: we came in mid-pulse
    have_rise_ = false;
    const double width_us = (e.t_s - rise_t_) * 1e6;
    out.t_s = 0.5 * (rise_t_ + e.t_s) - opt_.clock_origin_s;  // the echo returns about mid-pulse
    if (width_us < opt_.min_width_us || width_us > opt_.max_width_us) {
      out.status = RangeStatus::garbled;
      message_ = "pulse width: " + std::to_string(width_us) + " us is not a reading (expected 300-5000 us)";
      return out;
    }
    const int mm = int(std::lround(width_us / sonar::kHrlvPulseUsPerMm));
    out.range_m = mm / 1000.0;
    out.status = sonar::classify_hrlv_mm(std::min(mm, sonar::kHrlvMaxMm));
    return out;
  }
  message_ = "pulse width: no complete pulse for " + std::to_string(opt_.timeout_s) + " s";
  return out;
}

HrlvTrigger::HrlvTrigger(std::unique_ptr<OutputLine> line) : line_(std::move(line)) { line_->set(false); }

double HrlvTrigger::trigger() {
  const double t = line_->monotonic_s();
  if (!line_->set(true)) return std::nan("");
  line_->sleep_s(30e-6);  // the datasheet's ≥ 20 µs
  if (!line_->set(false)) return std::nan("");
  return t;
}

}  // namespace egoflow::gpio
