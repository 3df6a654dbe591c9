#include "egoflow/live/live.hpp"

#include <pthread.h>
#include <signal.h>
#include <sys/resource.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <limits>
#include <mutex>
#include <sstream>
#include <thread>
#include <type_traits>

#ifdef EGOFLOW_LIVE_HAVE_I2C
#include "egoflow/i2c/l3gd20h.hpp"
#endif
#ifdef EGOFLOW_LIVE_HAVE_SERIAL
#include "egoflow/serial/hrlv_serial.hpp"
#endif
#ifdef EGOFLOW_LIVE_HAVE_GPIO
#include "egoflow/gpio/pulse_width.hpp"
#endif
#ifdef EGOFLOW_LIVE_HAVE_MAVLINK
#include "egoflow/mavlink/connection.hpp"
#include "egoflow/mavlink/sink.hpp"
#endif
#include "egoflow/clock.hpp"
#include "egoflow/core/constants.hpp"
#include "egoflow/pi/raspivid.hpp"
#include "egoflow/runtime/channel.hpp"
#include "egoflow/runtime/sink.hpp"
#include "sinks.hpp"

namespace egoflow::live {

namespace {

using runtime::Pull;
using runtime::SampleChannel;
using runtime::SourceError;
using runtime::ThreadedStream;

#ifdef EGOFLOW_LIVE_HAVE_I2C
// i2c:BUS[:ADDRESS] with the configured rate, bandwidth and scale.
i2c::L3gd20hOptions gyro_options(const std::string& rest, const GyroConfig& g, double origin) {
  i2c::L3gd20hOptions go;
  const auto c = rest.find(':');
  go.bus = rest.substr(0, c);
  if (c != std::string::npos) go.address = int(std::strtol(rest.substr(c + 1).c_str(), nullptr, 0));
  go.odr_hz = g.rate_hz;
  go.bandwidth_hz = g.bandwidth_hz;
  go.full_scale_dps = g.full_scale_dps;
  go.clock_origin_s = origin;
  return go;
}

// The L3GD20H's FIFO drained every 10 ms. A fault is not the end in flight: poll() reopens and
// reconfigures the part (a loose wire can come back), and the status says so.
std::unique_ptr<runtime::GyroStream> l3gd20h_stream(std::shared_ptr<i2c::L3gd20h> dev,
                                                    const std::function<void(const GyroSample&)>& hook,
                                                    std::shared_ptr<std::atomic<double>> temperature_c) {
  return std::make_unique<ThreadedStream<GyroSample>>(
      true, 0.05, hook, [dev, temperature_c](SampleChannel<GyroSample>& ch, const std::atomic<bool>& stop) {
        std::vector<i2c::GyroReading> buf;
        buf.reserve(64);
        double temperature_read_s = -1e9;
        while (!stop) {
          // The die temperature once a second, in this thread (the bus is its own); MAVLink reports it.
          if (temperature_c && monotonic_s() - temperature_read_s >= 1.0) {
            temperature_c->store(dev->temperature_c());
            temperature_read_s = monotonic_s();
          }
          buf.clear();
          const i2c::GyroStatus gs = dev->poll(buf);
          const bool fine = gs == i2c::GyroStatus::ok || gs == i2c::GyroStatus::no_data;
          ch.set_status(fine ? std::string("ok") : std::string(i2c::to_string(gs)) + ": " + dev->message() + " (reconnecting)");
          if (!fine)
            ch.set_message(std::string(i2c::to_string(gs)) + ": " + dev->message());
          else if (buf.empty())
            ch.set_message("no samples from the FIFO");
          for (const auto& g : buf) ch.push(GyroSample{g.t_s, g.rate_rps});
          ch.set_rate(dev->measured_odr_hz());
          std::this_thread::sleep_for(std::chrono::milliseconds(10));
        }
      });
}
#endif

#if defined(EGOFLOW_LIVE_HAVE_SERIAL) || defined(EGOFLOW_LIVE_HAVE_GPIO)
// A range finder read in its own thread. Every reading goes on with its status (the estimator
// classifies good, no-echo and below-minimum itself and rejects the garbled); timeouts are no
// reading: counted, and the status says the backend reopens the port or keeps listening.
template <class Read, class Message>
std::unique_ptr<runtime::RangeStream> range_stream(Read read_one, Message message,
                                                   const std::function<void(const RangeSample&)>& hook) {
  return std::make_unique<ThreadedStream<RangeSample>>(
      true, 0.0, hook, [read_one, message](SampleChannel<RangeSample>& ch, const std::atomic<bool>& stop) mutable {
        while (!stop) {
          const RangeSample s = read_one();
          ch.set_status(s.status == RangeStatus::timeout ? std::string("timeout (reconnecting)")
                                                         : std::string(to_string(s.status)));
          if (s.status == RangeStatus::timeout || s.status == RangeStatus::garbled) ch.set_message(message());
          if (s.status == RangeStatus::timeout || s.status == RangeStatus::garbled) ch.reject();
          if (s.status != RangeStatus::timeout) ch.push(s);
        }
      });
}
#endif

#ifdef EGOFLOW_LIVE_HAVE_GPIO
// pwm:CHIP:LINE[:TRIGGER_LINE]: the pulse-width reader and, if given, the trigger.
std::pair<std::shared_ptr<gpio::HrlvPulseWidth>, std::shared_ptr<gpio::HrlvTrigger>> pwm_range(const std::string& rest,
                                                                                               double origin) {
  std::vector<std::string> parts;
  std::stringstream ss(rest);
  for (std::string p; std::getline(ss, p, ':');) parts.push_back(p);
  if (parts.size() < 2) throw SourceError("range source 'pwm:" + rest + "': expected pwm:CHIP:LINE[:TRIGGER_LINE]");
  gpio::PulseWidthOptions po;
  po.clock_origin_s = origin;
  auto pw = std::make_shared<gpio::HrlvPulseWidth>(gpio::open_edges(parts[0], unsigned(std::stoul(parts[1]))), po);
  std::shared_ptr<gpio::HrlvTrigger> trig;
  if (parts.size() > 2) trig = std::make_shared<gpio::HrlvTrigger>(gpio::open_output(parts[0], unsigned(std::stoul(parts[2]))));
  return {pw, trig};
}
#endif

#ifdef EGOFLOW_LIVE_HAVE_MAVLINK
// The autopilot's samples of one kind from the shared link: a device channel fed by the link's
// reader thread, with the link's state in its health (no heartbeat, stale, rate too low).
template <class Sample>
class LinkStream final : public runtime::SampleStream<Sample> {
 public:
  using Subscribe = void (mavlink::Connection::*)(std::function<void(const Sample&)>);
  LinkStream(std::shared_ptr<mavlink::Connection> link, Subscribe subscribe, double wait_s, double min_rate_hz,
             std::function<void(const Sample&)> hook)
      : link_(std::move(link)), subscribe_(subscribe), min_rate_hz_(min_rate_hz), state_(std::make_shared<State>(wait_s)) {
    state_->channel.on_push(std::move(hook));
    ((*link_).*subscribe_)([st = state_](const Sample& s) {
      if (!std::isfinite(s.t_s)) return;
      {
        std::lock_guard<std::mutex> l(st->m);
        if (st->n++ == 0) st->t_first = s.t_s;
        st->t_last = s.t_s;
      }
      st->channel.push(s);
    });
  }
  ~LinkStream() override { ((*link_).*subscribe_)(nullptr); }
  runtime::Pull next(Sample& out) override { return state_->channel.next(out); }
  runtime::StreamHealth health() const override {
    runtime::StreamHealth h = state_->channel.health();
    const mavlink::LinkHealth lh = link_->health();
    std::lock_guard<std::mutex> l(state_->m);
    h.rate_hz =
        state_->n > 1 && state_->t_last > state_->t_first ? double(state_->n - 1) / (state_->t_last - state_->t_first) : 0;
    const double now = link_->now_s();
    // Nothing heard while signed packets are dropped: say why (a key or clock mismatch).
    const std::string dropped = state_->n == 0 && (lh.unsigned_packets || lh.bad_signatures || lh.too_far_ahead)
                                    ? " (dropped " + std::to_string(lh.unsigned_packets) + " unsigned, " +
                                          std::to_string(lh.bad_signatures) + " bad signatures, " +
                                          std::to_string(lh.too_far_ahead) +
                                          " too far ahead: the same signing key on both ends? the clocks right?)"
                                    : "";
    if (lh.autopilot_sysid < 0)
      h.status = "no heartbeat" + dropped;
    else if (state_->n == 0 && std::is_same_v<Sample, RangeSample> && lh.wrong_orientation > 0)
      h.status = "wrong orientation (" + std::to_string(lh.wrong_orientation) +
                 " DISTANCE_SENSOR messages not facing down: the range finder's orientation must be 25, downward)";
    else if (state_->n == 0)
      h.status = "no samples from the autopilot" + dropped;
    else if (now - state_->t_last > 0.5)
      h.status = "stale (last sample " + std::to_string(now - state_->t_last).substr(0, 4) + " s ago)";
    else if (state_->n > 20 && h.rate_hz < min_rate_hz_)
      h.status = "rate too low (" + std::to_string(int(h.rate_hz)) + " Hz)";
    else
      h.status = "ok";
    return h;
  }

 private:
  struct State {
    explicit State(double wait_s) : channel(true, wait_s) {}
    runtime::SampleChannel<Sample> channel;
    std::mutex m;
    std::size_t n = 0;
    double t_first = 0, t_last = 0;
  };
  std::shared_ptr<mavlink::Connection> link_;
  Subscribe subscribe_;
  double min_rate_hz_;
  std::shared_ptr<State> state_;
};
#endif

// Frames from a motion source, recorded as they pass.
class RecordingTee final : public runtime::MotionSource {
 public:
  RecordingTee(std::unique_ptr<runtime::MotionSource> inner, recorded::RecordingWriter& rec, const CameraModel<double>& cam)
      : inner_(std::move(inner)),
        rec_(rec),
        layout_(InlineVectorLayout::h264(cam.width_px, cam.height_px)),
        records_(layout_.bytes_per_frame()) {}
  bool next(runtime::MotionFrame& out) override {
    if (!inner_->next(out)) return false;
    const std::uint8_t* r = out.inline_records;
    if (!r && out.vectors) r = to_records(out);
    rec_.frame(out.t_s, frames_ == 0 ? nullptr : r ? r : blank());
    ++frames_;
    return true;
  }
  std::vector<std::string> warnings() const override { return inner_->warnings(); }

 private:
  // A partition list in the Pi's layout: area-weighted mean per macroblock, rounded to whole
  // pixels (the layout's resolution; replay such a recording from its video.h264 for more).
  const std::uint8_t* to_records(const runtime::MotionFrame& f) {
    const int cols = layout_.mb_cols(), rows = layout_.mb_rows();
    sum_.assign(std::size_t(cols * rows), Eigen::Vector3d::Zero());
    for (std::size_t i = 0; i < f.count; ++i) {
      const auto& v = f.vectors[i];
      const int c = std::clamp(int(v.centre_px.x() / 16), 0, cols - 1), r = std::clamp(int(v.centre_px.y() / 16), 0, rows - 1);
      const double w = double(v.width_px) * double(v.height_px);
      sum_[std::size_t(r * cols + c)] += Eigen::Vector3d(w * v.displacement_px.x(), w * v.displacement_px.y(), w);
    }
    std::fill(records_.begin(), records_.end(), std::uint8_t(0));
    for (int r = 0; r < rows; ++r)
      for (int c = 0; c < cols; ++c) {
        const Eigen::Vector3d& s = sum_[std::size_t(r * cols + c)];
        std::uint8_t* rec = &records_[(std::size_t(r) * std::size_t(layout_.stride_records()) + std::size_t(c)) * 4];
        if (s.z() <= 0) continue;
        rec[0] = std::uint8_t(std::int8_t(std::clamp(std::lround(s.x() / s.z()), -128L, 127L)));
        rec[1] = std::uint8_t(std::int8_t(std::clamp(std::lround(s.y() / s.z()), -128L, 127L)));
      }
    return records_.data();
  }
  const std::uint8_t* blank() {
    std::fill(records_.begin(), records_.end(), std::uint8_t(0));
    return records_.data();
  }
  std::unique_ptr<runtime::MotionSource> inner_;
  recorded::RecordingWriter& rec_;
  InlineVectorLayout layout_;
  std::vector<std::uint8_t> records_;
  std::vector<Eigen::Vector3d> sum_;
  std::size_t frames_ = 0;
};

}  // namespace

runtime::SourceRegistry device_registry(const DeviceSettings& dev) {
  runtime::SourceRegistry reg;
  reg.motion.add("raspivid", "raspivid:VECTORS[:PTS]",
                 [dev](const std::string& rest, const runtime::OpenContext& ctx, const auto&) {
                   pi::RaspividOptions ro;
                   const auto c = rest.find(':');
                   ro.vectors_path = rest.substr(0, c);
                   if (c != std::string::npos) ro.pts_path = rest.substr(c + 1);
                   ro.clock_origin_s = ctx.clock_origin_s;
                   ro.align_pts_to_arrival = dev.pts_on_arrival;
                   return pi::open_raspivid(ro, *ctx.camera);
                 });
  if (dev.camera_factory)
    reg.motion.add("camera", "camera:DEVICE", [dev](const std::string& rest, const runtime::OpenContext& ctx, const auto&) {
      return dev.camera_factory(rest, *ctx.camera, ctx.clock_origin_s,
                                ctx.record_dir.empty() ? std::string() : ctx.record_dir + "/video.h264");
    });
  else
    reg.motion.add_missing("camera", "camera:DEVICE", "this build has no camera module (v4l2 + ffmpeg)");
  runtime::add_recording_stand_ins(reg);
  if (dev.add_sources) dev.add_sources(reg);
#ifdef EGOFLOW_LIVE_HAVE_MAVLINK
  // The autopilot as a sensor, on the link of the MAVLink output. The gyro must cover every
  // frame interval: at least twice the frame rate.
  if (dev.mavlink) {
    auto link = dev.mavlink;
    const double fps = dev.fps > 0 ? dev.fps : 30;
    reg.gyro.add("mavlink", "mavlink", [link, fps](const std::string&, const runtime::OpenContext&, const auto& hook) {
      return std::make_unique<LinkStream<GyroSample>>(link, &mavlink::Connection::on_gyro, 0.05, 2 * fps, hook);
    });
    reg.attitude.add("mavlink", "mavlink", [link](const std::string&, const runtime::OpenContext&, const auto& hook) {
      return std::make_unique<LinkStream<AttitudeSample>>(link, &mavlink::Connection::on_attitude, 0.0, 5.0, hook);
    });
    reg.range.add("mavlink", "mavlink", [link](const std::string&, const runtime::OpenContext&, const auto& hook) {
      return std::make_unique<LinkStream<RangeSample>>(link, &mavlink::Connection::on_range, 0.0, 2.0, hook);
    });
  } else {
    reg.gyro.add_missing("mavlink", "mavlink", "needs the MAVLink link (output.mavlink or --mavlink)");
    reg.attitude.add_missing("mavlink", "mavlink", "needs the MAVLink link (output.mavlink or --mavlink)");
    reg.range.add_missing("mavlink", "mavlink", "needs the MAVLink link (output.mavlink or --mavlink)");
  }
#else
  reg.gyro.add_missing("mavlink", "mavlink", "this build has no mavlink component");
  reg.attitude.add_missing("mavlink", "mavlink", "this build has no mavlink component");
  reg.range.add_missing("mavlink", "mavlink", "this build has no mavlink component");
#endif

#ifdef EGOFLOW_LIVE_HAVE_I2C
  reg.gyro.add("i2c", "i2c:BUS[:ADDRESS]", [dev](const std::string& rest, const runtime::OpenContext& ctx, const auto& hook) {
    const i2c::L3gd20hOptions go = gyro_options(rest, dev.gyro, ctx.clock_origin_s);
    auto part = std::make_shared<i2c::L3gd20h>(go, dev.i2c_device ? dev.i2c_device : i2c::system_device());
    if (part->open() != i2c::GyroStatus::ok) throw std::runtime_error("gyro: " + part->message());
    if (dev.gyro.calibrate_s > 0) {
      if (!part->calibrate_bias(dev.gyro.calibrate_s)) throw std::runtime_error("gyro: " + part->message());
      // The readings are corrected by the mean: the prior is 0, known to the mean's standard error
      // (never below 0.005 °/s: one LSB at 245 dps is 8.75 mdps, and the die warms).
      if (dev.calibrated)
        *dev.calibrated =
            GyroCalibration{Eigen::Vector3d::Zero(), std::max(part->bias_sigma_rps().maxCoeff(), 0.005 * kPi / 180)};
    }
    if (dev.verbose)
      std::fprintf(stderr, "L3GD20%s at 0x%02X on %s: %.0f Hz, %.1f Hz low-pass, %d dps, die %.0f C\n",
                   part->config().who_am_i == 0xD7 ? "H" : "", part->config().address, go.bus.c_str(), part->config().odr_hz,
                   part->config().bandwidth_hz, part->config().full_scale_dps, part->temperature_c());
    return l3gd20h_stream(part, hook, dev.gyro_temperature_c);
  });
#else
  reg.gyro.add_missing("i2c", "i2c:BUS[:ADDRESS]", "this build has no i2c component");
#endif
#ifdef EGOFLOW_LIVE_HAVE_SERIAL
  reg.range.add("serial", "serial:PORT", [](const std::string& rest, const runtime::OpenContext& ctx, const auto& hook) {
    serial::HrlvSerialOptions so;
    so.path = rest;
    so.clock_origin_s = ctx.clock_origin_s;
    auto port = std::make_shared<serial::HrlvSerial>(so);
    return range_stream([port]() { return port->read(); }, [port]() { return port->message(); }, hook);
  });
#else
  reg.range.add_missing("serial", "serial:PORT", "this build has no serial component");
#endif
#ifdef EGOFLOW_LIVE_HAVE_GPIO
  reg.range.add("pwm", "pwm:CHIP:LINE[:TRIGGER]", [](const std::string& rest, const runtime::OpenContext& ctx, const auto& hook) {
    const auto [pw, trig] = pwm_range(rest, ctx.clock_origin_s);
    return range_stream(
        [pw = pw, trig = trig]() {
          if (trig) trig->trigger();  // one reading per trigger, at the thread's pace (~10 Hz)
          return pw->read();
        },
        [pw = pw]() { return pw->message(); }, hook);
  });
#else
  reg.range.add_missing("pwm", "pwm:CHIP:LINE[:TRIGGER]", "this build has no gpio component");
#endif
  return reg;
}

namespace {

// One live run as its steps (live::run below calls them in order). The members are declared in the
// order the steps make them, so that they go in the reverse order: the sinks before the streams
// they report on, the streams' threads before the recording they feed, the link last.
class LiveRun {
 public:
  explicit LiveRun(const LiveConfig& cfg) : cfg_(cfg), popt_(cfg.pipeline) {}

  /// The camera model and the run's clock. A recording stand-in names its own camera and sets the
  /// clock: paced, its time t plays at origin + (t − t0).
  void open_camera() {
    ctx_.clock_origin_s = monotonic_s();  // the run's clock: CLOCK_MONOTONIC − origin (devices)
    ctx_.realtime = cfg_.realtime;
    ctx_.record_dir = cfg_.record_dir;
    ctx_.pts_on_arrival = cfg_.pts_on_arrival;
    ctx_.frame_stride_px = cfg_.frame_stride_px;
    const auto [mscheme, mrest] = runtime::split_uri(cfg_.motion);
    std::string cam_path = cfg_.camera_path;
    if (mscheme == "recording") {
      if (cam_path.empty()) cam_path = mrest + "/camera.yaml";
      if (recorded::file_exists(cam_path)) times_ = recorded::index_recording(mrest, false).frame_times_s;
    }
    if (cam_path.empty()) throw SourceError("camera.calibration: needed for motion source '" + cfg_.motion + "'");
    cam_ = recorded::read_camera_yaml(cam_path);
    ctx_.camera = &cam_;
    const double t0 = times_.empty() ? 0.0 : times_.front();
    ctx_.wall_of = [origin = ctx_.clock_origin_s, t0](double t) { return origin + (t - t0); };
    // An unpaced stand-in has no capture instant: its latency is not measured.
    paced_ = !(mscheme == "recording" && !cfg_.realtime);
    dev_.gyro = cfg_.gyro;
    dev_.pts_on_arrival = cfg_.pts_on_arrival;
    dev_.gyro_temperature_c = std::make_shared<std::atomic<double>>(std::numeric_limits<double>::quiet_NaN());
    dev_.camera_factory = cfg_.camera_factory;
    dev_.fps = cam_.fps;
    dev_.i2c_device = cfg_.i2c_device;
    dev_.calibrated = std::make_shared<GyroCalibration>();
    dev_.add_sources = cfg_.add_sources;
  }

  /// The autopilot's link (output.mavlink): the MAVLink sink's, and the `mavlink` sources'.
  void open_link() {
    const bool mavlink_out = cfg_.mavlink != "none" && !cfg_.mavlink.empty();
#ifdef EGOFLOW_LIVE_HAVE_MAVLINK
    if (mavlink_out) {
      mo_.profile = mavlink::parse_profile(cfg_.mavlink_profile);
      mo_.range_min_m = cfg_.pipeline.estimator.range.min_range_m;
      mo_.range_max_m = cfg_.pipeline.estimator.range.max_range_m;
      mo_.send_distance = cfg_.range != "mavlink";  // never echo the autopilot's own range back to it
      mo_.camera_R_body = cfg_.camera_R_body;
      // The gyro's temperature: the L3GD20H's die (NaN for a file), or with the autopilot's gyro its IMU's.
      if (cfg_.gyro.source != "mavlink") mo_.temperature_c = [t = dev_.gyro_temperature_c]() { return t->load(); };
      mavlink::ConnectionOptions co;
      co.camera_R_body = mo_.camera_R_body;
      co.clock_origin_s = ctx_.clock_origin_s;
      mavlink::set_trust(co, cfg_.autopilot_system_id, cfg_.autopilot_component_id, cfg_.mavlink_signing_link_id,
                         cfg_.mavlink_signing_key, cfg_.mavlink_signing_timestamp_file);
      if (cfg_.mavlink_signing_key.empty() && mavlink::listens_on_all_interfaces(cfg_.mavlink))
        std::fprintf(stderr,
                     "egoflow live: warning: mavlink %s listens on every interface without a signing key: anyone on those "
                     "networks can be the autopilot (bind it to the autopilot link's address, or set "
                     "output.mavlink_signing_key; docs/mavlink.md)\n",
                     cfg_.mavlink.c_str());
      link_ = std::make_shared<mavlink::Connection>(mavlink::open_link(cfg_.mavlink), co);
      const bool from_autopilot = cfg_.gyro.source == "mavlink" || cfg_.attitude == "mavlink" || cfg_.range == "mavlink";
      if (from_autopilot) link_->start_reader();
      dev_.mavlink = link_;
    }
    // The link's samples are in the camera's axes already (through camera_R_body).
    if (cfg_.gyro.source == "mavlink") popt_.estimator.camera_R_gyro.setIdentity();
    if (cfg_.attitude == "mavlink") popt_.estimator.attitude.body_R_camera.setIdentity();
#else
    if (mavlink_out) throw SourceError("output mavlink '" + cfg_.mavlink + "': this build has no mavlink component");
#endif
  }

  /// record.dir: a full disk (or a pulled card) stops the recording, never the estimates: said
  /// once, at once.
  void open_recording() {
    if (cfg_.record_dir.empty()) return;
    recorded::RecordingWriterOptions wo;
    wo.refuse_existing = true;
    wo.on_failure = [](const std::string& what) { std::fprintf(stderr, "egoflow: warning: recording: %s\n", what.c_str()); };
    rec_ = std::make_unique<recorded::RecordingWriter>(cfg_.record_dir, cam_, wo);
  }

  /// The motion source and the sensor streams from the device registry; each sample recorded as
  /// it is delivered. Then the gyro calibration made at the start, if any.
  void open_streams() {
    const runtime::SourceRegistry reg = device_registry(dev_);
    recorded::RecordingWriter* r = rec_.get();
    // Ctrl-C and SIGTERM must reach this thread (its blocking reads end with EINTR), never a
    // sensor thread: the threads start with them blocked.
    sigset_t sigs, old_mask;
    sigemptyset(&sigs);
    sigaddset(&sigs, SIGINT);
    sigaddset(&sigs, SIGTERM);
    pthread_sigmask(SIG_BLOCK, &sigs, &old_mask);
    struct RestoreMask {
      sigset_t* m;
      ~RestoreMask() { pthread_sigmask(SIG_SETMASK, m, nullptr); }
    } restore{&old_mask};
    motion_ = reg.motion.open(cfg_.motion, ctx_);
    if (!motion_) throw SourceError("motion source 'none': a run needs one (expected " + reg.motion.expected() + ")");
    // The streams stay here (the pipeline borrows them) so their health outlives the run; their
    // threads stop when they go out of scope, every file they feed complete by then.
    using Hook = std::function<void(const GyroSample&)>;
    gyro_ = reg.gyro.open(
        cfg_.gyro.source, ctx_,
        r ? Hook([r](const GyroSample& s) { r->gyro(s.t_s, s.rate_rps.x(), s.rate_rps.y(), s.rate_rps.z()); }) : Hook());
    range_ = reg.range.open(cfg_.range, ctx_,
                            r ? std::function<void(const RangeSample&)>([r](const RangeSample& s) {
                              // The recording holds what the pipeline may use as a height; garbled lines are not readings.
                              if (s.status != RangeStatus::garbled) r->range(s.t_s, s.range_m);
                            })
                              : nullptr);
    attitude_ = reg.attitude.open(cfg_.attitude, ctx_,
                                  r ? std::function<void(const AttitudeSample&)>(
                                          [r](const AttitudeSample& s) { r->attitude(s.t_s, s.roll_rad, s.pitch_rad); })
                                    : nullptr);
    // A gyro calibrated at the start is the bias filters' prior (it replaces a configured one: the
    // readings are corrected now). The recording keeps the prior, so its replay is this run.
    if (dev_.calibrated->known()) popt_.estimator.gyro_calibration = *dev_.calibrated;
    if (rec_ && popt_.estimator.gyro_calibration.known())
      rec_->gyro_calibration(popt_.estimator.gyro_calibration.bias_rps, popt_.estimator.gyro_calibration.bias_sigma_rps);
  }

  /// Outputs by URI (runtime::open_sinks, as replay). The config's output.csv and output.udp name a
  /// sink by its URI's rest (a path or stdout; host:port); output.sinks lists any others whole.
  void open_outputs(const std::function<void(const EgoMotionEstimate&)>& on_estimate) {
    runtime::SinkRegistry outputs;
    runtime::add_standard_sinks(outputs, true);
    const auto uri = [](const char* scheme, const std::string& v) {
      return v.empty() || v == "none" ? std::string("none") : v == "stdout" ? v : scheme + v;
    };
    std::vector<std::string> sink_uris{uri("csv:", cfg_.csv)};
    // The UDP sink is opened apart: the summary counts its refused datagrams.
    std::unique_ptr<runtime::Sink> udp = outputs.outputs.open(uri("udp:", cfg_.udp), ctx_);
    udp_ = udp.get();
#ifdef EGOFLOW_LIVE_HAVE_MAVLINK
    if (link_) {
      mavlink::add_sink(outputs, link_, mo_);
      sink_uris.push_back("mavlink");
    } else {
      outputs.outputs.add_missing("mavlink", "mavlink", "needs the link: output.mavlink");
    }
#else
    outputs.outputs.add_missing("mavlink", "mavlink", "this build has no mavlink component");
#endif
    sink_uris.insert(sink_uris.end(), cfg_.sinks.begin(), cfg_.sinks.end());
    sinks_ = runtime::open_sinks(outputs, sink_uris, ctx_);
    sinks_.add(std::move(udp));
    if (on_estimate) sinks_.add(std::make_unique<CallbackSink>(on_estimate));
    if (cfg_.status == "on" || (cfg_.status == "auto" && isatty(STDERR_FILENO))) {
      std::function<std::string()> link_status;
#ifdef EGOFLOW_LIVE_HAVE_MAVLINK
      if (link_) link_status = [link = link_] { return mavlink::short_status(link->health()); };
#endif
      sinks_.add(std::make_unique<StatusLine>(gyro_.get(), range_.get(), rec_.get(), std::move(link_status)));
    }
  }

  /// The pipeline until the motion source ends or *stop; its latency and CPU time measured.
  void loop(const std::atomic<bool>& stop) {
    runtime::PipelineSources src;
    src.expected_frames = times_.size();
    src.motion = rec_ ? std::make_unique<RecordingTee>(std::move(motion_), *rec_, cam_) : std::move(motion_);
    if (gyro_) src.gyro = std::make_unique<runtime::BorrowedStream<GyroSample>>(*gyro_);
    if (range_) src.range = std::make_unique<runtime::BorrowedStream<RangeSample>>(*range_);
    if (attitude_) src.attitude = std::make_unique<runtime::BorrowedStream<AttitudeSample>>(*attitude_);
    // Latency: from the capture of the interval's later frame (its time on the run's clock) to the
    // estimate having left every sink. (Estimates carry the frame's time on the camera's clock, the
    // run's: the gyro's offset applies to gyro samples only.)
    auto latency = std::make_unique<runtime::LatencyHistogram>();
    rusage ru0{}, ru1{};
    getrusage(RUSAGE_SELF, &ru0);
    const double wall0_s = monotonic_s();
    summary_.pipeline = runtime::run_pipeline(
        cam_, std::move(src), popt_,
        [&](const EgoMotionEstimate& e) {
          sinks_.write(e);
          if (paced_) latency->add(monotonic_s() - ctx_.wall_of(e.t_s));
        },
        {}, &stop);
    summary_.wall_s = monotonic_s() - wall0_s;
    getrusage(RUSAGE_SELF, &ru1);
    const auto secs = [](const timeval& a, const timeval& b) {
      return double(b.tv_sec - a.tv_sec) + 1e-6 * double(b.tv_usec - a.tv_usec);
    };
    summary_.cpu_s = secs(ru0.ru_utime, ru1.ru_utime) + secs(ru0.ru_stime, ru1.ru_stime);
    summary_.latency = latency->stats();
  }

  /// Every thread joined and every file complete; what each part says of the run.
  LiveSummary finish() {
    summary_.udp_errors = udp_ ? udp_->errors() : 0;
    runtime::StreamHealth none;
    none.status = "none";
    const runtime::StreamHealth gh = gyro_ ? gyro_->health() : none;
    const runtime::StreamHealth rh = range_ ? range_->health() : none;
    gyro_.reset();  // threads joined; the recording's sensor files have everything they were given
    range_.reset();
    attitude_.reset();
    sinks_.close();
    if (rec_) {
      try {
        rec_->close();
      } catch (const recorded::FormatError& e) {
        summary_.recording_error = e.what();
      }
    }
    summary_.gyro_samples = gh.samples;
    summary_.range_readings = rh.samples;
    summary_.range_rejected = rh.rejected;
    summary_.gyro_status = gh.status;
    summary_.range_status = rh.status;
#ifdef EGOFLOW_LIVE_HAVE_MAVLINK
    if (link_) summary_.mavlink_status = mavlink::describe(link_->health(), link_->now_s());
#endif
    return summary_;
  }

 private:
  const LiveConfig& cfg_;
  runtime::PipelineOptions popt_;
  runtime::OpenContext ctx_;
  CameraModel<double> cam_;
  std::vector<double> times_;
  bool paced_ = true;
  DeviceSettings dev_;
#ifdef EGOFLOW_LIVE_HAVE_MAVLINK
  std::shared_ptr<mavlink::Connection> link_;
  mavlink::SinkOptions mo_;
#endif
  std::unique_ptr<recorded::RecordingWriter> rec_;
  std::unique_ptr<runtime::MotionSource> motion_;
  std::unique_ptr<runtime::GyroStream> gyro_;
  std::unique_ptr<runtime::RangeStream> range_;
  std::unique_ptr<runtime::AttitudeStream> attitude_;
  runtime::SinkSet sinks_;
  runtime::Sink* udp_ = nullptr;
  LiveSummary summary_;
};

}  // namespace

void use_recording_stand_ins(LiveConfig& c, const std::string& dir) {
  c.motion = "recording:" + dir;
  c.gyro.source = "file:" + dir + "/gyro.csv";
  c.range = "file:" + dir + "/range.csv";
  c.attitude = "file:" + dir + "/attitude.csv";
}

LiveSummary run(const LiveConfig& cfg, const std::atomic<bool>& stop,
                const std::function<void(const EgoMotionEstimate&)>& on_estimate) {
  LiveRun r(cfg);
  r.open_camera();
  r.open_link();
  r.open_recording();
  r.open_streams();
  r.open_outputs(on_estimate);
  r.loop(stop);
  return r.finish();
}

std::size_t print_sensor(const std::string& kind, const std::string& uri, std::size_t count, std::FILE* out,
                         const std::atomic<bool>& stop, const SensorPrintOptions& popt) {
  DeviceSettings dev;
  dev.gyro = popt.gyro;
  dev.i2c_device = popt.i2c_device;
  dev.verbose = true;
  const runtime::SourceRegistry reg = device_registry(dev);
  runtime::OpenContext ctx;
  ctx.clock_origin_s = monotonic_s();
  std::size_t printed = 0;
  // Bring-up gives up on a fault that yields no reading for give_up_s (live keeps retrying), with
  // the driver's own words.
  auto drain = [&](auto& stream, auto&& print) {
    if (!stream) throw SourceError(kind + " source 'none': nothing to print");
    typename std::remove_reference_t<decltype(*stream)>::sample_type s;
    double last_reading_s = monotonic_s();
    std::string said;
    while (printed < count && !stop) {
      const Pull p = stream->next(s);
      if (p == Pull::end) break;
      const runtime::StreamHealth h = stream->health();
      if (!h.message.empty() && h.message != said) {
        said = h.message;
        std::fprintf(stderr, "%s: %s\n", kind.c_str(), said.c_str());
      }
      if (p == Pull::sample) {
        last_reading_s = monotonic_s();
        printed += print(s) > 0;
        std::fflush(out);
        continue;
      }
      if (monotonic_s() - last_reading_s > popt.give_up_s) {
        char tail[64];
        std::snprintf(tail, sizeof tail, " (no reading for %.1f s; giving up)", popt.give_up_s);
        throw std::runtime_error(kind + ": " + (h.message.empty() ? h.status : h.message) + tail);
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
  };
  if (kind == "gyro") {
    auto gyro = reg.gyro.open(uri, ctx);
    std::fprintf(out, "t_s,wx_rps,wy_rps,wz_rps\n");
    drain(gyro, [&](const GyroSample& g) {
      return std::fprintf(out, "%.6f,%.7f,%.7f,%.7f\n", g.t_s, g.rate_rps.x(), g.rate_rps.y(), g.rate_rps.z());
    });
    return printed;
  }
  if (kind != "range") throw SourceError("sensor kind '" + kind + "': expected gyro or range");
  auto range = reg.range.open(uri, ctx);
  std::fprintf(out, "t_s,range_m,status\n");
  drain(range, [&](const RangeSample& r) { return std::fprintf(out, "%.6f,%.3f,%s\n", r.t_s, r.range_m, to_string(r.status)); });
  return printed;
}

}  // namespace egoflow::live
