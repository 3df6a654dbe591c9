#include "egoflow/live/live.hpp"

#include <arpa/inet.h>
#include <netdb.h>
#include <pthread.h>
#include <signal.h>
#include <sys/socket.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstring>
#include <deque>
#include <mutex>
#include <sstream>
#include <thread>

#ifdef EGOFLOW_LIVE_HAVE_I2C
#include "egoflow/i2c/l3gd20h.hpp"
#endif
#ifdef EGOFLOW_LIVE_HAVE_SERIAL
#include "egoflow/serial/hrlv_serial.hpp"
#endif
#ifdef EGOFLOW_LIVE_HAVE_GPIO
#include "egoflow/gpio/pulse_width.hpp"
#endif
#include "egoflow/clock.hpp"
#include "egoflow/pi/raspivid.hpp"

namespace egoflow::live {

namespace {

using recorded::FormatError;
using recorded::Pull;

void sleep_until(double t_mono, const std::atomic<bool>& stop) {
  while (!stop) {
    const double d = t_mono - monotonic_s();
    if (d <= 0) return;
    std::this_thread::sleep_for(std::chrono::duration<double>(std::min(d, 0.05)));
  }
}

// scheme:rest of a source URI.
std::pair<std::string, std::string> split_uri(const std::string& uri) {
  const auto c = uri.find(':');
  if (c == std::string::npos) return {uri, ""};
  return {uri.substr(0, c), uri.substr(c + 1)};
}

// Samples from a sensor thread to the pipeline. Files: the producer waits when it is full and
// the consumer waits for the next sample (the run is then deterministic). Devices: the oldest
// sample goes when it is full (counted) and the consumer waits at most wait_s.
class Queue {
 public:
  Queue(bool device, double wait_s) : device_(device), wait_s_(wait_s) {}
  void push(std::vector<double> row, const std::atomic<bool>& stop) {
    std::unique_lock<std::mutex> l(m_);
    if (!device_)
      full_.wait(l, [&] { return q_.size() < kCapacity || stop || closed_; });
    else if (q_.size() >= kCapacity) {
      q_.pop_front();
      ++dropped_;
    }
    q_.push_back(std::move(row));
    ready_.notify_one();
  }
  void finish() {
    std::lock_guard<std::mutex> l(m_);
    ended_ = true;
    ready_.notify_all();
  }
  void close() {  // the consumer is gone: never block a producer again
    std::lock_guard<std::mutex> l(m_);
    closed_ = true;
    full_.notify_all();
  }
  Pull next(std::vector<double>& row) {
    std::unique_lock<std::mutex> l(m_);
    auto have = [&] { return !q_.empty() || ended_; };
    if (!device_)
      ready_.wait(l, have);
    else
      ready_.wait_for(l, std::chrono::duration<double>(wait_s_), have);
    if (q_.empty()) return ended_ ? Pull::end : Pull::later;
    row = std::move(q_.front());
    q_.pop_front();
    full_.notify_one();
    return Pull::sample;
  }
  std::size_t dropped() const {
    std::lock_guard<std::mutex> l(m_);
    return dropped_;
  }

 private:
  static constexpr std::size_t kCapacity = 4096;
  mutable std::mutex m_;
  std::condition_variable ready_, full_;
  std::deque<std::vector<double>> q_;
  bool device_, ended_ = false, closed_ = false;
  double wait_s_;
  std::size_t dropped_ = 0;
};

// The pipeline's view of a queue (the queue outlives the pipeline run: its thread may still push).
class QueueStream final : public recorded::SampleStream {
 public:
  explicit QueueStream(Queue& q) : q_(q) {}
  Pull next(std::vector<double>& row) override { return q_.next(row); }

 private:
  Queue& q_;
};

// Shared state of one sensor thread, for the status line and the summary.
struct SensorState {
  std::mutex m;
  std::string status = "starting";
  double last_value = NAN, rate_hz = 0;
  std::size_t count = 0, rejected = 0;
  void set(const std::string& s) {
    std::lock_guard<std::mutex> l(m);
    status = s;
  }
};

// A file stand-in for a sensor: its CSV rows pushed in order, optionally at their own times.
void file_thread(const std::string& path, const std::vector<std::string>& header, Queue& q, SensorState& st,
                 const std::atomic<bool>& stop, const std::function<double(double)>& wall_of, bool realtime,
                 const std::function<void(const std::vector<double>&)>& record) {
  try {
    recorded::CsvReader r(path, header);
    std::vector<double> row;
    st.set("ok");
    while (!stop && r.next(row)) {
      if (realtime) sleep_until(wall_of(row[0]), stop);
      if (record) record(row);
      {
        std::lock_guard<std::mutex> l(st.m);
        ++st.count;
        st.last_value = row[1];
      }
      q.push(row, stop);
    }
    st.set(stop ? "stopped" : "end of file");
  } catch (const std::exception& e) {
    st.set(std::string("error: ") + e.what());
  }
  q.finish();
}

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
#endif

#ifdef EGOFLOW_LIVE_HAVE_GPIO
// pwm:CHIP:LINE[:TRIGGER_LINE]: the pulse-width reader and, if given, the trigger.
std::pair<std::shared_ptr<gpio::HrlvPulseWidth>, std::shared_ptr<gpio::HrlvTrigger>> pwm_range(const std::string& uri,
                                                                                               const std::string& rest,
                                                                                               double origin) {
  std::vector<std::string> parts;
  std::stringstream ss(rest);
  for (std::string p; std::getline(ss, p, ':');) parts.push_back(p);
  if (parts.size() < 2) throw FormatError("range source '" + uri + "': expected pwm:CHIP:LINE[:TRIGGER_LINE]");
  gpio::PulseWidthOptions po;
  po.clock_origin_s = origin;
  auto pw = std::make_shared<gpio::HrlvPulseWidth>(gpio::open_edges(parts[0], unsigned(std::stoul(parts[1]))), po);
  std::shared_ptr<gpio::HrlvTrigger> trig;
  if (parts.size() > 2) trig = std::make_shared<gpio::HrlvTrigger>(gpio::open_output(parts[0], unsigned(std::stoul(parts[2]))));
  return {pw, trig};
}
#endif

struct UdpOut {
  int fd = -1;
  sockaddr_storage addr{};
  socklen_t len = 0;
  explicit UdpOut(const std::string& hostport) {
    const auto c = hostport.rfind(':');
    if (c == std::string::npos) throw FormatError("output udp '" + hostport + "': expected host:port");
    addrinfo hints{};
    hints.ai_family = AF_UNSPEC;
    hints.ai_socktype = SOCK_DGRAM;
    addrinfo* res = nullptr;
    const int rc = getaddrinfo(hostport.substr(0, c).c_str(), hostport.substr(c + 1).c_str(), &hints, &res);
    if (rc != 0 || !res) throw FormatError("output udp '" + hostport + "': " + gai_strerror(rc));
    fd = ::socket(res->ai_family, SOCK_DGRAM | SOCK_CLOEXEC, 0);
    std::memcpy(&addr, res->ai_addr, res->ai_addrlen);
    len = res->ai_addrlen;
    freeaddrinfo(res);
    if (fd < 0) throw FormatError("output udp '" + hostport + "': socket: " + std::strerror(errno));
  }
  ~UdpOut() {
    if (fd >= 0) ::close(fd);
  }
  bool send(const char* buf, std::size_t n) const {
    return ::sendto(fd, buf, n, MSG_DONTWAIT, reinterpret_cast<const sockaddr*>(&addr), len) == ssize_t(n);
  }
};

// Frames from a motion source, recorded as they pass (and paced, for a recording stand-in).
class PassThrough final : public recorded::MotionSource {
 public:
  PassThrough(recorded::MotionSource& inner, recorded::RecordingWriter* rec, const CameraModel<double>& cam,
              std::function<double(double)> wall_of, bool realtime, const std::atomic<bool>& stop)
      : inner_(inner),
        rec_(rec),
        layout_{cam.width_px, cam.height_px, 16},
        wall_of_(std::move(wall_of)),
        realtime_(realtime),
        stop_(stop),
        records_(layout_.bytes_per_frame()) {}
  bool next(recorded::MotionFrame& out) override {
    if (!inner_.next(out)) return false;
    if (realtime_) sleep_until(wall_of_(out.t_s), stop_);
    if (rec_) {
      const std::uint8_t* r = out.inline_records;
      if (!r && out.vectors) r = to_records(out);
      rec_->frame(out.t_s, frames_ == 0 ? nullptr : r ? r : blank());
    }
    ++frames_;
    return true;
  }
  std::vector<std::string> warnings() const override { return inner_.warnings(); }

 private:
  // A partition list in the Pi's layout: area-weighted mean per macroblock, rounded to whole
  // pixels (the layout's resolution; replay such a recording from its video.h264 for more).
  const std::uint8_t* to_records(const recorded::MotionFrame& f) {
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
  recorded::MotionSource& inner_;
  recorded::RecordingWriter* rec_;
  InlineVectorLayout layout_;
  std::function<double(double)> wall_of_;
  bool realtime_;
  const std::atomic<bool>& stop_;
  std::vector<std::uint8_t> records_;
  std::vector<Eigen::Vector3d> sum_;
  std::size_t frames_ = 0;
};

std::string fmt(const char* f, double v) {
  char b[48];
  std::snprintf(b, sizeof b, f, v);
  return b;
}

}  // namespace

LiveSummary run(const LiveConfig& cfg, const std::atomic<bool>& stop,
                const std::function<void(const EgoMotionEstimate&)>& on_estimate) {
  const double origin = monotonic_s();  // the run's clock: CLOCK_MONOTONIC − origin (devices)
  LiveSummary summary;
  const auto [mscheme, mrest] = split_uri(cfg.motion);
  // Camera and motion source.
  std::string cam_path = cfg.camera_path;
  if (cam_path.empty() && mscheme == "recording") cam_path = mrest + "/camera.yaml";
  if (cam_path.empty()) throw FormatError("camera.calibration: needed for motion source '" + cfg.motion + "'");
  const CameraModel<double> cam = recorded::read_camera_yaml(cam_path);
  std::unique_ptr<recorded::RecordingWriter> rec;
  if (!cfg.record_dir.empty()) rec = std::make_unique<recorded::RecordingWriter>(cfg.record_dir, cam);
  std::unique_ptr<recorded::MotionSource> motion;
  std::vector<double> times;
  if (mscheme == "recording") {
    times = recorded::read_frames_pts(mrest + "/frames.pts");
    motion = recorded::vectors_source(mrest, cam, times);
  } else if (mscheme == "raspivid") {
    pi::RaspividOptions ro;
    const auto c = mrest.find(':');
    ro.vectors_path = mrest.substr(0, c);
    if (c != std::string::npos) ro.pts_path = mrest.substr(c + 1);
    ro.clock_origin_s = origin;
    ro.align_pts_to_arrival = cfg.pts_on_arrival;
    motion = pi::open_raspivid(ro, cam);
  } else if (mscheme == "camera") {
    if (!cfg.camera_factory)
      throw FormatError("motion source '" + cfg.motion + "': this build has no camera module (v4l2 + ffmpeg)");
    motion = cfg.camera_factory(mrest, cam, origin, cfg.record_dir.empty() ? std::string() : cfg.record_dir + "/video.h264");
  } else {
    throw FormatError("motion source '" + cfg.motion + "': expected raspivid:VECTORS[:PTS], camera:DEVICE or recording:DIR");
  }
  // File stand-ins keep their own times; paced, time t of the recording plays at origin + (t − t0).
  const double t0 = times.empty() ? 0.0 : times.front();
  const auto wall_of = [origin, t0](double t) { return origin + (t - t0); };

  std::atomic<bool> halt{false};  // the sensor threads' stop: set on the way out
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
  std::vector<std::thread> threads;
  SensorState gyro_st, range_st, att_st;
  const bool file_mode = !cfg.realtime;
  std::unique_ptr<Queue> gyro_q, range_q, att_q;
  recorded::PipelineSources src;
  src.expected_frames = times.size();

  // A file stand-in for a sensor: its queue (the pipeline waits for it unless paced) and thread,
  // recording each row through `record` when there is a recording.
  using RowSink = std::function<void(const std::vector<double>&)>;
  auto file_source = [&](const std::string& path, const std::vector<std::string>& header, double wait_s, SensorState& st,
                         const RowSink& record) {
    auto q = std::make_unique<Queue>(!file_mode, wait_s);
    threads.emplace_back(file_thread, path, header, std::ref(*q), std::ref(st), std::cref(halt), wall_of, cfg.realtime,
                         rec ? record : RowSink());
    return q;
  };

  // Gyro.
  const auto [gscheme, grest] = split_uri(cfg.gyro.source);
  if (gscheme == "file") {
    gyro_q = file_source(grest, recorded::gyro_header(), 0.05, gyro_st,
                         [&](const std::vector<double>& v) { rec->gyro(v[0], v[1], v[2], v[3]); });
  } else if (gscheme == "i2c") {
#ifdef EGOFLOW_LIVE_HAVE_I2C
    auto dev = std::make_shared<i2c::L3gd20h>(gyro_options(grest, cfg.gyro, origin));
    const i2c::GyroStatus s = dev->open();
    if (s != i2c::GyroStatus::ok) throw std::runtime_error("gyro: " + dev->message());
    if (cfg.gyro.calibrate_s > 0 && !dev->calibrate_bias(cfg.gyro.calibrate_s))
      throw std::runtime_error("gyro: " + dev->message());
    gyro_q = std::make_unique<Queue>(true, 0.05);
    threads.emplace_back([dev, &q = *gyro_q, &st = gyro_st, &halt, r = rec.get()]() {
      std::vector<i2c::GyroReading> buf;
      buf.reserve(64);
      while (!halt) {
        buf.clear();
        const i2c::GyroStatus gs = dev->poll(buf);
        // A fault is not the end in flight: poll() reopens and reconfigures the part (a loose
        // wire can come back), and the status line says so.
        st.set(gs == i2c::GyroStatus::ok || gs == i2c::GyroStatus::no_data
                   ? "ok"
                   : std::string(i2c::to_string(gs)) + ": " + dev->message() + " (reconnecting)");
        for (const auto& g : buf) {
          if (r) r->gyro(g.t_s, g.rate_rps.x(), g.rate_rps.y(), g.rate_rps.z());
          q.push({g.t_s, g.rate_rps.x(), g.rate_rps.y(), g.rate_rps.z()}, halt);
        }
        {
          std::lock_guard<std::mutex> l(st.m);
          st.count += buf.size();
          st.rate_hz = dev->measured_odr_hz();
        }
        std::this_thread::sleep_for(std::chrono::milliseconds(10));
      }
      q.finish();
    });
#else
    throw FormatError("gyro source '" + cfg.gyro.source + "': this build has no i2c component");
#endif
  } else if (gscheme != "none") {
    throw FormatError("gyro source '" + cfg.gyro.source + "': expected i2c:BUS[:ADDRESS], file:PATH or none");
  }
  if (gyro_q) src.gyro = std::make_unique<QueueStream>(*gyro_q);

  // Range.
  const auto [rscheme, rrest] = split_uri(cfg.range);
  auto range_reader = [&](auto read_one) {
    range_q = std::make_unique<Queue>(true, 0.0);
    threads.emplace_back([read_one, &q = *range_q, &st = range_st, &halt, r = rec.get()]() mutable {
      while (!halt) {
        const RangeSample s = read_one();
        // Good, no-echo and below-minimum readings are values the pipeline classifies itself
        // (as from range.csv); timeouts and garbled lines are not readings.
        const bool value =
            s.status == RangeStatus::good || s.status == RangeStatus::no_echo || s.status == RangeStatus::below_minimum;
        std::lock_guard<std::mutex> l(st.m);
        // No reading: the backend reopens the port or keeps listening, and the status says so.
        st.status = s.status == RangeStatus::timeout ? std::string("timeout (reconnecting)") : std::string(to_string(s.status));
        if (!value) {
          ++st.rejected;
          continue;
        }
        ++st.count;
        st.last_value = s.range_m;
        if (r) r->range(s.t_s, s.range_m);
        q.push({s.t_s, s.range_m}, halt);
      }
      q.finish();
    });
  };
  if (rscheme == "file") {
    range_q = file_source(rrest, recorded::range_header(), 0.0, range_st,
                          [&](const std::vector<double>& v) { rec->range(v[0], v[1]); });
  } else if (rscheme == "serial") {
#ifdef EGOFLOW_LIVE_HAVE_SERIAL
    serial::HrlvSerialOptions so;
    so.path = rrest;
    so.clock_origin_s = origin;
    auto port = std::make_shared<serial::HrlvSerial>(so);
    range_reader([port]() { return port->read(); });
#else
    throw FormatError("range source '" + cfg.range + "': this build has no serial component");
#endif
  } else if (rscheme == "pwm") {
#ifdef EGOFLOW_LIVE_HAVE_GPIO
    const auto [pw, trig] = pwm_range(cfg.range, rrest, origin);
    range_reader([pw = pw, trig = trig]() {
      if (trig) trig->trigger();  // one reading per trigger, at the thread's pace (~10 Hz)
      return pw->read();
    });
#else
    throw FormatError("range source '" + cfg.range + "': this build has no gpio component");
#endif
  } else if (rscheme != "none") {
    throw FormatError("range source '" + cfg.range + "': expected serial:PORT, pwm:CHIP:LINE[:TRIGGER], file:PATH or none");
  }
  if (range_q) src.range = std::make_unique<QueueStream>(*range_q);

  // Attitude (an autopilot's estimate; a file stand-in here).
  const auto [ascheme, arest] = split_uri(cfg.attitude);
  if (ascheme == "file") {
    att_q = file_source(arest, recorded::attitude_header(), 0.0, att_st,
                        [&](const std::vector<double>& v) { rec->attitude(v[0], v[1], v[2]); });
    src.attitude = std::make_unique<QueueStream>(*att_q);
  } else if (ascheme != "none") {
    throw FormatError("attitude source '" + cfg.attitude + "': expected file:PATH or none");
  }

  pthread_sigmask(SIG_SETMASK, &old_mask, nullptr);

  // Outputs.
  std::FILE* csv = nullptr;
  std::unique_ptr<std::FILE, int (*)(std::FILE*)> csv_guard(nullptr, &std::fclose);
  if (cfg.csv == "stdout")
    csv = stdout;
  else if (cfg.csv != "none" && !cfg.csv.empty()) {
    csv = std::fopen(cfg.csv.c_str(), "wb");
    if (!csv) throw FormatError(cfg.csv + ": cannot create");
    csv_guard.reset(csv);
  }
  std::unique_ptr<UdpOut> udp;
  if (cfg.udp != "none" && !cfg.udp.empty()) udp = std::make_unique<UdpOut>(cfg.udp);
  const bool status = cfg.status == "on" || (cfg.status == "auto" && isatty(STDERR_FILENO));
  if (csv) {
    recorded::write_estimate_header(csv);
    std::fflush(csv);
  }

  src.motion = std::make_unique<PassThrough>(*motion, rec.get(), cam, wall_of, cfg.realtime && mscheme == "recording", stop);

  std::size_t frames = 0, valid = 0;
  double last_status = 0;
  char row[512];
  auto sink = [&](const EgoMotionEstimate& e) {
    ++frames;
    valid += e.valid;
    const std::size_t n = recorded::format_estimate_row(row, sizeof row, e);
    if (csv) {
      std::fwrite(row, 1, n, csv);
      std::fflush(csv);  // one line per frame, as it happens
    }
    if (udp && !udp->send(row, n)) ++summary.udp_errors;
    if (on_estimate) on_estimate(e);
    const double now = monotonic_s();
    if (status && now - last_status > 0.5) {
      last_status = now;
      std::string g, r;
      {
        std::lock_guard<std::mutex> l(gyro_st.m);
        g = gyro_q ? gyro_st.status + (gyro_st.rate_hz > 0 ? fmt(" %.0f Hz", gyro_st.rate_hz) : "") : "none";
      }
      {
        std::lock_guard<std::mutex> l(range_st.m);
        r = range_q ? range_st.status + fmt(" %.3f m", range_st.last_value) : "none";
      }
      std::fprintf(stderr, "\r%7.1f s  %zu frames  valid %5.1f %%  gyro %s  range %s  v %+.2f %+.2f m/s  yaw %+6.1f deg/s   ",
                   e.t_s, frames, 100.0 * double(valid) / double(frames), g.c_str(), r.c_str(), e.velocity_mps.x(),
                   e.velocity_mps.y(), e.yaw_rate_rps * 180 / M_PI);
    }
  };
  auto shutdown = [&]() {
    halt = true;
    for (Queue* q : {gyro_q.get(), range_q.get(), att_q.get()})
      if (q) q->close();
    for (auto& t : threads) t.join();
    threads.clear();
  };
  try {
    recorded::ReplayOptions popt = cfg.pipeline;
    summary.pipeline = recorded::run_pipeline(cam, std::move(src), popt, sink, {}, &stop);
  } catch (...) {
    shutdown();
    throw;
  }
  shutdown();
  if (status) std::fprintf(stderr, "\n");
  if (rec) rec->close();
  summary.gyro_samples = gyro_st.count;
  summary.range_readings = range_st.count;
  summary.range_rejected = range_st.rejected;
  summary.gyro_status = gyro_q ? gyro_st.status : "none";
  summary.range_status = range_q ? range_st.status : "none";
  return summary;
}

std::size_t print_sensor(const std::string& kind, const std::string& uri, std::size_t count, std::FILE* out,
                         const std::atomic<bool>& stop, const SensorPrintOptions& popt) {
  const auto [scheme, rest] = split_uri(uri);
  const double origin = monotonic_s();
  std::size_t printed = 0;
  // Bring-up gives up on a fault that yields no reading for give_up_s (live keeps retrying).
  double last_reading_s = origin;
  auto give_up_if_silent = [&](const std::string& what) {
    if (monotonic_s() - last_reading_s > popt.give_up_s)
      throw std::runtime_error(kind + ": " + what + fmt(" (no reading for %.1f s; giving up)", popt.give_up_s));
  };
  if (kind == "gyro") {
    std::fprintf(out, "t_s,wx_rps,wy_rps,wz_rps\n");
    if (scheme == "file") {
      recorded::CsvReader r(rest, recorded::gyro_header());
      std::vector<double> v;
      while (printed < count && !stop && r.next(v))
        printed += std::fprintf(out, "%.6f,%.7f,%.7f,%.7f\n", v[0], v[1], v[2], v[3]) > 0;
      return printed;
    }
#ifdef EGOFLOW_LIVE_HAVE_I2C
    if (scheme == "i2c") {
      const i2c::L3gd20hOptions go = gyro_options(rest, popt.gyro, origin);
      i2c::L3gd20h g(go, popt.i2c_device ? popt.i2c_device : i2c::system_device());
      if (g.open() != i2c::GyroStatus::ok) throw std::runtime_error("gyro: " + g.message());
      std::fprintf(stderr, "L3GD20%s at 0x%02X on %s: %.0f Hz, %.1f Hz low-pass, %d dps, die %.0f C\n",
                   g.config().who_am_i == 0xD7 ? "H" : "", g.config().address, go.bus.c_str(), g.config().odr_hz,
                   g.config().bandwidth_hz, g.config().full_scale_dps, g.temperature_c());
      std::vector<i2c::GyroReading> buf;
      std::string last;
      while (printed < count && !stop) {
        buf.clear();
        const i2c::GyroStatus s = g.poll(buf);
        if (s != i2c::GyroStatus::ok && s != i2c::GyroStatus::no_data && g.message() != last) {
          last = g.message();
          std::fprintf(stderr, "gyro: %s: %s\n", i2c::to_string(s), last.c_str());
        }
        if (!buf.empty())
          last_reading_s = monotonic_s();
        else
          give_up_if_silent(s == i2c::GyroStatus::no_data ? std::string("no samples from the FIFO")
                                                          : std::string(i2c::to_string(s)) + ": " + g.message());
        for (const auto& r : buf) {
          if (printed >= count) break;
          printed += std::fprintf(out, "%.6f,%.7f,%.7f,%.7f\n", r.t_s, r.rate_rps.x(), r.rate_rps.y(), r.rate_rps.z()) > 0;
        }
        std::fflush(out);
        std::this_thread::sleep_for(std::chrono::milliseconds(20));
      }
      return printed;
    }
#endif
    throw FormatError("gyro source '" + uri + "': expected i2c:BUS[:ADDRESS] or file:PATH (in this build)");
  }
  if (kind != "range") throw FormatError("sensor kind '" + kind + "': expected gyro or range");
  std::fprintf(out, "t_s,range_m,status\n");
  std::function<RangeSample()> read;
  if (scheme == "file") {
    auto r = std::make_shared<recorded::CsvReader>(rest, recorded::range_header());
    read = [r]() {
      std::vector<double> v;
      RangeSample s;
      s.status = RangeStatus::timeout;
      if (r->next(v)) s = RangeSample{v[0], v[1], RangeStatus::good};
      return s;
    };
    while (printed < count && !stop) {
      const RangeSample s = read();
      if (s.status == RangeStatus::timeout) break;
      printed += std::fprintf(out, "%.6f,%.3f,%s\n", s.t_s, s.range_m, to_string(s.status)) > 0;
    }
    return printed;
  }
#ifdef EGOFLOW_LIVE_HAVE_SERIAL
  if (scheme == "serial") {
    serial::HrlvSerialOptions so;
    so.path = rest;
    so.clock_origin_s = origin;
    auto port = std::make_shared<serial::HrlvSerial>(so);
    read = [port, &give_up_if_silent]() {
      const RangeSample s = port->read();
      if (s.status == RangeStatus::garbled || s.status == RangeStatus::timeout) {
        std::fprintf(stderr, "range: %s\n", port->message().c_str());
        give_up_if_silent(port->message());
      }
      return s;
    };
  }
#endif
#ifdef EGOFLOW_LIVE_HAVE_GPIO
  if (scheme == "pwm") {
    auto pw = pwm_range(uri, rest, origin).first;
    read = [pw, &give_up_if_silent]() {
      const RangeSample s = pw->read();
      if (s.status == RangeStatus::garbled || s.status == RangeStatus::timeout) {
        std::fprintf(stderr, "range: %s\n", pw->message().c_str());
        give_up_if_silent(pw->message());
      }
      return s;
    };
  }
#endif
  if (!read) throw FormatError("range source '" + uri + "': expected serial:PORT, pwm:CHIP:LINE or file:PATH (in this build)");
  while (printed < count && !stop) {
    const RangeSample s = read();
    if (s.status != RangeStatus::timeout) last_reading_s = monotonic_s();
    printed += std::fprintf(out, "%.6f,%.3f,%s\n", s.t_s, s.range_m, to_string(s.status)) > 0;
    std::fflush(out);
  }
  return printed;
}

}  // namespace egoflow::live
