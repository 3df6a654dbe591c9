#include "egoflow/mavlink/connection.hpp"

#include <chrono>
#include <cmath>

#include "egoflow/clock.hpp"
#include "egoflow/pipeline/rotation.hpp"

namespace egoflow::mavlink {

namespace {
constexpr std::uint8_t kAutopilotComponent = 1;  // MAV_COMP_ID_AUTOPILOT1
constexpr std::uint8_t kDownward = 25;           // MAV_SENSOR_ROTATION_PITCH_270

// The autopilot's roll and pitch (NED, body FRD) as the estimator's: the camera's attitude
// camera→world = Ry(pitch)·Rx(roll) on the camera-world axes, through the mount.
AttitudeSample camera_attitude(double t, double roll, double pitch, const Eigen::Matrix3d& C) {
  const Eigen::Matrix3d R = C * rotation_from_rpy(roll, pitch, 0.0) * C.transpose();
  return AttitudeSample{t, std::atan2(R(2, 1), R(2, 2)), std::asin(std::clamp(-R(2, 0), -1.0, 1.0))};
}
}  // namespace

std::string describe(const LinkHealth& h, double now_s) {
  std::string s;
  if (h.autopilot_sysid < 0)
    s = "no heartbeat";
  else if (now_s - h.last_heartbeat_s > 3.0)
    s = "heartbeat lost";
  else
    s = h.synced ? "ok" : "ok (no timesync yet)";
  const ParseStats& p = h.parse;
  if (p.crc_errors || p.v1_frames || p.unknown || p.skipped_bytes || p.bad_length || h.wrong_orientation)
    s += "; skipped " + std::to_string(p.crc_errors) + " CRC errors, " + std::to_string(p.v1_frames) + " MAVLink 1 frames, " +
         std::to_string(p.unknown) + " unknown messages, " + std::to_string(p.skipped_bytes) + " stray bytes, " +
         std::to_string(h.wrong_orientation) + " non-downward ranges";
  if (h.offset_jumps) s += "; " + std::to_string(h.offset_jumps) + " clock jumps";
  if (h.ned_withheld)
    s += "; VISION_SPEED_ESTIMATE withheld " + std::to_string(h.ned_withheld) +
         " times: no autopilot yaw (ATTITUDE) at the estimate's time";
  return s;
}

Connection::Connection(std::unique_ptr<Link> link, const ConnectionOptions& opt) : link_(std::move(link)), opt_(opt) {}

Connection::~Connection() {
  stop_ = true;
  if (reader_.joinable()) reader_.join();
}

void Connection::start_reader() {
  if (reader_.joinable()) return;
  reader_ = std::thread([this] {
    while (!stop_) {
      poll();
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
    }
  });
}

double Connection::now_s() const { return monotonic_s() - opt_.clock_origin_s; }

void Connection::poll() {
  std::uint8_t buf[2048];
  for (int i = 0; i < 64; ++i) {
    const std::size_t n = link_->receive(buf, sizeof buf);
    if (n == 0) break;
    const double arrival = now_s();
    std::lock_guard<std::mutex> l(m_);
    parser_.feed(buf, n, [&](const Packet& p) { handle(p, arrival); });
    health_.parse = parser_.stats();
  }
  // Ask the autopilot's time once a second, once there is an autopilot to ask.
  const double now = now_s();
  bool ask = false;
  {
    std::lock_guard<std::mutex> l(m_);
    ask = health_.autopilot_sysid >= 0 && now - last_request_s_ >= opt_.timesync_period_s;
    if (ask) last_request_s_ = now;
  }
  if (ask) send(msg::timesync, pack_timesync(0, std::int64_t(std::llround(now * 1e9))));
}

bool Connection::send(std::uint32_t msgid, const Payload& p) {
  std::lock_guard<std::mutex> l(m_);
  return send_locked(msgid, p);
}

bool Connection::send_locked(std::uint32_t msgid, const Payload& p) {
  std::uint8_t frame[kMaxFrame];
  const int sys = opt_.system_id >= 0 ? opt_.system_id : health_.autopilot_sysid >= 0 ? health_.autopilot_sysid : 1;
  const std::size_t n = encode_v2(frame, seq_++, std::uint8_t(sys), opt_.component_id, msgid, p);
  const bool ok = link_->send(frame, n);
  health_.send_errors += !ok;
  return ok;
}

void Connection::on_gyro(std::function<void(const GyroSample&)> f) {
  std::lock_guard<std::mutex> l(m_);
  gyro_ = std::move(f);
}
void Connection::on_attitude(std::function<void(const AttitudeSample&)> f) {
  std::lock_guard<std::mutex> l(m_);
  attitude_ = std::move(f);
}
void Connection::on_range(std::function<void(const RangeSample&)> f) {
  std::lock_guard<std::mutex> l(m_);
  range_ = std::move(f);
}

void Connection::add_yaw(double t, double yaw) {
  if (!std::isfinite(t) || !std::isfinite(yaw)) return;
  if (yaw_count_ && t <= yaw_[(yaw_head_ + yaw_count_ - 1) % yaw_.size()].t_s) return;  // out of order: the newer stands
  if (yaw_count_ == yaw_.size()) {
    yaw_head_ = (yaw_head_ + 1) % yaw_.size();
    --yaw_count_;
  }
  yaw_[(yaw_head_ + yaw_count_) % yaw_.size()] = {t, yaw};
  ++yaw_count_;
  ++health_.yaw_samples;
}

bool Connection::autopilot_yaw(double t, double& yaw) const {
  std::lock_guard<std::mutex> l(m_);
  if (yaw_count_ == 0) return false;
  const auto at = [&](std::size_t i) { return yaw_[(yaw_head_ + i) % yaw_.size()]; };
  const auto wrap = [](double a) { return std::remainder(a, 2 * M_PI); };
  // Linear in the shorter way round between a and b, at t (beyond b only by the extrapolation limit).
  const auto between = [&](const YawSample& a, const YawSample& b) {
    if (b.t_s - a.t_s > 1.0) return false;  // a hole in the stream: how it turned there is not known
    yaw = wrap(a.yaw_rad + wrap(b.yaw_rad - a.yaw_rad) * (t - a.t_s) / (b.t_s - a.t_s));
    return true;
  };
  constexpr double kExtrapolate_s = 0.2;
  const YawSample last = at(yaw_count_ - 1);
  if (t >= last.t_s) {
    if (t - last.t_s > kExtrapolate_s) return false;
    if (yaw_count_ == 1) {
      yaw = last.yaw_rad;
      return true;
    }
    const YawSample prev = at(yaw_count_ - 2);
    if (last.t_s - prev.t_s > 1.0) {  // too far apart to say how fast it turns
      yaw = last.yaw_rad;
      return true;
    }
    return between(prev, last);
  }
  if (t < at(0).t_s) return false;  // older than anything kept
  for (std::size_t i = yaw_count_ - 1; i > 0; --i)
    if (at(i - 1).t_s <= t) return between(at(i - 1), at(i));
  return false;
}

void Connection::note_ned_withheld() {
  std::lock_guard<std::mutex> l(m_);
  ++health_.ned_withheld;
}

LinkHealth Connection::health() const {
  std::lock_guard<std::mutex> l(m_);
  return health_;
}

double Connection::local_time(double remote_s, double arrival_s) const {
  return health_.synced ? remote_s - health_.offset_s : arrival_s;
}

// Called with m_ held.
void Connection::handle(const Packet& p, double arrival) {
  const Payload& d = p.payload;
  const bool from_autopilot = health_.autopilot_sysid < 0 || p.sysid == health_.autopilot_sysid;
  switch (p.msgid) {
    case msg::heartbeat:
      if (p.compid == kAutopilotComponent) {
        health_.autopilot_sysid = p.sysid;
        health_.last_heartbeat_s = arrival;
      }
      return;
    case msg::timesync: {
      const std::int64_t tc1 = d.get<std::int64_t>(0), ts1 = d.get<std::int64_t>(8);
      if (tc1 == 0) {  // the autopilot asks our time: answer
        send_locked(msg::timesync, pack_timesync(std::int64_t(std::llround(arrival * 1e9)), ts1));
        return;
      }
      // The answer to our request: ts1 is our time when we asked, tc1 the autopilot's on answering.
      const double asked = double(ts1) * 1e-9;
      if (std::abs(asked - last_request_s_) > 1e-6 || arrival < asked) return;  // not our last request
      const double offset = double(tc1) * 1e-9 - 0.5 * (asked + arrival);
      if (!health_.synced) {
        health_.offset_s = offset;
        health_.synced = true;
      } else if (std::abs(offset - health_.offset_s) > 0.010) {
        health_.offset_s = offset;  // a jump (the autopilot rebooted): follow it, and say so
        ++health_.offset_jumps;
      } else {
        health_.offset_s += 0.1 * (offset - health_.offset_s);  // smooth the round trips' jitter
      }
      return;
    }
    default:
      break;
  }
  if (!from_autopilot) return;
  const Eigen::Matrix3d& C = opt_.camera_R_body;
  switch (p.msgid) {
    case msg::highres_imu:
    case msg::scaled_imu:
    case msg::attitude: {
      // The IMU's temperature (OPTICAL_FLOW_RAD carries the gyro's): HIGHRES_IMU's float °C;
      // SCALED_IMU's extension in cdegC, where 0 means "not provided".
      if (p.msgid == msg::highres_imu) {
        health_.imu_temperature_c = d.get<float>(56);
      } else if (p.msgid == msg::scaled_imu) {
        const std::int16_t cdeg = d.get<std::int16_t>(22);
        if (cdeg != 0) health_.imu_temperature_c = 0.01 * cdeg;
      }
      if (p.msgid == msg::attitude) {
        const double t = local_time(d.get<std::uint32_t>(0) * 1e-3, arrival);
        add_yaw(t, d.get<float>(12));
        if (attitude_) attitude_(camera_attitude(t, d.get<float>(4), d.get<float>(8), C));
      }
      if (!gyro_) return;
      if (gyro_kind_ < 0) gyro_kind_ = int(p.msgid);
      if (gyro_kind_ != int(p.msgid)) return;
      Eigen::Vector3d w;
      double t;
      if (p.msgid == msg::highres_imu) {
        t = local_time(double(d.get<std::uint64_t>(0)) * 1e-6, arrival);
        w = Eigen::Vector3d(d.get<float>(20), d.get<float>(24), d.get<float>(28));
      } else if (p.msgid == msg::scaled_imu) {
        t = local_time(d.get<std::uint32_t>(0) * 1e-3, arrival);
        w = 1e-3 * Eigen::Vector3d(d.get<std::int16_t>(10), d.get<std::int16_t>(12), d.get<std::int16_t>(14));
      } else {
        t = local_time(d.get<std::uint32_t>(0) * 1e-3, arrival);
        w = Eigen::Vector3d(d.get<float>(16), d.get<float>(20), d.get<float>(24));
      }
      gyro_(GyroSample{t, C * w});
      return;
    }
    case msg::attitude_quaternion: {
      const Eigen::Quaterniond q(d.get<float>(4), d.get<float>(8), d.get<float>(12), d.get<float>(16));
      const Eigen::Matrix3d R = q.normalized().toRotationMatrix();  // body FRD → NED
      const double t = local_time(d.get<std::uint32_t>(0) * 1e-3, arrival);
      add_yaw(t, std::atan2(R(1, 0), R(0, 0)));
      if (!attitude_) return;
      const double roll = std::atan2(R(2, 1), R(2, 2)), pitch = std::asin(std::clamp(-R(2, 0), -1.0, 1.0));
      attitude_(camera_attitude(t, roll, pitch, C));
      return;
    }
    case msg::distance_sensor: {
      if (!range_) return;
      if (d.get<std::uint8_t>(12) != kDownward) {
        ++health_.wrong_orientation;
        return;
      }
      const std::uint8_t quality = d.get<std::uint8_t>(38);
      RangeSample r{local_time(d.get<std::uint32_t>(0) * 1e-3, arrival), d.get<std::uint16_t>(8) * 0.01, RangeStatus::good};
      if (quality == 1) r.status = RangeStatus::garbled;  // the autopilot says: invalid
      range_(r);
      return;
    }
    default:
      return;
  }
}

}  // namespace egoflow::mavlink
