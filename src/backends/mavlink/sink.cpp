#include "egoflow/mavlink/sink.hpp"

#include <cmath>
#include <cstring>
#include <limits>

#include "egoflow/clock.hpp"
#include "egoflow/core/geometry/rotation.hpp"
#include "egoflow/mavlink/connection.hpp"
#include "egoflow/runtime/registry.hpp"

namespace egoflow::mavlink {

using runtime::SourceError;

namespace {
constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();
constexpr std::uint8_t kMavFrameBodyFrd = 12, kMavFrameLocalFrd = 20, kMavEstimatorTypeVio = 3;
constexpr std::uint8_t kMavStateActive = 4;
constexpr std::uint8_t kMavDistanceSensorUltrasound = 1, kMavSensorRotationPitch270 = 25;
}  // namespace

Profile parse_profile(const std::string& s) {
  if (s == "px4") return Profile::px4;
  if (s == "ardupilot") return Profile::ardupilot;
  if (s == "all") return Profile::all;
  throw SourceError("mavlink profile '" + s + "': expected px4, ardupilot or all");
}

FlowReport make_report(const EgoMotionEstimate& e, const Eigen::Matrix3d& camera_R_body, const double* autopilot_yaw_rad) {
  FlowReport r;
  r.valid = e.valid;
  r.time_usec = std::uint64_t(std::llround(std::max(0.0, e.t_s) * 1e6));
  r.integration_time_us = std::uint32_t(std::llround(std::max(0.0, e.dt_s) * 1e6));
  // The estimate's velocity is on the level camera axes in the interval's middle heading; the
  // camera's own axes are the level ones tilted by the attitude used (camera → level = Ry·Rx).
  const Eigen::Matrix3d level_R_camera = rotation_from_rpy(e.roll_rad, e.pitch_rad, 0.0);
  const Eigen::Matrix3d body_R_camera = camera_R_body.transpose();
  const Eigen::Vector3d v_level(e.velocity_mps.x(), e.velocity_mps.y(), e.vz_mps);
  const Eigen::Vector3d v_body = body_R_camera * level_R_camera.transpose() * v_level;
  Eigen::Matrix3d cov_level = Eigen::Matrix3d::Zero();
  cov_level.topLeftCorner<2, 2>() = e.velocity_cov;
  cov_level(2, 2) = 0.25;  // vz is the height filter's; its variance is not modelled: 0.5 m/s σ
  const Eigen::Matrix3d M = body_R_camera * level_R_camera.transpose();
  r.velocity_body_mps = v_body.cast<float>();
  r.velocity_cov_body = (M * cov_level * M.transpose()).cast<float>();
  // NED: the level body axes (the camera's level axes through the mounting's yaw) turned by the
  // autopilot's yaw, the one its EKF navigates in; both yaw about down.
  if (autopilot_yaw_rad) {
    const Eigen::Matrix3d N = rot_z(*autopilot_yaw_rad) * body_R_camera;
    r.velocity_ned_mps = (N * v_level).cast<float>();
    r.velocity_cov_ned = (N * cov_level * N.transpose()).cast<float>();
    r.has_ned = true;
  }
  r.yaw_rate_rps = float(e.yaw_rate_rps);
  const double cos_tilt = std::cos(e.roll_rad) * std::cos(e.pitch_rad);
  const double d = e.height_m / std::max(0.1, cos_tilt);
  r.distance_m = float(d);
  const bool gyro = !(e.flags & flag_gyro_uncompensated);
  const Eigen::Vector3d g = body_R_camera * e.gyro_delta_rad;
  r.gyro_x = gyro ? float(g.x()) : kNaN;
  r.gyro_y = gyro ? float(g.y()) : kNaN;
  r.gyro_z = gyro ? float(g.z()) : kNaN;
  // Flow about the body axes (PX4's sign): moving +x gives +y flow, moving +y gives −x flow, and a
  // rotation adds itself. Without a gyro only the translational part is known.
  const double dt = e.dt_s;
  const double rx = gyro ? g.x() : 0.0, ry = gyro ? g.y() : 0.0;
  r.integrated_x = d > 0 ? float(rx - v_body.y() * dt / d) : 0.0f;
  r.integrated_y = d > 0 ? float(ry + v_body.x() * dt / d) : 0.0f;
  r.quality = e.valid ? std::max<std::uint8_t>(1, e.quality) : 0;
  r.quality_pct = std::uint8_t(std::lround(100.0 * r.quality / 255.0));
  if (e.valid && r.quality_pct == 0) r.quality_pct = 1;
  return r;
}

Payload pack_optical_flow_rad(const FlowReport& r, std::uint8_t sensor_id) {
  Payload p;
  p.size = payload_length(msg::optical_flow_rad);
  p.put<std::uint64_t>(0, r.time_usec);
  p.put<std::uint32_t>(8, r.integration_time_us);
  p.put<float>(12, r.valid ? r.integrated_x : 0.0f);
  p.put<float>(16, r.valid ? r.integrated_y : 0.0f);
  p.put<float>(20, r.gyro_x);
  p.put<float>(24, r.gyro_y);
  p.put<float>(28, r.gyro_z);
  p.put<std::uint32_t>(32, 0);  // time since the distance was sampled: not known here
  p.put<float>(36, r.distance_m > 0 ? r.distance_m : -1.0f);
  // temperature, cdegC (0 when unknown: the message has no "unknown" value)
  p.put<std::int16_t>(40, std::isfinite(r.temperature_c)
                              ? std::int16_t(std::clamp(std::lround(100.0 * double(r.temperature_c)), -32767L, 32767L))
                              : std::int16_t(0));
  p.put<std::uint8_t>(42, sensor_id);
  p.put<std::uint8_t>(43, r.quality);
  return p;
}

Payload pack_optical_flow(const FlowReport& r, std::uint8_t sensor_id) {
  Payload p;
  p.size = payload_length(msg::optical_flow);
  const float dt = float(r.integration_time_us) * 1e-6f;
  p.put<std::uint64_t>(0, r.time_usec);
  p.put<float>(8, r.valid ? r.velocity_body_mps.x() : 0.0f);
  p.put<float>(12, r.valid ? r.velocity_body_mps.y() : 0.0f);
  p.put<float>(16, r.distance_m > 0 ? r.distance_m : -1.0f);
  p.put<std::int16_t>(20, 0);  // flow_x/y in dpix: ArduPilot does not convert them; the rates are used
  p.put<std::int16_t>(22, 0);
  p.put<std::uint8_t>(24, sensor_id);
  p.put<std::uint8_t>(25, r.quality);
  p.put<float>(26, r.valid && dt > 0 ? r.integrated_x / dt : 0.0f);
  p.put<float>(30, r.valid && dt > 0 ? r.integrated_y / dt : 0.0f);
  return p;
}

Payload pack_distance_sensor(std::uint32_t time_boot_ms, double distance_m, double min_m, double max_m, std::uint8_t quality_pct,
                             std::uint8_t id) {
  auto cm = [](double m) { return std::uint16_t(std::clamp(std::lround(m * 100.0), 0L, 65535L)); };
  Payload p;
  p.size = payload_length(msg::distance_sensor);
  p.put<std::uint32_t>(0, time_boot_ms);
  p.put<std::uint16_t>(4, cm(min_m));
  p.put<std::uint16_t>(6, cm(max_m));
  p.put<std::uint16_t>(8, cm(distance_m));
  p.put<std::uint8_t>(10, kMavDistanceSensorUltrasound);
  p.put<std::uint8_t>(11, id);
  p.put<std::uint8_t>(12, kMavSensorRotationPitch270);  // downward
  p.put<std::uint8_t>(13, 255);                         // covariance unknown
  p.put<float>(14, 0.0f);
  p.put<float>(18, 0.0f);
  p.put<float>(22, 0.0f);  // quaternion[0] = 0: no orientation quaternion (the orientation field holds)
  p.put<std::uint8_t>(38, quality_pct);
  return p;
}

Payload pack_odometry(const FlowReport& r, std::uint8_t reset_counter) {
  Payload p;
  p.size = payload_length(msg::odometry);
  p.put<std::uint64_t>(0, r.time_usec);
  for (int i = 0; i < 3; ++i) p.put<float>(8 + 4 * std::size_t(i), kNaN);  // no position
  p.put<float>(20, kNaN);                                                  // no orientation (q[0] NaN)
  for (int i = 1; i < 4; ++i) p.put<float>(20 + 4 * std::size_t(i), 0.0f);
  p.put<float>(36, r.valid ? r.velocity_body_mps.x() : kNaN);
  p.put<float>(40, r.valid ? r.velocity_body_mps.y() : kNaN);
  p.put<float>(44, r.valid ? r.velocity_body_mps.z() : kNaN);
  p.put<float>(48, kNaN);
  p.put<float>(52, kNaN);
  p.put<float>(56, r.valid ? r.yaw_rate_rps : kNaN);
  p.put<float>(60, kNaN);  // pose covariance unknown
  for (int i = 1; i < 21; ++i) p.put<float>(60 + 4 * std::size_t(i), 0.0f);
  // Velocity covariance: the upper triangle of the 6×6 (vx vy vz roll- pitch- yawspeed), row-major.
  std::size_t k = 0;
  for (int row = 0; row < 6; ++row)
    for (int col = row; col < 6; ++col, ++k) {
      float v = 0.0f;
      if (row < 3 && col < 3)
        v = r.velocity_cov_body(row, col);
      else if (row == col)
        v = kNaN;  // the rates' variances are not estimated
      p.put<float>(144 + 4 * k, r.valid ? v : kNaN);
    }
  p.put<std::uint8_t>(228, kMavFrameLocalFrd);
  p.put<std::uint8_t>(229, kMavFrameBodyFrd);
  p.put<std::uint8_t>(230, reset_counter);
  p.put<std::uint8_t>(231, kMavEstimatorTypeVio);
  p.put<std::int8_t>(232, std::int8_t(r.valid ? r.quality_pct : 0));
  return p;
}

Payload pack_vision_speed_estimate(const FlowReport& r, std::uint8_t reset_counter) {
  Payload p;
  p.size = payload_length(msg::vision_speed_estimate);
  p.put<std::uint64_t>(0, r.time_usec);
  p.put<float>(8, r.valid ? r.velocity_ned_mps.x() : kNaN);
  p.put<float>(12, r.valid ? r.velocity_ned_mps.y() : kNaN);
  p.put<float>(16, r.valid ? r.velocity_ned_mps.z() : kNaN);
  // Covariance (row-major 3×3) in NED, turned by the same rotation as the velocity.
  for (int i = 0; i < 9; ++i) p.put<float>(20 + 4 * std::size_t(i), r.valid ? r.velocity_cov_ned(i / 3, i % 3) : kNaN);
  p.put<std::uint8_t>(56, reset_counter);
  return p;
}

Payload pack_heartbeat(std::uint8_t mav_type, std::uint8_t autopilot) {
  Payload p;
  p.size = payload_length(msg::heartbeat);
  p.put<std::uint32_t>(0, 0);
  p.put<std::uint8_t>(4, mav_type);
  p.put<std::uint8_t>(5, autopilot);
  p.put<std::uint8_t>(6, 0);
  p.put<std::uint8_t>(7, kMavStateActive);
  p.put<std::uint8_t>(8, 3);  // MAVLink version
  return p;
}

Payload pack_timesync(std::int64_t tc1, std::int64_t ts1) {
  Payload p;
  p.size = payload_length(msg::timesync);
  p.put<std::int64_t>(0, tc1);
  p.put<std::int64_t>(8, ts1);
  return p;
}

// ------------------------------------------------------------------------------------ the sink

namespace {

class MavlinkSink final : public runtime::Sink {
 public:
  MavlinkSink(std::shared_ptr<Connection> c, const SinkOptions& opt) : conn_(std::move(c)), opt_(opt) {}
  void write(const EgoMotionEstimate& e) override {
    if (!conn_->reading()) conn_->poll();  // without a reader thread, the sink reads what the autopilot said
    // HEARTBEAT once a second of the sensor's clock (so a replay's stream is the same every run).
    if (!heartbeat_sent_ || std::abs(e.t_s - last_heartbeat_s_) >= 1.0) {
      send(msg::heartbeat, pack_heartbeat());
      last_heartbeat_s_ = e.t_s;
      heartbeat_sent_ = true;
    }
    // ArduPilot's EKF takes VISION_SPEED_ESTIMATE as NED, unrotated: north needs the autopilot's yaw
    // at the interval's middle. Without one the message is withheld (and counted), never guessed.
    const bool px4 = opt_.profile != Profile::ardupilot, ardu = opt_.profile != Profile::px4;
    double yaw = 0;
    const bool have_yaw = ardu && conn_->autopilot_yaw(e.t_s - 0.5 * e.dt_s, yaw);
    FlowReport r = make_report(e, opt_.camera_R_body, have_yaw ? &yaw : nullptr);
    // On the autopilot's clock once a TIMESYNC exchange has given the offset (else the sensor's).
    const Connection::Clock h = conn_->clock();
    if (h.synced) r.time_usec = std::uint64_t(std::max<std::int64_t>(0, std::llround((e.t_s + h.offset_s) * 1e6)));
    r.temperature_c = float(opt_.temperature_c ? opt_.temperature_c() : h.imu_temperature_c);
    if (px4) send(msg::optical_flow_rad, pack_optical_flow_rad(r, opt_.sensor_id));
    if (ardu) send(msg::optical_flow, pack_optical_flow(r, opt_.sensor_id));
    if (opt_.send_distance && e.height_m > 0) {
      const bool good =
          e.status != Status::no_range && e.status != Status::range_stale && e.status != Status::range_out_of_bounds;
      send(msg::distance_sensor, pack_distance_sensor(std::uint32_t(r.time_usec / 1000), r.distance_m, opt_.range_min_m,
                                                      opt_.range_max_m, good ? 100 : 1, opt_.sensor_id));
    }
    if (px4) send(msg::odometry, pack_odometry(r, 0));
    if (ardu) {
      if (r.has_ned)
        send(msg::vision_speed_estimate, pack_vision_speed_estimate(r, 0));
      else
        conn_->note_ned_withheld();
    }
  }
  std::size_t errors() const override { return errors_; }

 private:
  void send(std::uint32_t id, const Payload& p) { errors_ += !conn_->send(id, p); }
  std::shared_ptr<Connection> conn_;
  SinkOptions opt_;
  bool heartbeat_sent_ = false;
  double last_heartbeat_s_ = 0;
  std::size_t errors_ = 0;
};

}  // namespace

std::unique_ptr<runtime::Sink> mavlink_sink(std::unique_ptr<Link> link, const SinkOptions& opt) {
  ConnectionOptions co;
  co.system_id = opt.system_id;
  co.component_id = opt.component_id;
  co.camera_R_body = opt.camera_R_body;
  co.clock_origin_s = monotonic_s();
  return std::make_unique<MavlinkSink>(std::make_shared<Connection>(std::move(link), co), opt);
}

std::unique_ptr<runtime::Sink> mavlink_sink(std::shared_ptr<Connection> connection, const SinkOptions& opt) {
  return std::make_unique<MavlinkSink>(std::move(connection), opt);
}

void add_sink(runtime::SinkRegistry& reg, std::shared_ptr<Connection> connection, const SinkOptions& opt) {
  reg.outputs.add("mavlink", "mavlink", [connection, opt](const std::string&, const runtime::OpenContext&, const auto&) {
    return mavlink_sink(connection, opt);
  });
}

}  // namespace egoflow::mavlink
