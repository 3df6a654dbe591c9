// Trajectories: presets, exact body rates, multirotor tilt, trajectory files.
#include <catch2/catch.hpp>
#include <cmath>
#include <cstdio>
#include <fstream>

#include "egoflow/core/geometry/rotation.hpp"
#include "egoflow/recorded/recording.hpp"
#include "egoflow/sim/trajectory.hpp"
#include "support/recording_writer.hpp"

using namespace egoflow;
using namespace egoflow::sim;

namespace {
std::string write_file(const std::string& name, const std::string& text) {
  const std::string dir = testing::make_temp_dir("traj");
  const std::string path = dir + "/" + name;
  std::ofstream(path) << text;
  return path;
}
}  // namespace

TEST_CASE("move_profile is a C2 rest-to-rest move that cruises in between", "[sim][trajectory]") {
  const double T = 5, ramp = 1;
  CHECK(move_profile(-1, T, ramp) == 0.0);
  CHECK(move_profile(T + 1, T, ramp) == 1.0);
  CHECK(move_profile(T / 2, T, ramp) == Approx(0.5).margin(1e-12));
  const double h = 1e-4;
  double last = 0;
  for (double t = 0; t <= T; t += 0.01) {
    const double f = move_profile(t, T, ramp);
    CHECK(f >= last - 1e-15);  // monotone
    last = f;
  }
  // Zero speed at both ends, constant speed 1/(T − ramp) while cruising.
  CHECK((move_profile(h, T, ramp) - move_profile(0, T, ramp)) / h == Approx(0).margin(1e-6));
  CHECK((move_profile(T, T, ramp) - move_profile(T - h, T, ramp)) / h == Approx(0).margin(1e-6));
  CHECK((move_profile(2.5 + h, T, ramp) - move_profile(2.5 - h, T, ramp)) / (2 * h) == Approx(1.0 / (T - ramp)).epsilon(1e-9));
  // Continuous acceleration where the ramp ends: the second difference is near zero on both sides.
  auto acc = [&](double t) {
    return (move_profile(t + h, T, ramp) - 2 * move_profile(t, T, ramp) + move_profile(t - h, T, ramp)) / (h * h);
  };
  CHECK(acc(ramp - 2 * h) == Approx(0).margin(1e-2));
  CHECK(acc(ramp + 2 * h) == Approx(0).margin(1e-9));
}

TEST_CASE("body rates are the attitude's derivative, not Euler-angle rates", "[sim][trajectory]") {
  // Constant yaw rate with a constant tilt: the Euler rates are (0, 0, r), the body rate is
  // Rᵀ·(0, 0, r) in the camera frame — different whenever the camera is tilted.
  const double r = 0.7, roll = 0.2, pitch = -0.15;
  const Trajectory traj(
      [&](double t) {
        return PathPoint{0, 0, 1.5, r * t};
      },
      Attitude::level, 10, [&](double) { return Eigen::Vector2d(roll, pitch); });
  for (double t : {0.5, 3.0, 7.25}) {
    const Eigen::Matrix3d R = traj.pose(t).world_R_cam();
    const Eigen::Vector3d expected = R.transpose() * Eigen::Vector3d(0, 0, r);
    const Eigen::Vector3d w = traj.body_rate_rps(t);
    CHECK((w - expected).norm() < 1e-7);
    CHECK(std::abs(w.x()) > 0.05);  // the Euler shortcut (0, 0, r) would be far off
  }
  // Roll oscillation on a level heading: the body rate about x is the roll rate.
  const Trajectory osc(
      [](double) {
        return PathPoint{0, 0, 1, 0};
      },
      Attitude::level, 10, [](double t) { return Eigen::Vector2d(0.05 * std::sin(2 * M_PI * t), 0); });
  CHECK(osc.body_rate_rps(0.0).x() == Approx(0.05 * 2 * M_PI).epsilon(1e-7));
}

TEST_CASE("a multirotor tilts its thrust axis along gravity minus acceleration", "[sim][trajectory]") {
  const double a = 2.0;  // m/s² along world x, heading +x, then +y
  for (double yaw : {0.0, M_PI / 2}) {
    const Trajectory traj(
        [&](double t) {
          return PathPoint{0.5 * a * t * t * std::cos(yaw), 0.5 * a * t * t * std::sin(yaw), 1, yaw};
        },
        Attitude::multirotor, 5);
    const Pose p = traj.pose(2.0);
    // Accelerating forward: nose down, i.e. the camera axis tilts backwards, pitch = atan2(−a, g).
    CHECK(p.pitch_rad == Approx(std::atan2(-a, 9.80665)).epsilon(1e-6));
    CHECK(p.roll_rad == Approx(0).margin(1e-6));
    const Eigen::Vector3d z = p.world_R_cam().col(2);
    CHECK((z - Eigen::Vector3d(-a * std::cos(yaw), -a * std::sin(yaw), 9.80665).normalized()).norm() < 1e-6);
  }
}

TEST_CASE("presets start at rest, stay smooth and match their descriptions", "[sim][trajectory]") {
  REQUIRE(presets().size() >= 4);
  for (const auto& info : presets()) {
    INFO(info.name);
    const Trajectory traj = make_preset(info.name, 20);
    CHECK(traj.duration_s() == 20);
    const double dt = 1.0 / 30;
    double max_speed = 0, max_tilt = 0, max_jump = 0, hmin = 1e9, hmax = 0;
    Pose prev = traj.pose(-dt);
    Eigen::Vector3d w_prev = traj.body_rate_rps(-dt);
    for (double t = 0; t <= 20; t += dt) {
      const Pose p = traj.pose(t);
      max_speed = std::max(max_speed, (p.centre_w - prev.centre_w).head<2>().norm() / dt);
      max_tilt = std::max(max_tilt, std::acos(p.world_R_cam()(2, 2)));
      const Eigen::Vector3d w = traj.body_rate_rps(t);
      max_jump = std::max(max_jump, (w - w_prev).norm());
      hmin = std::min(hmin, p.height_m());
      hmax = std::max(hmax, p.height_m());
      prev = p;
      w_prev = w;
    }
    CHECK((traj.pose(0.0).centre_w - traj.pose(-0.1).centre_w).norm() < 1e-3);
    CHECK(max_jump < 0.2);  // rad/s between frames: no discontinuity in the attitude
    if (info.name == "squares") {
      CHECK(max_speed == Approx(0.5).epsilon(0.02));
      CHECK(max_tilt < 1e-6);
      CHECK(hmin == Approx(1.0));
    } else if (info.name == "circles") {
      CHECK(max_speed == Approx(0.6).epsilon(0.02));
      CHECK(hmax == Approx(0.8));
    } else if (info.name == "hover") {
      CHECK(max_speed < 0.1);
      CHECK(max_tilt < 4.0 * M_PI / 180);
      CHECK(std::abs(wrap_angle(traj.pose(20).yaw_rad - M_PI)) < 1e-9);
    } else if (info.name == "flight") {
      CHECK(max_speed > 1.5);
      CHECK(max_speed < 2.5);
      CHECK(max_tilt > 5.0 * M_PI / 180);
      CHECK(hmax > 2.3);
    }
  }
  CHECK_THROWS_WITH(make_preset("loops", 10), Catch::Contains("squares"));
  CHECK_THROWS(make_preset("hover", 0));
}

TEST_CASE("trajectory files: waypoints, stops, given attitude, errors", "[sim][trajectory]") {
  SECTION("waypoints are passed through; a repeated waypoint is a stop") {
    const std::string path = write_file("w.csv",
                                        "t_s,x_m,y_m,height_m,yaw_rad,comment\n"
                                        "0,0,0,1,0,1\n2,1,0,1,0,2\n4,1,0,1,0,3\n6,1,1,1.5,1.5,4\n8,0,1,1,3.1,5\n");
    const Trajectory traj = load_trajectory(path, Attitude::level);
    CHECK(traj.duration_s() == 8);
    CHECK((traj.pose(6).centre_w - Eigen::Vector3d(1, 1, -1.5)).norm() < 1e-12);
    CHECK(traj.pose(6).yaw_rad == Approx(1.5));
    // At rest at the stop (2 s to 4 s: the same waypoint twice).
    CHECK((traj.pose(2.001).centre_w - traj.pose(2.0).centre_w).norm() < 1e-6);
    CHECK((traj.pose(3.0).centre_w - Eigen::Vector3d(1, 0, -1)).norm() < 1e-12);
    CHECK(traj.pose(5).roll_rad == 0.0);
  }
  SECTION("yaw is unwrapped across ±π") {
    const std::string path = write_file("y.csv", "t_s,x_m,y_m,height_m,yaw_rad\n0,0,0,1,3.0\n1,0,0,1,-3.0\n");
    const Trajectory traj = load_trajectory(path);
    CHECK(traj.pose(0.5).yaw_rad == Approx(M_PI).margin(1e-9));
  }
  SECTION("a truth.csv re-renders with its own attitude") {
    const std::string path =
        write_file("truth.csv", "t_s,x_m,y_m,height_m,roll_rad,pitch_rad,yaw_rad\n0,0,0,1,0.1,-0.05,0\n1,0.5,0,1,0.1,-0.05,0\n");
    const Trajectory traj = load_trajectory(path);
    CHECK(traj.pose(0.5).roll_rad == Approx(0.1));
    CHECK(traj.pose(0.5).pitch_rad == Approx(-0.05));
  }
  SECTION("errors name the file and line") {
    CHECK_THROWS_WITH(load_trajectory(write_file("a.csv", "t_s,x_m,y_m,yaw_rad\n0,0,0,0\n")),
                      Catch::Contains("a.csv:1") && Catch::Contains("height_m"));
    CHECK_THROWS_WITH(load_trajectory(write_file("b.csv", "t_s,x_m,y_m,height_m,yaw_rad\n0,0,0,1,0\n1,0,0,1,0\n1,0,0,1,0\n")),
                      Catch::Contains("b.csv:4") && Catch::Contains("increase"));
    CHECK_THROWS_WITH(load_trajectory(write_file("c.csv", "t_s,x_m,y_m,height_m,yaw_rad\n0,0,0,1,0\n1,0,x,1,0\n")),
                      Catch::Contains("c.csv:3") && Catch::Contains("y_m"));
    CHECK_THROWS_WITH(load_trajectory(write_file("d.csv", "t_s,x_m,y_m,height_m,yaw_rad\n0,0,0,-1,0\n1,0,0,1,0\n")),
                      Catch::Contains("d.csv:2") && Catch::Contains("height_m"));
    CHECK_THROWS_WITH(load_trajectory(write_file("e.csv", "t_s,x_m,y_m,height_m,yaw_rad\n0,0,0,1,0\n")),
                      Catch::Contains("two waypoints"));
    CHECK_THROWS_WITH(load_trajectory("/nonexistent/f.csv"), Catch::Contains("/nonexistent/f.csv"));
  }
}

TEST_CASE("dense waypoints of a smooth flight give a smooth tilt (no knot-rate vibration)", "[sim][trajectory]") {
  // A circle of 2 m radius at 2 m/s (centripetal 2 m/s², a multirotor tilt of atan(2/g) = 11.5°),
  // written as waypoints every 50 ms and entered from rest over 2 s. In the cruise the tilt
  // must be the analytic one; knots with inconsistent derivatives gave ±1.5° at 20 Hz.
  const double r = 2.0, v = 2.0, ramp = 2.0, T = 12.0;
  std::string text = "t_s,x_m,y_m,height_m,yaw_rad\n";
  for (int k = 0; k <= int(T / 0.05); ++k) {
    const double t = 0.05 * k;
    // Arc length of a C2 ramp to speed v (move_profile's shape), then cruise.
    const double s = v * (T - ramp) * move_profile(t, T, ramp);
    char line[160];
    std::snprintf(line, sizeof line, "%.3f,%.9f,%.9f,1.5,%.9f\n", t, r * std::sin(s / r), r * (1 - std::cos(s / r)), s / r);
    text += line;
  }
  const Trajectory traj = load_trajectory(write_file("circle.csv", text), Attitude::multirotor);
  const double expected = std::atan(v * v / r / 9.80665);
  double worst = 0, worst_rate = 0;
  for (double t = 3.0; t < 9.0; t += 0.01) {
    const Pose p = traj.pose(t);
    worst = std::max(worst, std::abs(std::acos(p.world_R_cam()(2, 2)) - expected));
    // Roll/pitch rates stay those of a steady turn: the body rate about x/y is tiny.
    const Eigen::Vector3d w = traj.body_rate_rps(t);
    worst_rate = std::max(worst_rate, w.head<2>().norm());
  }
  INFO("worst tilt error " << worst * 180 / M_PI << " deg, worst x/y rate " << worst_rate * 180 / M_PI << " deg/s");
  CHECK(worst < 0.1 * M_PI / 180);
  // A steady banked turn at ω = 1 rad/s: the body x/y rate is ω·sin(tilt) ≈ 0.2 rad/s (yaw rate seen
  // in the tilted frame) — bounded, no vibration on top.
  CHECK(worst_rate < 1.0 * std::sin(expected) + 0.02);
}
