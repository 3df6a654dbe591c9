#pragma once
// egoflow::live — the sensor on the vehicle: a motion source, the gyro and the range finder run
// together through the same pipeline as `replay` (runtime::run_pipeline), at frame rate, with the
// estimate as CSV on stdout and/or UDP, a status line, and an optional recording of everything.
//
// Sources are named by URIs (docs/live.md):
//   motion    raspivid:VECTORS[:PTS]   the Pi encoder's -x / -pts pipes or FIFOs (legacy OS)
//             rpicam:VIDEO:PTS         rpicam-vid's H.264 and --save-pts FIFOs (today's Pi OS)
//             rpicam-yuv:FRAMES:PTS    rpicam-vid's raw I420 frames (--codec yuv420) into the block matcher
//             camera:/dev/videoN       V4L2 frames through the H.264 encoder (bookworm; a module)
//             recording:DIR            a recording's frames.pts + vectors.bin (a stand-in camera)
//   gyro      i2c:/dev/i2c-1[:0x6b]    L3GD20H over i2c-dev
//             file:PATH                a gyro.csv
//   range     serial:/dev/ttyAMA0      HRLV-EZ4 serial output
//             pwm:CHIP:LINE[:TRIGGER]  HRLV-EZ4 pulse width through libgpiod (and its trigger pin)
//             file:PATH                a range.csv
//   attitude  file:PATH                an attitude.csv (an autopilot's roll/pitch)
//   gyro, range, attitude  mavlink     the autopilot's, on the MAVLink output's link (docs/mavlink.md)
//   any       none
// Device sensors run in their own threads; file stand-ins either deliver as fast as the pipeline
// takes them (then a live run and the replay of its recording agree exactly) or, with
// `realtime`, at their own timestamps like devices.
#include <Eigen/Core>
#include <atomic>
#include <cstdio>
#include <functional>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "egoflow/runtime/latency.hpp"
#include "egoflow/runtime/recording_sources.hpp"
#include "egoflow/runtime/registry.hpp"

namespace egoflow::i2c {
class Device;
}
namespace egoflow::mavlink {
class Connection;
}

namespace egoflow::live {

struct GyroConfig {
  std::string source = "none";
  double rate_hz = 200, bandwidth_hz = 70;
  int full_scale_dps = 245;
  double calibrate_s = 0;  ///< > 0: calibrate the bias for this long at start (keep still)
};

struct LiveConfig {
  std::string camera_path;  ///< camera.yaml; a recording: source uses its own when empty
  std::string motion = "none";
  bool pts_on_arrival = true;  ///< raspivid -pts: first frame at its arrival (false: the pts are the sensors' clock)
  int frame_stride_px = 0;     ///< rpicam-yuv: frames' line stride (motion.stride_px; 0: the width)
  GyroConfig gyro;
  std::string range = "none", attitude = "none";
  bool realtime = false;                ///< pace file stand-ins to their timestamps
  std::string csv = "stdout";           ///< stdout, none or a file
  std::string udp = "none";             ///< host:port
  std::vector<std::string> sinks;       ///< more outputs by URI (runtime::open_sinks): output.sinks
  std::string mavlink = "none";         ///< MAVLink link URI (docs/mavlink.md), or none
  std::string mavlink_profile = "all";  ///< px4, ardupilot or all
  /// MAVLink 2 signing (docs/mavlink.md): a key file (a passphrase, or hex: and 64 hex digits; mode
  /// 600), "" for none; the link id egoflow signs with; where the signing timestamp is kept across
  /// restarts ("": the key file's path + ".timestamp").
  std::string mavlink_signing_key;
  int mavlink_signing_link_id = 0;
  std::string mavlink_signing_timestamp_file;
  /// The autopilot: −1 the first autopilot HEARTBEAT's system id; its component (1: AUTOPILOT1).
  int autopilot_system_id = -1, autopilot_component_id = 1;
  std::string status = "auto";  ///< auto (on a terminal), on, off
  std::string record_dir;       ///< write a recording of the run here (empty: none)
  /// Body FRD → camera axes for MAVLink (messages out, the autopilot's samples in); default: looking
  /// down, the image's up towards the vehicle's front (egoflow.yaml camera.camera_R_body).
  Eigen::Matrix3d camera_R_body = (Eigen::Matrix3d() << 0, 1, 0, -1, 0, 0, 0, 0, 1).finished();
  runtime::ReplayOptions pipeline;  ///< estimator options (camera_R_gyro, time offset, model, fixed height)
  /// Opens `camera:` sources: (device, camera model, clock origin, video file to record or "").
  /// The tool fills it from its camera module (V4L2 + FFmpeg); empty: `camera:` is not available.
  std::function<std::unique_ptr<runtime::MotionSource>(const std::string&, const CameraModel<double>&, double,
                                                       const std::string&)>
      camera_factory;
  std::shared_ptr<i2c::Device> i2c_device;  ///< test seam: the i2c-dev calls of an i2c: gyro (default: the system's)
  /// More sources for the registry (the tool: rpicam: from its FFmpeg module; a program that links
  /// the ffmpeg component: ffmpeg::add_sources); empty: none.
  std::function<void(runtime::SourceRegistry&)> add_sources;
};

/// Makes a recording's files `c`'s sources: recording:DIR (its camera too) and file:DIR/gyro.csv,
/// range.csv, attitude.csv. A live run of them equals the recording's replay (tests, benchmarks,
/// a dry run of a configuration's outputs).
void use_recording_stand_ins(LiveConfig& c, const std::string& dir);

/// Reads egoflow.yaml: sections `camera`, `motion`, `gyro`, `range`, `attitude`, `output`,
/// `mavlink`, `record`, `estimator` of `key: value` lines. Throws recorded::FormatError naming file:line
/// for a malformed line, an unknown section or key (listing the known ones), or a bad value.
LiveConfig read_config(const std::string& path);

/// What the device sources need beyond their URI.
struct DeviceSettings {
  GyroConfig gyro;
  bool pts_on_arrival = true;  ///< raspivid: see LiveConfig
  decltype(LiveConfig::camera_factory) camera_factory;
  std::shared_ptr<i2c::Device> i2c_device;       ///< test seam: the i2c-dev calls (default: the system's)
  bool verbose = false;                          ///< say what was found (the gyro part) on stderr
  std::shared_ptr<mavlink::Connection> mavlink;  ///< the autopilot's link: `mavlink` gyro, attitude, range
  double fps = 30;                               ///< the camera's: a link gyro must give twice this
  /// Where an i2c: gyro leaves its die temperature (°C, read once a second); null: not read.
  std::shared_ptr<std::atomic<double>> gyro_temperature_c;
  /// Where a gyro calibrated at the start (gyro.calibrate_s) leaves what it learnt: its readings
  /// are corrected from then on, so the bias left is 0 ± the calibration's standard error.
  std::shared_ptr<GyroCalibration> calibrated;
  std::function<void(runtime::SourceRegistry&)> add_sources;  ///< LiveConfig::add_sources
};

/// The registry of every source this build has: raspivid:, camera: (with a camera factory),
/// recording:, i2c:, serial:, pwm: and file: — and those it left out, which then say so.
runtime::SourceRegistry device_registry(const DeviceSettings& dev);

struct LiveSummary {
  runtime::RunSummary pipeline;
  std::size_t gyro_samples = 0;
  std::size_t range_readings = 0;  ///< readings given to the pipeline (garbled ones too: it rejects them)
  std::size_t range_rejected = 0;  ///< timeouts (no reading at all) and garbled lines
  std::string gyro_status = "none", range_status = "none";
  std::size_t udp_errors = 0;
  std::string mavlink_status = "none";  ///< the link: heartbeat, timesync, what the parser skipped
  /// A frame's capture to its estimate out of every sink (devices and paced stand-ins; count 0 for an
  /// unpaced file stand-in, whose frames have no capture instant).
  runtime::LatencyStats latency;
  double wall_s = 0;  ///< the run's duration
  double cpu_s = 0;   ///< the process's CPU time (user + system, every thread) over the run
  /// Empty, or why the recording stopped early (a full disk): the run itself went on.
  std::string recording_error;
};

/// Runs until the motion source ends or *stop becomes true (Ctrl-C, SIGTERM); every file it
/// writes is complete when it returns. `on_estimate` (optional) sees each estimate too.
/// Throws recorded::FormatError / std::runtime_error for sources that cannot be opened.
LiveSummary run(const LiveConfig& cfg, const std::atomic<bool>& stop,
                const std::function<void(const EgoMotionEstimate&)>& on_estimate = {});

struct SensorPrintOptions {
  GyroConfig gyro;
  /// Bring-up ends: a fault that gives no reading for this long (no answer, a sonar that is not
  /// wired, a gyro that went away) throws std::runtime_error with the sensor's own message.
  double give_up_s = 3.0;
  /// Test seam: the i2c-dev calls of an `i2c:` gyro (default: the system's).
  std::shared_ptr<i2c::Device> i2c_device;
};

/// `egoflow sensors`: prints `count` readings of one sensor as CSV (gyro t_s,wx_rps,wy_rps,wz_rps;
/// range t_s,range_m,status), with problems on stderr; returns the number printed. Unlike `live`,
/// which keeps reconnecting (a loose wire can come back), it gives up: a device that cannot be
/// opened or identified throws at once, one that yields no reading for give_up_s throws then.
std::size_t print_sensor(const std::string& kind, const std::string& uri, std::size_t count, std::FILE* out,
                         const std::atomic<bool>& stop, const SensorPrintOptions& opt = {});

}  // namespace egoflow::live
