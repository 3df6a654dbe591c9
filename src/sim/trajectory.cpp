#include "egoflow/sim/trajectory.hpp"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <memory>
#include <stdexcept>

#include "egoflow/core/geometry/rotation.hpp"
#include "egoflow/recorded/recording.hpp"

namespace egoflow::sim {

namespace {

constexpr double kGravity_mps2 = 9.80665;
constexpr double kDeg = M_PI / 180.0;

// Distance covered while the speed ramps 0 → 1 over ramp_s with the smootherstep profile
// 6u⁵ − 15u⁴ + 10u³ (zero acceleration at both ends, so the move is C2): ∫ = u⁶ − 3u⁵ + 2.5u⁴.
double ramp_distance(double t, double ramp_s) {
  const double u = std::clamp(t / ramp_s, 0.0, 1.0);
  return ramp_s * u * u * u * u * (u * u - 3 * u + 2.5);
}

// Quintic Hermite track through knots (t, q ∈ Rⁿ), at rest (velocity and acceleration zero) at
// the ends and at stops (a knot equal to its neighbour). Between rests the knots' velocities and
// accelerations are those of the clamped cubic spline through them (one tridiagonal solve per
// run): mutually consistent, so the track's acceleration — a multirotor's tilt — is smooth.
// Central differences (as before) are not: their small inconsistency is amplified ∝ 1/h in each
// quintic's second derivative, and dense waypoints (20 Hz) gave ±1.5° of tilt jitter at the
// knot rate, a vibration no flight has.
class HermiteTrack {
 public:
  HermiteTrack(std::vector<double> t, std::vector<Eigen::VectorXd> q) : t_(std::move(t)), q_(std::move(q)) {
    const std::size_t n = t_.size();
    const Eigen::Index d = q_.front().size();
    v_.assign(n, Eigen::VectorXd::Zero(d));
    a_.assign(n, Eigen::VectorXd::Zero(d));
    auto same = [&](std::size_t i, std::size_t j) { return (q_[i] - q_[j]).cwiseAbs().maxCoeff() < 1e-12; };
    std::size_t begin = 0;
    for (std::size_t i = 1; i < n; ++i)
      if (i + 1 == n || same(i, i + 1)) {  // a rest at i: the run [begin, i] ends there
        if (i > begin && !same(begin, begin + 1)) spline_run(begin, i);
        begin = i;
        while (begin + 1 < n && same(begin, begin + 1)) ++begin;
        i = begin;
      }
  }
  /// Knots with their exact velocities and accelerations (an analytic pattern).
  HermiteTrack(std::vector<double> t, std::vector<Eigen::VectorXd> q, std::vector<Eigen::VectorXd> v,
               std::vector<Eigen::VectorXd> a)
      : t_(std::move(t)), q_(std::move(q)), v_(std::move(v)), a_(std::move(a)) {}

  Eigen::VectorXd operator()(double t) const {
    if (t <= t_.front()) return q_.front();
    if (t >= t_.back()) return q_.back();
    const std::size_t i = std::size_t(std::upper_bound(t_.begin(), t_.end(), t) - t_.begin()) - 1;
    const double h = t_[i + 1] - t_[i], s = (t - t_[i]) / h;
    const double s2 = s * s, s3 = s2 * s, s4 = s3 * s, s5 = s4 * s;
    const double h0 = 1 - 10 * s3 + 15 * s4 - 6 * s5, h5 = 1 - h0;
    const double h1 = s - 6 * s3 + 8 * s4 - 3 * s5, h4 = -4 * s3 + 7 * s4 - 3 * s5;
    const double h2 = 0.5 * s2 - 1.5 * s3 + 1.5 * s4 - 0.5 * s5, h3 = 0.5 * s3 - s4 + 0.5 * s5;
    return h0 * q_[i] + h5 * q_[i + 1] + h * (h1 * v_[i] + h4 * v_[i + 1]) + h * h * (h2 * a_[i] + h3 * a_[i + 1]);
  }

 private:
  // Clamped cubic spline (zero velocity at both rests) through knots [b, e]: second derivatives M
  // from the tridiagonal system (Thomas algorithm), then each interior knot's velocity and
  // acceleration; the rests keep zero acceleration (a hold has none).
  void spline_run(std::size_t b, std::size_t e) {
    const std::size_t m = e - b;
    std::vector<double> h(m), diag(m + 1), upper(m + 1);
    std::vector<Eigen::VectorXd> slope(m), rhs(m + 1);
    for (std::size_t k = 0; k < m; ++k) {
      h[k] = t_[b + k + 1] - t_[b + k];
      slope[k] = (q_[b + k + 1] - q_[b + k]) / h[k];
    }
    for (std::size_t k = 0; k <= m; ++k) {
      const double hl = k > 0 ? h[k - 1] : 0.0, hr = k < m ? h[k] : 0.0;
      diag[k] = 2 * (hl + hr);
      upper[k] = hr;
      const Eigen::VectorXd sl = k > 0 ? slope[k - 1] : Eigen::VectorXd::Zero(q_[b].size());
      const Eigen::VectorXd sr = k < m ? slope[k] : Eigen::VectorXd::Zero(q_[b].size());
      rhs[k] = 6 * (sr - sl);
    }
    for (std::size_t k = 1; k <= m; ++k) {  // forward elimination; lower[k] = h[k − 1]
      const double w = h[k - 1] / diag[k - 1];
      diag[k] -= w * upper[k - 1];
      rhs[k] -= w * rhs[k - 1];
    }
    std::vector<Eigen::VectorXd> M(m + 1);
    M[m] = rhs[m] / diag[m];
    for (std::size_t k = m; k-- > 0;) M[k] = (rhs[k] - upper[k] * M[k + 1]) / diag[k];
    for (std::size_t k = 1; k < m; ++k) {
      v_[b + k] = slope[k] - h[k] * (2 * M[k] + M[k + 1]) / 6;
      a_[b + k] = M[k];
    }
  }

  std::vector<double> t_;
  std::vector<Eigen::VectorXd> q_, v_, a_;
};

// Moves, holds and turns in place one after another, each rest to rest.
class SegmentPath {
 public:
  explicit SegmentPath(PathPoint start) : end_(start) {}
  void hold(double seconds) { add(end_, seconds, 0); }
  void move(double distance_m, double speed_mps, double ramp_s) {
    PathPoint to = end_;
    to.x_m += distance_m * std::cos(end_.yaw_rad);
    to.y_m += distance_m * std::sin(end_.yaw_rad);
    add(to, std::abs(distance_m) / speed_mps + ramp_s, ramp_s);
  }
  void turn(double angle_rad, double rate_rps, double ramp_s) {
    PathPoint to = end_;
    to.yaw_rad += angle_rad;
    add(to, std::abs(angle_rad) / rate_rps + ramp_s, ramp_s);
  }
  double duration_s() const { return t_end_; }
  PathPoint operator()(double t) const {
    if (segments_.empty() || t <= 0) return segments_.empty() ? end_ : segments_.front().from;
    for (const Segment& s : segments_)
      if (t < s.t0 + s.duration) {
        const double f = s.ramp > 0 ? move_profile(t - s.t0, s.duration, s.ramp) : 0.0;
        return PathPoint{s.from.x_m + f * (s.to.x_m - s.from.x_m), s.from.y_m + f * (s.to.y_m - s.from.y_m),
                         s.from.height_m + f * (s.to.height_m - s.from.height_m),
                         s.from.yaw_rad + f * (s.to.yaw_rad - s.from.yaw_rad)};
      }
    return end_;
  }

 private:
  struct Segment {
    PathPoint from, to;
    double t0, duration, ramp;
  };
  void add(PathPoint to, double duration, double ramp) {
    segments_.push_back({end_, to, t_end_, duration, ramp});
    t_end_ += duration;
    end_ = to;
  }
  std::vector<Segment> segments_;
  PathPoint end_;
  double t_end_ = 0;
};

Trajectory squares(double seconds) {
  // The paper's "Squares": 2 m edges at 0.5 m/s, stopping and yawing 90° in place at each corner.
  SegmentPath p(PathPoint{0, 0, 1.0, 0});
  p.hold(0.5);
  while (p.duration_s() < seconds) {
    p.move(2.0, 0.5, 1.0);
    p.hold(0.3);
    p.turn(M_PI / 2, 45 * kDeg, 1.0);
    p.hold(0.3);
  }
  return Trajectory([p](double t) { return p(t); }, Attitude::level, seconds);
}

Trajectory circles(double seconds) {
  // The paper's "Circles": 1 m radius at 0.6 m/s, heading along the circle, 0.8 m high.
  const double r = 1.0, v = 0.6, ramp = 1.5, hold = 0.5;
  const double T = std::max(seconds - hold, 2 * ramp);
  return Trajectory(
      [=](double t) {
        const double phi = (v / r) * (T - ramp) * move_profile(t - hold, T, ramp);
        return PathPoint{r * std::sin(phi), r * (1 - std::cos(phi)), 0.8, phi};
      },
      Attitude::level, seconds);
}

Trajectory still(double seconds) {
  // A camera that does not move: level, 1.0 m high. The truth is no motion at all, so whatever is
  // read is the encoder's and the estimator's (with --objects: a scene where only things move).
  return Trajectory([](double) { return PathPoint{0, 0, 1.0, 0}; }, Attitude::level, seconds);
}

Trajectory hover(double seconds) {
  // Hover at 1.2 m with a slow drift, one 180° turn in place, a ±3° tilt oscillation at 1 Hz.
  const double turn_t0 = 0.25 * seconds, turn_len = 0.3 * seconds;
  return Trajectory(
      [=](double t) {
        return PathPoint{0.12 * (1 - std::cos(2 * M_PI * t / 13)), 0.08 * std::pow(std::sin(M_PI * t / 7), 2),
                         1.2 + 0.08 * std::pow(std::sin(M_PI * t / 9), 2),
                         M_PI * move_profile(t - turn_t0, turn_len, 0.4 * turn_len)};
      },
      Attitude::multirotor, seconds,
      [](double t) { return Eigen::Vector2d(3 * kDeg * std::sin(2 * M_PI * t), 2.5 * kDeg * std::sin(2 * M_PI * t + 1.3)); });
}

Trajectory flight(double seconds) {
  // An agile multirotor flight: a smooth pattern in space and heading, entered and left through a
  // time warp that ramps the pattern's speed from and to rest; tilt from the acceleration plus a
  // 1° oscillation (frame vibration, control).
  const double ramp = std::min(2.0, 0.3 * seconds);
  return Trajectory(
      [=](double t) {
        const double tau = (seconds - ramp) * move_profile(t, seconds, ramp);
        const double w = 2 * M_PI;
        return PathPoint{2.5 * std::sin(w * tau / 16) + 0.6 * std::sin(w * tau / 5.3), 1.5 * std::sin(w * tau / 9),
                         1.75 - 0.75 * std::cos(w * tau / 14), 1.2 * std::sin(w * tau / 12) + 0.35 * std::sin(w * tau / 4.1)};
      },
      Attitude::multirotor, seconds,
      [](double t) {
        return Eigen::Vector2d(1 * kDeg * std::sin(2 * M_PI * 0.8 * t), 0.8 * kDeg * std::cos(2 * M_PI * 0.65 * t));
      });
}

Trajectory agile(double seconds) {
  // The fast end of the envelope, flown as a plane or a forward-flying multirotor flies: heading
  // along the path (no side slip) at 2.5 m/s, S-turns ψ = Ψ·sin(2πτ/9 s) of up to 45 deg/s, height
  // 1 -> 3 m, ~11 deg of bank from the centripetal acceleration (v·ω) plus a 1 deg oscillation. The
  // plane position ∫ v·(cos ψ, sin ψ) dτ has no closed form: RK4 at 10 ms knots, joined by quintic
  // Hermite segments with the exact velocity and acceleration at each knot; the time warp ramps
  // the pattern from and to rest.
  const double ramp = std::min(2.0, 0.3 * seconds), span = seconds - ramp;
  const double v = 2.5, period = 9.0, w = 2 * M_PI / period, amp = 45 * kDeg / w;
  auto psi = [=](double tau) { return amp * std::sin(w * tau); };
  auto psi_rate = [=](double tau) { return amp * w * std::cos(w * tau); };
  const double step = 0.01;
  std::vector<double> knots;
  std::vector<Eigen::VectorXd> q, dq, ddq;
  Eigen::Vector2d p(0, 0);
  auto vel = [&](double tau) { return Eigen::Vector2d(v * std::cos(psi(tau)), v * std::sin(psi(tau))); };
  for (double tau = 0;; tau += step) {
    const Eigen::Vector2d d = vel(tau);
    knots.push_back(tau);
    q.push_back(p);
    dq.push_back(d);
    ddq.push_back(psi_rate(tau) * Eigen::Vector2d(-d.y(), d.x()));  // v·ψ'·(−sin ψ, cos ψ)
    if (tau > span) break;
    const Eigen::Vector2d k1 = vel(tau), k2 = vel(tau + step / 2), k4 = vel(tau + step);
    p += step / 6 * (k1 + 4 * k2 + k4);  // RK4 of a right-hand side that depends on τ only (Simpson)
  }
  auto track = std::make_shared<HermiteTrack>(knots, q, dq, ddq);
  return Trajectory(
      [=](double t) {
        const double tau = span * move_profile(t, seconds, ramp);
        const Eigen::VectorXd xy = (*track)(tau);
        return PathPoint{xy[0], xy[1], 2.0 - 1.0 * std::cos(2 * M_PI * tau / 12), psi(tau)};
      },
      Attitude::multirotor, seconds,
      [](double t) {
        return Eigen::Vector2d(1 * kDeg * std::sin(2 * M_PI * 0.8 * t), 0.8 * kDeg * std::cos(2 * M_PI * 0.65 * t));
      });
}

}  // namespace

Eigen::Matrix3d Pose::world_R_cam() const { return rotation_from_rpy(roll_rad, pitch_rad, yaw_rad); }

double move_profile(double t, double duration, double ramp) {
  if (t <= 0) return 0;
  if (t >= duration) return 1;
  ramp = std::min(ramp, 0.5 * duration);
  const double total = duration - ramp;
  if (ramp <= 0) return t / duration;
  double d;
  if (t < ramp)
    d = ramp_distance(t, ramp);
  else if (t <= duration - ramp)
    d = 0.5 * ramp + (t - ramp);
  else
    d = total - ramp_distance(duration - t, ramp);
  return d / total;
}

Trajectory::Trajectory(Path path, Attitude attitude, double duration_s, Tilt extra_tilt)
    : path_(std::move(path)), attitude_(attitude), duration_s_(duration_s), extra_(std::move(extra_tilt)) {}

Eigen::Vector3d Trajectory::acceleration_mps2(double t) const {
  // Second central difference: h = 1 ms keeps rounding (~1e-9 m/s²) and truncation (~1e-7) small.
  const double h = 1e-3;
  auto p = [&](double tt) {
    const PathPoint q = path_(tt);
    return Eigen::Vector3d(q.x_m, q.y_m, -q.height_m);
  };
  return (p(t + h) - 2 * p(t) + p(t - h)) / (h * h);
}

Pose Trajectory::pose(double t) const {
  const PathPoint q = path_(t);
  Pose p;
  p.centre_w = Eigen::Vector3d(q.x_m, q.y_m, -q.height_m);
  p.yaw_rad = q.yaw_rad;
  if (attitude_ == Attitude::multirotor) {
    // The thrust (−z of the camera, which looks down along the body's z) must supply
    // acceleration − gravity: camera z ∝ g − a. In the heading frame its direction gives roll and
    // pitch exactly: the z column of Ry(θ)·Rx(φ) is (cosφ·sinθ, −sinφ, cosφ·cosθ).
    const Eigen::Vector3d z_w = Eigen::Vector3d(0, 0, kGravity_mps2) - acceleration_mps2(t);
    const Eigen::Vector3d z_h = (rot_z(-q.yaw_rad) * z_w).normalized();
    p.roll_rad = -std::asin(std::clamp(z_h.y(), -1.0, 1.0));
    p.pitch_rad = std::atan2(z_h.x(), z_h.z());
  }
  if (extra_) {
    const Eigen::Vector2d e = extra_(t);
    p.roll_rad += e.x();
    p.pitch_rad += e.y();
  }
  return p;
}

Trajectory Trajectory::with_extra_tilt(Tilt more) const {
  Tilt sum = [a = extra_, b = std::move(more)](double t) {
    return Eigen::Vector2d((a ? a(t) : Eigen::Vector2d::Zero()) + (b ? b(t) : Eigen::Vector2d::Zero()));
  };
  return Trajectory(path_, attitude_, duration_s_, std::move(sum));
}

Eigen::Vector3d Trajectory::body_rate_rps(double t) const {
  const double h = 5e-5;
  const Eigen::Matrix3d a = pose(t - h).world_R_cam(), b = pose(t + h).world_R_cam();
  return so3_log(Eigen::Quaterniond(a.transpose() * b)) / (2 * h);
}

const std::vector<PresetInfo>& presets() {
  static const std::vector<PresetInfo> p{
      {"squares",
       "level camera 1.0 m high, 2 m squares at 0.5 m/s, stopping and yawing 90 deg in place at the corners (the paper's "
       "Squares)"},
      {"circles", "level camera 0.8 m high, circles of 1 m radius at 0.6 m/s, heading along the circle (the paper's Circles)"},
      {"static", "a still camera, level, 1.0 m high: the truth is no motion (add --objects for things moving through the view)"},
      {"hover", "hover at 1.2 m with slow drift, a 180 deg turn in place, +-3 deg tilt oscillation at 1 Hz"},
      {"flight", "agile multirotor flight: height 1.0 -> 2.5 -> 1.5 m, up to ~2 m/s, yaw turns, tilt from acceleration"},
      {"agile", "fast agile flight, heading along the path: 2.5 m/s, S-turns up to 45 deg/s, height 1 -> 3 m, ~11 deg bank"},
  };
  return p;
}

Trajectory make_preset(const std::string& name, double seconds) {
  if (!(seconds > 0)) throw std::invalid_argument("trajectory length must be positive, got " + std::to_string(seconds) + " s");
  if (name == "squares") return squares(seconds);
  if (name == "circles") return circles(seconds);
  if (name == "static") return still(seconds);
  if (name == "hover") return hover(seconds);
  if (name == "flight") return flight(seconds);
  if (name == "agile") return agile(seconds);
  std::string names;
  for (const auto& p : presets()) names += (names.empty() ? "" : ", ") + p.name;
  throw std::invalid_argument("unknown trajectory preset '" + name + "' (presets: " + names + ")");
}

Trajectory load_trajectory(const std::string& path, Attitude attitude) {
  const recorded::NamedCsv csv =
      recorded::read_csv_by_name(path, {"t_s", "x_m", "y_m", "height_m", "yaw_rad"}, {"roll_rad", "pitch_rad"});
  if (csv.rows.size() < 2)
    throw recorded::FormatError(path + ": needs at least two waypoints, found " + std::to_string(csv.rows.size()));
  const bool given = csv.optional_present[0] && csv.optional_present[1];
  if (csv.optional_present[0] != csv.optional_present[1])
    throw recorded::FormatError(path + ":1: roll_rad and pitch_rad come together (found only one)");
  std::vector<double> t;
  std::vector<Eigen::VectorXd> q;
  double yaw_prev = 0, yaw_unwrapped = 0;
  for (std::size_t i = 0; i < csv.rows.size(); ++i) {
    const auto& r = csv.rows[i];
    const std::string where = path + ":" + std::to_string(csv.lines[i]) + ": ";
    if (!t.empty() && !(r[0] > t.back()))
      throw recorded::FormatError(where + "t_s must increase (after " + std::to_string(t.back()) + ")");
    if (!(r[3] > 0)) throw recorded::FormatError(where + "height_m must be positive, found " + std::to_string(r[3]));
    yaw_unwrapped = i == 0 ? r[4] : yaw_unwrapped + wrap_angle(r[4] - yaw_prev);
    yaw_prev = r[4];
    Eigen::VectorXd v(6);
    v << r[1], r[2], r[3], yaw_unwrapped, given ? r[5] : 0.0, given ? r[6] : 0.0;
    t.push_back(r[0]);
    q.push_back(v);
  }
  const double duration = t.back();
  auto track = std::make_shared<HermiteTrack>(t, q);
  Trajectory::Path p = [track](double tt) {
    const Eigen::VectorXd v = (*track)(tt);
    return PathPoint{v[0], v[1], v[2], v[3]};
  };
  if (!given) return Trajectory(p, attitude, duration);
  return Trajectory(p, Attitude::level, duration, [track](double tt) {
    const Eigen::VectorXd v = (*track)(tt);
    return Eigen::Vector2d(v[4], v[5]);
  });
}

}  // namespace egoflow::sim
