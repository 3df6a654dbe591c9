#pragma once
// egoflow as an autopilot's flow and velocity sensor: the estimates as MAVLink 2 messages (a
// runtime::Sink). Per frame interval, by profile:
//   px4        OPTICAL_FLOW_RAD (106), DISTANCE_SENSOR (132), ODOMETRY (331, velocity only)
//   ardupilot  OPTICAL_FLOW (100), DISTANCE_SENSOR (132), VISION_SPEED_ESTIMATE (103)
//   all        every one of them
// plus HEARTBEAT (0) once a second and answers to the autopilot's TIMESYNC (111). docs/mavlink.md
// gives the conventions and each autopilot's parameters.
#include <Eigen/Core>
#include <cstdint>
#include <functional>
#include <limits>
#include <memory>
#include <string>

#include "egoflow/core/pipeline/estimate.hpp"
#include "egoflow/mavlink/link.hpp"
#include "egoflow/mavlink/protocol.hpp"
#include "egoflow/runtime/sink.hpp"

namespace egoflow::mavlink {

enum class Profile { px4, ardupilot, all };
/// "px4", "ardupilot" or "all"; throws runtime::SourceError otherwise.
Profile parse_profile(const std::string& s);

struct SinkOptions {
  Profile profile = Profile::all;
  int system_id = -1;               ///< −1: the autopilot's once a HEARTBEAT is heard, else 1
  std::uint8_t component_id = 191;  ///< MAV_COMP_ID_ONBOARD_COMPUTER
  /// Body FRD → camera axes (x image right, y image down, z optical axis). The default mounts the
  /// camera looking down with the image's up towards the vehicle's front.
  Eigen::Matrix3d camera_R_body = (Eigen::Matrix3d() << 0, 1, 0, -1, 0, 0, 0, 0, 1).finished();
  double range_min_m = 0.30, range_max_m = 5.00;  ///< DISTANCE_SENSOR min/max (the sonar's limits)
  bool send_distance = true;                      ///< false when the range came from the autopilot itself
  std::uint8_t sensor_id = 0;
  /// The gyro's temperature, °C, for OPTICAL_FLOW_RAD (NaN: unknown). Empty: the link's IMU
  /// temperature when the gyro is the autopilot's (HIGHRES_IMU, SCALED_IMU), else none (0 sent).
  std::function<double()> temperature_c;
};

/// One interval's quantities in the autopilot's conventions (body FRD), from which every message
/// is packed; kept apart so tests can check the conversions on their own.
struct FlowReport {
  std::uint64_t time_usec = 0;
  std::uint32_t integration_time_us = 0;
  float integrated_x = 0, integrated_y = 0;  ///< rad: (p − v_y/d)·Δt, (q + v_x/d)·Δt
  float gyro_x = 0, gyro_y = 0, gyro_z = 0;  ///< rad over the interval (NaN: no gyro)
  float distance_m = 0;                      ///< along the optical axis (the range: height / cos tilt)
  Eigen::Vector3f velocity_body_mps = Eigen::Vector3f::Zero();
  Eigen::Matrix3f velocity_cov_body = Eigen::Matrix3f::Zero();
  /// True NED: the level velocity turned by the autopilot's own yaw (north = 0); NaN without it.
  Eigen::Vector3f velocity_ned_mps = Eigen::Vector3f::Constant(std::numeric_limits<float>::quiet_NaN());
  Eigen::Matrix3f velocity_cov_ned = Eigen::Matrix3f::Constant(std::numeric_limits<float>::quiet_NaN());
  bool has_ned = false;  ///< an autopilot yaw was given
  float yaw_rate_rps = 0;
  std::uint8_t quality = 0;      ///< 0–255, 0 when invalid
  std::uint8_t quality_pct = 0;  ///< 0–100
  bool valid = false;
  float temperature_c = std::numeric_limits<float>::quiet_NaN();  ///< the gyro's, NaN: unknown (sent as 0)
};
/// `autopilot_yaw_rad`: the vehicle's yaw from north at the interval's middle, as the autopilot
/// has it (ATTITUDE); null: no NED velocity (egoflow's own heading starts at 0 wherever the vehicle
/// faces and drifts, so it is no north).
FlowReport make_report(const EgoMotionEstimate& e, const Eigen::Matrix3d& camera_R_body,
                       const double* autopilot_yaw_rad = nullptr);

/// Payloads of each message (full length; framing truncates).
Payload pack_optical_flow_rad(const FlowReport& r, std::uint8_t sensor_id);
Payload pack_optical_flow(const FlowReport& r, std::uint8_t sensor_id);
Payload pack_distance_sensor(std::uint32_t time_boot_ms, double distance_m, double min_m, double max_m, std::uint8_t quality_pct,
                             std::uint8_t id);
Payload pack_odometry(const FlowReport& r, std::uint8_t reset_counter);
Payload pack_vision_speed_estimate(const FlowReport& r, std::uint8_t reset_counter);
/// MAV_TYPE and MAV_AUTOPILOT: egoflow's own by default (an onboard controller, no autopilot).
Payload pack_heartbeat(std::uint8_t mav_type = 18, std::uint8_t autopilot = 8);
Payload pack_timesync(std::int64_t tc1, std::int64_t ts1);

/// The sink. Time: time_usec is the estimate's time (the sensor clock) plus the autopilot's clock
/// offset once a TIMESYNC exchange has given one.
std::unique_ptr<runtime::Sink> mavlink_sink(std::unique_ptr<Link> link, const SinkOptions& opt);

}  // namespace egoflow::mavlink
