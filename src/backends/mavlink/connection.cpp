#include "egoflow/mavlink/connection.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstring>
#include <fstream>

#include "egoflow/clock.hpp"
#include "egoflow/core/geometry/rotation.hpp"
#include "egoflow/runtime/source.hpp"

namespace egoflow::mavlink {

namespace {
constexpr std::uint8_t kDownward = 25;  // MAV_SENSOR_ROTATION_PITCH_270
constexpr std::uint64_t kMinute = 60 * kSigningTicksPerS;
constexpr std::uint64_t kLease = 10 * kSigningTicksPerS;  // how far ahead the kept timestamp is written

// A HEARTBEAT from a flight controller: MAV_AUTOPILOT not INVALID (8, what every other component
// sends), and a vehicle type, not a ground station, companion, gimbal, camera or other peripheral.
bool autopilot_heartbeat(const Payload& d) {
  const std::uint8_t type = d.get<std::uint8_t>(4), autopilot = d.get<std::uint8_t>(5);
  if (autopilot == 8) return false;
  switch (type) {
    case 6:   // GCS
    case 18:  // ONBOARD_CONTROLLER
    case 26:  // GIMBAL
    case 27:  // ADSB
    case 30:  // CAMERA
    case 31:  // CHARGING_STATION
    case 32:  // FLARM
    case 33:  // SERVO
    case 34:  // ODID
    case 36:  // BATTERY
    case 37:  // PARACHUTE
    case 38:  // LOG
    case 39:  // OSD
    case 40:  // IMU
    case 41:  // GPS
    case 42:  // WINCH
      return false;
    default:
      return true;
  }
}

// The kept signing timestamp: one decimal number; 0 when there is no file yet.
std::uint64_t read_kept_timestamp(const std::string& path) {
  if (path.empty()) return 0;
  std::ifstream f(path);
  if (!f) return 0;
  std::string line;
  std::getline(f, line);
  char* end = nullptr;
  errno = 0;
  const unsigned long long v = std::strtoull(line.c_str(), &end, 10);
  if (line.empty() || errno || *end != '\0')
    throw runtime::SourceError(path + ":1: expected the last MAVLink signing timestamp (a decimal number), found '" + line +
                               "' (delete the file to start from the wall clock)");
  return v;
}

// The autopilot's roll and pitch (NED, body FRD) as the estimator's: the camera's attitude
// camera→world = Ry(pitch)·Rx(roll) on the camera-world axes, through the mount.
AttitudeSample camera_attitude(double t, double roll, double pitch, const Eigen::Matrix3d& C) {
  const Eigen::Matrix3d R = C * rotation_from_rpy(roll, pitch, 0.0) * C.transpose();
  return AttitudeSample{t, std::atan2(R(2, 1), R(2, 2)), std::asin(std::clamp(-R(2, 0), -1.0, 1.0))};
}
}  // namespace

void set_signing_key_file(ConnectionOptions& o, const std::string& key_file, const std::string& timestamp_file) {
  o.signing_key = read_signing_key(key_file);
  o.signing_timestamp_path = timestamp_file.empty() ? key_file + ".timestamp" : timestamp_file;
}

void set_trust(ConnectionOptions& o, int autopilot_system_id, int autopilot_component_id, int signing_link_id,
               const std::string& key_file, const std::string& timestamp_file) {
  if (autopilot_system_id > 0) o.autopilot_system_id = autopilot_system_id;
  if (autopilot_component_id > 0) o.autopilot_component_id = autopilot_component_id;
  if (signing_link_id >= 0) o.signing_link_id = std::uint8_t(signing_link_id);
  if (!key_file.empty()) set_signing_key_file(o, key_file, timestamp_file);
}

std::string short_status(const LinkHealth& h) {
  std::string s = h.autopilot_sysid < 0 ? "no heartbeat" : h.signing ? "signed" : "ok";
  if (h.unsigned_packets || h.bad_signatures || h.replayed || h.too_far_ahead || h.other_address)
    s += " dropped " + std::to_string(h.unsigned_packets) + " unsigned " + std::to_string(h.bad_signatures) + " bad-signature " +
         std::to_string(h.replayed) + " replayed " + std::to_string(h.too_far_ahead) + " ahead " +
         std::to_string(h.other_address) + " other-address";
  if (h.impostor_heartbeats) s += " IMPOSTOR";
  return s;
}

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
  if (h.unsigned_packets || h.bad_signatures || h.replayed || h.too_far_ahead)
    s += "; dropped " + std::to_string(h.unsigned_packets) + " unsigned, " + std::to_string(h.bad_signatures) +
         " bad signatures, " + std::to_string(h.replayed) + " replayed, " + std::to_string(h.too_far_ahead) + " too far ahead";
  if (h.before_heartbeat || h.other_systems || h.other_address)
    s += "; ignored " + std::to_string(h.before_heartbeat) + " before the autopilot's HEARTBEAT, " +
         std::to_string(h.other_systems) + " from other systems, " + std::to_string(h.other_address) + " from another address";
  if (h.impostor_heartbeats)
    s += "; " + std::to_string(h.impostor_heartbeats) + " HEARTBEATs as the autopilot (system " +
         std::to_string(h.autopilot_sysid) + ") from " + h.impostor_address + ", not " + h.autopilot_address + ": not followed";
  if (!h.timestamp_warning.empty()) s += "; " + h.timestamp_warning;
  return s;
}

Connection::Connection(std::unique_ptr<Link> link, const ConnectionOptions& opt) : link_(std::move(link)), opt_(opt) {
  if (opt_.signing_key) {
    signer_ = std::make_unique<Signer>(*opt_.signing_key);
    parser_.verify_with(signer_.get());
    health_.signing = true;
    // Never at or below what was signed before a restart: the kept lease, or the wall clock if later.
    timestamp_ = std::max(signing_clock_now(), read_kept_timestamp(opt_.signing_timestamp_path));
    if (opt_.signing_timestamp_path.empty())
      health_.timestamp_warning = "the signing timestamp is not kept: after a restart only the wall clock orders the packets";
    keep_timestamp();
  }
}

std::uint64_t Connection::next_timestamp() {
  timestamp_ = std::max(timestamp_ + 1, signing_clock_now());
  if (timestamp_ >= timestamp_lease_) keep_timestamp();
  return timestamp_;
}

// Writes timestamp_ + kLease (whole, synced, renamed into place): a restart starts above anything
// signed until then. Once per 10 s of signing.
void Connection::keep_timestamp() {
  timestamp_lease_ = timestamp_ + kLease;
  const std::string& path = opt_.signing_timestamp_path;
  if (path.empty()) return;
  const std::string tmp = path + ".tmp";
  const std::string text = std::to_string(timestamp_lease_) + "\n";
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0600);
  bool ok = fd >= 0 && ::write(fd, text.data(), text.size()) == ssize_t(text.size()) && ::fdatasync(fd) == 0;
  const int err = errno;
  if (fd >= 0) ::close(fd);
  ok = ok && std::rename(tmp.c_str(), path.c_str()) == 0;
  if (!ok && health_.timestamp_warning.empty())
    health_.timestamp_warning = "cannot keep the signing timestamp in " + path + " (" + std::strerror(err ? err : errno) +
                                "): after a restart only the wall clock orders the packets";
}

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
    Address from;
    const std::size_t n = link_->receive(buf, sizeof buf, from);
    if (n == 0) break;
    const double arrival = now_s();
    std::lock_guard<std::mutex> l(m_);
    from_ = from;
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
  const std::size_t n = signer_ ? encode_v2_signed(frame, seq_++, std::uint8_t(sys), opt_.component_id, msgid, p, *signer_,
                                                   opt_.signing_link_id, next_timestamp())
                                : encode_v2(frame, seq_++, std::uint8_t(sys), opt_.component_id, msgid, p);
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

Connection::Clock Connection::clock() const {
  std::lock_guard<std::mutex> l(m_);
  return Clock{health_.synced, health_.offset_s, health_.imu_temperature_c};
}

LinkHealth Connection::health() const {
  std::lock_guard<std::mutex> l(m_);
  return health_;
}

double Connection::local_time(double remote_s, double arrival_s) const {
  return health_.synced ? remote_s - health_.offset_s : arrival_s;
}

// With m_ held. A good signature, newer than its stream's last and at most a minute ahead of the
// local timestamp (the wall clock, or the newest sent or taken); a new stream at most a minute
// behind it (mavlink.io's rules). The stream's and the local timestamp move to it.
bool Connection::accept_signature(const Packet& p) {
  if (p.signature == Packet::Signature::bad) return ++health_.bad_signatures, false;
  if (p.signature != Packet::Signature::good) return ++health_.unsigned_packets, false;
  const std::uint64_t ts = p.sign_timestamp, now = std::max(timestamp_, signing_clock_now());
  if (ts > now + kMinute) return ++health_.too_far_ahead, false;
  Stream* s = nullptr;
  for (std::size_t i = 0; i < stream_count_; ++i)
    if (streams_[i].sysid == p.sysid && streams_[i].compid == p.compid && streams_[i].link_id == p.link_id) s = &streams_[i];
  if (s && ts <= s->last) return ++health_.replayed, false;
  if (!s) {
    if (ts + kMinute < now) return ++health_.replayed, false;
    if (stream_count_ < streams_.size()) {
      s = &streams_[stream_count_++];
    } else {  // the least recently heard stream gives way
      s = &streams_[0];
      for (Stream& x : streams_)
        if (x.used < s->used) s = &x;
    }
    *s = Stream{p.sysid, p.compid, p.link_id, 0, 0};
  }
  s->last = ts;
  s->used = ++stream_clock_;
  timestamp_ = std::max(timestamp_, ts);
  return true;
}

// With m_ held: whether a packet may be used. HEARTBEATs pass (handle() decides who the autopilot
// is); anything else only from the autopilot's system and component, from its address.
bool Connection::accept(const Packet& p) {
  if (signer_ && !accept_signature(p)) return false;
  if (p.msgid == msg::heartbeat) return true;
  if (health_.autopilot_sysid < 0) return ++health_.before_heartbeat, false;
  if (p.sysid != health_.autopilot_sysid || p.compid != health_.autopilot_compid) return ++health_.other_systems, false;
  if (from_ != autopilot_) return ++health_.other_address, false;
  return true;
}

// Called with m_ held.
void Connection::handle(const Packet& p, double arrival) {
  if (!accept(p)) return;
  const Payload& d = p.payload;
  switch (p.msgid) {
    case msg::heartbeat: {
      if (!autopilot_heartbeat(d)) return;  // a ground station, a companion: heard, not followed
      const bool ids =
          p.compid == opt_.autopilot_component_id && (opt_.autopilot_system_id < 0 || p.sysid == opt_.autopilot_system_id);
      if (!ids || (health_.autopilot_sysid >= 0 && p.sysid != health_.autopilot_sysid)) {
        ++health_.other_systems;  // another vehicle's autopilot, or one not configured
        return;
      }
      if (health_.autopilot_sysid < 0) {  // the autopilot: these ids, this address, from now on
        health_.autopilot_sysid = p.sysid;
        health_.autopilot_compid = p.compid;
        autopilot_ = from_;
        health_.autopilot_address = to_string(from_);
        link_->send_only_to(from_);
      } else if (from_ != autopilot_) {  // the autopilot's ids from elsewhere: reported, not followed
        ++health_.impostor_heartbeats;
        health_.impostor_address = to_string(from_);
        return;
      }
      health_.last_heartbeat_s = arrival;
      return;
    }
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
