#pragma once
// Flights for the simulator: the camera's full 6-DOF pose as a smooth function of time, from a
// preset or a trajectory file, and its exact body rates.
//
// A trajectory is a path (x, y, height, yaw: C2-smooth, so that accelerations and with them a
// multirotor's tilt are continuous) and an attitude model: level, or the tilt a multirotor needs
// for its acceleration, plus an optional extra roll/pitch (oscillation, or a file's own attitude).
#include <Eigen/Core>
#include <functional>
#include <string>
#include <vector>

namespace egoflow::sim {

/// Camera pose in the world frame (x, y horizontal, z down; camera centre at z = −height).
struct Pose {
  Eigen::Vector3d centre_w = Eigen::Vector3d(0, 0, -1);
  double roll_rad = 0, pitch_rad = 0, yaw_rad = 0;
  Eigen::Matrix3d world_R_cam() const;  ///< Rz(yaw)·Ry(pitch)·Rx(roll)
  double height_m() const { return -centre_w.z(); }
};

/// Position and heading; roll and pitch come from the attitude model.
struct PathPoint {
  double x_m = 0, y_m = 0, height_m = 1, yaw_rad = 0;
};

enum class Attitude {
  level,       ///< roll = pitch = 0 (a ground robot, or a gimballed camera), plus the extra tilt
  multirotor,  ///< the thrust axis along gravity − acceleration, plus the extra tilt
};

class Trajectory {
 public:
  using Path = std::function<PathPoint(double t_s)>;
  using Tilt = std::function<Eigen::Vector2d(double t_s)>;  ///< extra (roll, pitch), rad

  Trajectory(Path path, Attitude attitude, double duration_s, Tilt extra_tilt = {});

  Pose pose(double t_s) const;
  /// Angular rate of the camera in the camera frame, vee(R(t)ᵀ·Ṙ(t)), from the attitude itself
  /// (central difference of R over ±50 µs: error ~1e-9 rad/s on these smooth flights) — not the
  /// Euler-angle rates, which differ from it whenever the camera is tilted.
  Eigen::Vector3d body_rate_rps(double t_s) const;
  /// Linear acceleration of the camera centre (world frame), for the multirotor tilt.
  Eigen::Vector3d acceleration_mps2(double t_s) const;
  double duration_s() const { return duration_s_; }
  Attitude attitude() const { return attitude_; }
  /// The same flight with `more` added to its extra roll/pitch (vibration, a mount's wobble).
  Trajectory with_extra_tilt(Tilt more) const;

 private:
  Path path_;
  Attitude attitude_;
  double duration_s_;
  Tilt extra_;
};

struct PresetInfo {
  std::string name, description;
};
/// The presets `egoflow sim --list` shows.
const std::vector<PresetInfo>& presets();
/// A preset flight of `seconds` (starting and ending at rest). Throws std::invalid_argument for
/// an unknown name.
Trajectory make_preset(const std::string& name, double seconds);

/// A trajectory file: CSV with a header naming at least t_s,x_m,y_m,height_m,yaw_rad (other
/// columns are ignored), optionally roll_rad,pitch_rad (then the file's attitude is used as
/// given; truth.csv has this layout, so a recording's flight can be re-rendered). Waypoints are
/// joined by quintic Hermite segments with finite-difference velocities and accelerations (C2);
/// a repeated waypoint is a stop, reached and left at rest. Without attitude columns the tilt
/// follows `attitude`. Throws recorded::FormatError naming the file and line.
Trajectory load_trajectory(const std::string& path, Attitude attitude = Attitude::multirotor);

/// Normalised distance (0 → 1) of a rest-to-rest move lasting `duration_s` that ramps its speed
/// up and down over `ramp_s` with a C2 (smootherstep) profile and cruises in between.
double move_profile(double t_s, double duration_s, double ramp_s);

}  // namespace egoflow::sim
