#pragma once
// One MAVLink link to the autopilot, shared by the sink (what egoflow sends) and the sources (what
// it takes from the autopilot: gyro, attitude, range). It answers and sends TIMESYNC, learns the
// autopilot from its HEARTBEAT, and turns the autopilot's messages into typed samples on the
// sensor clock (CLOCK_MONOTONIC − clock_origin_s), in the camera's axes:
//   gyro      HIGHRES_IMU (105), SCALED_IMU (26, mrad/s) or ATTITUDE (30) rates, whichever comes first
//   attitude  ATTITUDE (30) or ATTITUDE_QUATERNION (31): roll and pitch in the estimator's convention
//   range     DISTANCE_SENSOR (132) facing down (orientation 25); others are counted and ignored
// A message's own time is mapped through the TIMESYNC offset once one exchange has completed;
// before that, samples are stamped on arrival.
// Who is heard (docs/mavlink.md, "Who egoflow listens to"): nothing but HEARTBEATs until an
// autopilot's HEARTBEAT (MAV_AUTOPILOT not INVALID, not a ground station) from the configured or
// autopilot component; then only that system and component, from the address it spoke from. With a
// signing key every packet sent is signed and every packet taken must carry a good signature,
// newer than the last of its stream (system, component, link) and at most a minute ahead.
#include <Eigen/Core>
#include <array>
#include <atomic>
#include <functional>
#include <limits>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>

#include "egoflow/core/sensors/samples.hpp"
#include "egoflow/mavlink/protocol.hpp"
#include "egoflow/mavlink/signing.hpp"
#include "egoflow/mavlink/sink.hpp"

namespace egoflow::mavlink {

struct ConnectionOptions {
  int system_id = -1;               ///< −1: the autopilot's once heard, else 1
  std::uint8_t component_id = 191;  ///< MAV_COMP_ID_ONBOARD_COMPUTER
  Eigen::Matrix3d camera_R_body = SinkOptions{}.camera_R_body;
  double clock_origin_s = 0;       ///< the sensor clock is CLOCK_MONOTONIC − this
  double timesync_period_s = 1.0;  ///< how often egoflow asks the autopilot's time
  int autopilot_system_id = -1;    ///< −1: the first autopilot HEARTBEAT's
  int autopilot_component_id = 1;  ///< MAV_COMP_ID_AUTOPILOT1
  /// MAVLink 2 signing: with a key, everything sent is signed and only good signatures are taken.
  std::optional<SigningKey> signing_key;
  std::uint8_t signing_link_id = 0;
  /// Where the signing timestamp is kept across restarts ("": not kept; the wall clock alone).
  std::string signing_timestamp_path;
};

/// How the link is doing (for the status line and the summary).
struct LinkHealth {
  int autopilot_sysid = -1;           ///< −1: no HEARTBEAT heard
  double last_heartbeat_s = -1;       ///< sensor clock; −1: never
  bool synced = false;                ///< a TIMESYNC exchange has completed
  double offset_s = 0;                ///< autopilot clock − sensor clock
  std::size_t offset_jumps = 0;       ///< the offset moved by more than 10 ms at once (a reboot, a reset)
  std::size_t wrong_orientation = 0;  ///< DISTANCE_SENSOR messages not facing down
  double imu_temperature_c = std::numeric_limits<double>::quiet_NaN();  ///< the last HIGHRES_IMU / SCALED_IMU one
  std::size_t send_errors = 0;
  std::size_t yaw_samples = 0;   ///< the autopilot's yaw (ATTITUDE, ATTITUDE_QUATERNION) heard
  std::size_t ned_withheld = 0;  ///< VISION_SPEED_ESTIMATEs not sent: no autopilot yaw at their time
  int autopilot_compid = -1;
  std::string autopilot_address;  ///< where its HEARTBEAT came from ("" on a serial line or a file)
  /// Dropped, by reason: before the autopilot's HEARTBEAT; other systems or components (a ground
  /// station, a companion: not the autopilot); the autopilot's ids from another address.
  std::size_t before_heartbeat = 0, other_systems = 0, other_address = 0;
  std::size_t impostor_heartbeats = 0;  ///< HEARTBEATs with the autopilot's ids from another address
  std::string impostor_address;         ///< the last one's
  bool signing = false;                 ///< a signing key is set
  /// Dropped with a key: unsigned; bad signature; replayed (not newer than its stream's last, or a
  /// new stream a minute behind); a timestamp more than a minute ahead.
  std::size_t unsigned_packets = 0, bad_signatures = 0, replayed = 0, too_far_ahead = 0;
  std::string timestamp_warning;  ///< why the signing timestamp cannot be kept ("": it can, or no key)
  ParseStats parse;
};
/// Signs with the key in `key_file` (read_signing_key: throws runtime::SourceError naming it) and
/// keeps the signing timestamp in `timestamp_file` ("": the key file's path + ".timestamp").
void set_signing_key_file(ConnectionOptions& o, const std::string& key_file, const std::string& timestamp_file = "");
/// Who may talk on the link, as replay's flags and egoflow.yaml give it: the autopilot's ids (≤ 0:
/// the first autopilot HEARTBEAT's system; component 1), the link id egoflow signs with (< 0: 0)
/// and a signing key file ("": none) with its timestamp file (set_signing_key_file).
void set_trust(ConnectionOptions& o, int autopilot_system_id, int autopilot_component_id, int signing_link_id,
               const std::string& key_file, const std::string& timestamp_file = "");

/// For a status line: "ok", or the packets dropped by reason ("dropped 3 unsigned 1 bad-signature
/// 0 replayed 0 ahead 2 other-address") and "IMPOSTOR" when a second autopilot HEARTBEAT was heard.
std::string short_status(const LinkHealth& h);
/// "ok", or what is wrong, in words; then the parser's counts when anything bad was met.
std::string describe(const LinkHealth& h, double now_s);

class Connection {
 public:
  Connection(std::unique_ptr<Link> link, const ConnectionOptions& opt);
  ~Connection();
  Connection(const Connection&) = delete;
  Connection& operator=(const Connection&) = delete;

  /// Reads the link in a thread of its own from now on (sources need that); otherwise poll().
  void start_reader();
  /// Processes what has arrived and sends a TIMESYNC request when one is due.
  void poll();
  bool reading() const noexcept { return reader_.joinable(); }
  /// Frames and sends one message (thread-safe); false when the link refused it.
  bool send(std::uint32_t msgid, const Payload& p);

  /// Sample sinks, called from whichever thread reads the link (empty: not wanted).
  void on_gyro(std::function<void(const GyroSample&)> f);
  void on_attitude(std::function<void(const AttitudeSample&)> f);
  void on_range(std::function<void(const RangeSample&)> f);

  LinkHealth health() const;
  /// What the sink needs each frame, without copying the health's strings.
  struct Clock {
    bool synced = false;
    double offset_s = 0;  ///< autopilot clock − sensor clock
    double imu_temperature_c = std::numeric_limits<double>::quiet_NaN();
  };
  Clock clock() const;
  /// The autopilot's yaw (rad from north, its ATTITUDE or ATTITUDE_QUATERNION) at sensor time t:
  /// interpolated between its samples, or extrapolated from the last two by at most 0.2 s; false
  /// when there is none that close.
  bool autopilot_yaw(double t_s, double& yaw_rad) const;
  void note_ned_withheld();
  /// The sensor clock now.
  double now_s() const;

 private:
  void handle(const Packet& p, double arrival_s);
  bool accept(const Packet& p);                             // signing and who may speak; counts the rest
  bool accept_signature(const Packet& p);                   // with a key
  bool send_locked(std::uint32_t msgid, const Payload& p);  // with m_ held
  std::uint64_t next_timestamp();                           // for a signed packet
  void keep_timestamp();                                    // the lease on disk
  double local_time(double remote_s, double arrival_s) const;
  std::unique_ptr<Link> link_;
  ConnectionOptions opt_;
  mutable std::mutex m_;  // link writes, the callbacks, the health
  Parser parser_;
  std::uint8_t seq_ = 0;
  LinkHealth health_;
  Address from_;       // of the bytes being handled
  Address autopilot_;  // where the autopilot's HEARTBEAT came from
  std::unique_ptr<Signer> signer_;
  std::uint64_t timestamp_ = 0;        // the local signing timestamp: sent, or the newest taken
  std::uint64_t timestamp_lease_ = 0;  // kept on disk: no restart signs at or below it
  struct Stream {
    std::uint8_t sysid, compid, link_id;
    std::uint64_t last;
    std::uint64_t used;  // for replacing the least recently used when the table is full
  };
  std::array<Stream, 32> streams_{};
  std::size_t stream_count_ = 0;
  std::uint64_t stream_clock_ = 0;
  double last_request_s_ = -1e9;
  int gyro_kind_ = -1;  // the first gyro-carrying message seen wins
  struct YawSample {
    double t_s, yaw_rad;
  };
  std::array<YawSample, 64> yaw_{};  // a ring, oldest first from yaw_head_
  std::size_t yaw_head_ = 0, yaw_count_ = 0;
  void add_yaw(double t_s, double yaw_rad);  // with m_ held
  std::function<void(const GyroSample&)> gyro_;
  std::function<void(const AttitudeSample&)> attitude_;
  std::function<void(const RangeSample&)> range_;
  std::atomic<bool> stop_{false};
  std::thread reader_;
};

/// The sink over a shared connection (the sources may use it too).
std::unique_ptr<runtime::Sink> mavlink_sink(std::shared_ptr<Connection> connection, const SinkOptions& opt);
/// Adds the `mavlink` output (runtime::open_sinks): that sink over this connection.
void add_sink(runtime::SinkRegistry& registry, std::shared_ptr<Connection> connection, const SinkOptions& opt);

}  // namespace egoflow::mavlink
