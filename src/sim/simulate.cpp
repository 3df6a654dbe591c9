#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <memory>
#include <random>
#include <stdexcept>

#include "egoflow/core/geometry/rotation.hpp"
#include "egoflow/ffmpeg/live_encoder.hpp"
#include "egoflow/recorded/recording.hpp"
#include "egoflow/sim/simulator.hpp"

namespace egoflow::sim {

namespace {

using File = std::unique_ptr<std::FILE, int (*)(std::FILE*)>;

File create(const std::string& path) {
  std::FILE* f = std::fopen(path.c_str(), "wb");
  if (!f) throw std::runtime_error(path + ": cannot create");
  return File(f, &std::fclose);
}

void close_checked(File& f, const std::string& path) {
  if (std::fflush(f.get()) != 0 || std::ferror(f.get())) throw std::runtime_error(path + ": write failed (disk full?)");
  f.reset();
}

CameraModel<double> default_camera() {
  CameraModel<double> c;
  c.width_px = c.height_px = 480;
  c.fx = c.fy = 530;
  c.cx = c.cy = 239.5;
  c.fps = 30;
  return c;
}

// Where the ground point seen at pixel `px` at pose b is seen at pose a (nullopt-free: a huge
// value if it is behind the camera).
Eigen::Vector2d reproject(const CameraModel<double>& cam, const Ground& ground, const Pose& a, const Pose& b,
                          const Eigen::Vector2d& px) {
  const Eigen::Vector2d n = cam.undistort(px, 20);
  const Eigen::Vector3d ray = b.world_R_cam() * Eigen::Vector3d(n.x(), n.y(), 1);
  const double k = ground.intersect(b.centre_w, ray);
  if (k <= 0) return Eigen::Vector2d(1e9, 1e9);
  const Eigen::Vector3d X = b.centre_w + k * ray;
  const Eigen::Vector3d xa = a.world_R_cam().transpose() * (X - a.centre_w);
  if (xa.z() <= 1e-9) return Eigen::Vector2d(1e9, 1e9);
  return cam.project(Eigen::Vector2d(xa.x() / xa.z(), xa.y() / xa.z()));
}

// The Pi encoder's view of one frame: per macroblock the encoder's vector (area-weighted over
// its partitions), rounded to 2 px, clamped to ±64, and the SAD at that vector.
class PiVectorWriter {
 public:
  PiVectorWriter(const CameraModel<double>& cam, const Ground& ground, std::uint64_t seed, const PiEncoderModel* pi)
      : cam_(cam),
        ground_(ground),
        layout_(InlineVectorLayout::h264(cam.width_px, cam.height_px)),
        rng_(seed ^ 0x1b7a),
        tie_(0, 1),
        pi_(pi),
        sum_(std::size_t(layout_.mb_cols()) * std::size_t(layout_.mb_rows())),
        weight_(sum_.size()),
        vec_(sum_.size()),
        wrong_(sum_.size()),
        records_(layout_.bytes_per_frame()) {}

  /// The Pi's I-frame: a block of all zeros, vectors and SADs (valid until the next call).
  const std::uint8_t* intra_records() {
    std::fill(records_.begin(), records_.end(), std::uint8_t(0));
    return records_.data();
  }

  // To the Pi's 2-px steps. x264's vectors are quarter-pel, so ~1/8 of them sit exactly on an
  // odd pixel, a tie: broken at random (seeded), the reading's mean is the vector itself. A fixed
  // rule biases: half away from zero (lround) added +0.1 px to every vector's magnitude, read as
  // rotation and speed; half to even rounded a uniform 9-px field always down.
  int round_to_step(double v) {
    const double h = std::clamp(v, -64.0, 64.0) / 2, lo = std::floor(h);
    if (std::abs(h - lo - 0.5) < 1e-9) return 2 * int(lo + double(tie_(rng_)));
    return 2 * int(std::lround(h));
  }

  /// The frame's records (valid until the next call).
  const std::uint8_t* records(const ffmpeg::VectorFrame& vf, const std::uint8_t* prev, const std::uint8_t* cur,
                              const Pose& pose_prev, const Pose& pose_cur, std::vector<double>& errors, std::size_t& outliers) {
    const int cols = layout_.mb_cols(), rows = layout_.mb_rows();
    std::fill(sum_.begin(), sum_.end(), Eigen::Vector2d::Zero());
    std::fill(weight_.begin(), weight_.end(), 0.0);
    for (const auto& v : vf.vectors) {
      const int c = std::clamp(int(v.centre_px.x() / 16), 0, cols - 1), r = std::clamp(int(v.centre_px.y() / 16), 0, rows - 1);
      const double w = double(v.width_px) * double(v.height_px);
      sum_[std::size_t(r * cols + c)] += w * v.displacement_px.cast<double>();
      weight_[std::size_t(r * cols + c)] += w;
    }
    std::uniform_int_distribution<int> garbage(-32, 32);
    for (int r = 0; r < rows; ++r)
      for (int c = 0; c < cols; ++c) {
        const std::size_t b = std::size_t(r * cols + c);
        const Eigen::Vector2d centre(16.0 * c + 7.5, 16.0 * r + 7.5);
        if (weight_[b] > 0) {
          const Eigen::Vector2d d = sum_[b] / weight_[b];
          const Eigen::Vector2d truth = reproject(cam_, ground_, pose_prev, pose_cur, centre) - centre;
          const double e = (d - truth).norm();
          errors.push_back(e);
          wrong_[b] = e > 4;
          vec_[b] = Eigen::Vector2i(round_to_step(d.x()), round_to_step(d.y()));
        } else {
          wrong_[b] = 1;  // intra: the Pi still reports its search result, unrelated to the motion
          vec_[b] = Eigen::Vector2i(2 * garbage(rng_), 2 * garbage(rng_));
        }
      }
    if (pi_) add_pi_errors(cols, rows);
    std::fill(records_.begin(), records_.end(), std::uint8_t(0));
    for (int r = 0; r < rows; ++r)
      for (int c = 0; c < cols; ++c) {
        const std::size_t b = std::size_t(r * cols + c);
        if (wrong_[b]) ++outliers;
        const int vx = vec_[b].x(), vy = vec_[b].y();
        std::uint8_t* rec = &records_[(std::size_t(r) * std::size_t(layout_.stride_records()) + std::size_t(c)) * 4];
        const unsigned sad = std::min(65535u, block_sad(prev, cur, 16 * c, 16 * r, vx, vy));
        rec[0] = std::uint8_t(std::int8_t(vx));
        rec[1] = std::uint8_t(std::int8_t(vy));
        rec[2] = std::uint8_t(sad & 0xff);
        rec[3] = std::uint8_t(sad >> 8);
      }
    return records_.data();
  }

 private:
  // PiEncoderModel: a tail of unrelated vectors around the blocks the encoder got wrong (decided
  // on the x264 field, so the halo does not grow from itself), then one-step errors on the rest.
  void add_pi_errors(int cols, int rows) {
    std::uniform_real_distribution<double> U(0, 1);
    std::exponential_distribution<double> tail(1.0 / pi_->halo_scale_px);
    auto laplace = [&] { return (U(rng_) < 0.5 ? -1.0 : 1.0) * tail(rng_); };
    for (int r = 0; r < rows; ++r)
      for (int c = 0; c < cols; ++c) {
        const std::size_t b = std::size_t(r * cols + c);
        if (wrong_[b]) continue;
        bool near = false;
        for (int dr = -1; dr <= 1 && !near; ++dr)
          for (int dc = -1; dc <= 1 && !near; ++dc) {
            const int rr = r + dr, cc = c + dc;
            near = rr >= 0 && rr < rows && cc >= 0 && cc < cols && wrong_[std::size_t(rr * cols + cc)] == 1;
          }
        if (near && U(rng_) < pi_->halo_share) {
          vec_[b] = Eigen::Vector2i(round_to_step(laplace()), round_to_step(laplace()));
          wrong_[b] = 2;  // counted as an outlier, but not a seed of the halo
          continue;
        }
        for (int a = 0; a < 2; ++a)
          if (U(rng_) < pi_->off_step_share) vec_[b][a] = std::clamp(vec_[b][a] + (U(rng_) < 0.5 ? -2 : 2), -64, 64);
      }
  }

  unsigned block_sad(const std::uint8_t* prev, const std::uint8_t* cur, int x0, int y0, int vx, int vy) const {
    const int W = cam_.width_px, H = cam_.height_px;
    unsigned s = 0;
    for (int y = y0; y < std::min(y0 + 16, H); ++y)
      for (int x = x0; x < std::min(x0 + 16, W); ++x) {
        const int px = std::clamp(x + vx, 0, W - 1), py = std::clamp(y + vy, 0, H - 1);
        s += unsigned(std::abs(int(cur[std::size_t(y) * std::size_t(W) + std::size_t(x)]) -
                               int(prev[std::size_t(py) * std::size_t(W) + std::size_t(px)])));
      }
    return s;
  }
  CameraModel<double> cam_;
  const Ground& ground_;
  InlineVectorLayout layout_;
  std::mt19937_64 rng_;
  std::uniform_int_distribution<int> tie_;
  const PiEncoderModel* pi_;
  std::vector<Eigen::Vector2d> sum_;
  std::vector<double> weight_;
  std::vector<Eigen::Vector2i> vec_;
  std::vector<std::uint8_t> wrong_;  // 1: the encoder's vector is off by > 4 px (or intra); 2: Pi halo
  std::vector<std::uint8_t> records_;
};

Eigen::Vector3d write_sensors(recorded::RecordingWriter& rec, const SimOptions& opt, const Trajectory& traj, const Ground& ground,
                              double t_end, std::mt19937_64& rng, Eigen::Vector3d& bias_end) {
  const SensorErrors& se = opt.sensors;
  std::normal_distribution<double> N(0, 1);
  std::uniform_real_distribution<double> U(0, 1);
  Eigen::Vector3d gyro_bias;
  {
    const Eigen::Vector3d bias = se.gyro_bias_sigma_rps * Eigen::Vector3d(N(rng), N(rng), N(rng));
    gyro_bias = bias;
    // The real world's gyro: its axes turned from the camera's, a scale error, a bias that walks
    // and drifts, and its own clock (a sample stamped t measured the rate at camera time t + offset).
    const Eigen::Matrix3d gyro_R_cam = so3_exp(se.gyro_misalignment_rad).toRotationMatrix();
    Eigen::Vector3d walk = Eigen::Vector3d::Zero();
    const double dt = 1.0 / se.gyro_rate_hz, walk_step = se.gyro_bias_walk_rps_per_sqrt_s * std::sqrt(dt);
    for (long i = 0;; ++i) {
      const double t = -0.5 + double(i) / se.gyro_rate_hz;
      if (t > t_end + 0.5) break;
      if (walk_step > 0 && i > 0) walk += walk_step * Eigen::Vector3d(N(rng), N(rng), N(rng));
      const Eigen::Vector3d b = bias + walk + Eigen::Vector3d::Constant(se.gyro_bias_drift_rps_per_s * (t + 0.5));
      const Eigen::Vector3d w = (1 + se.gyro_scale_error) * (gyro_R_cam * traj.body_rate_rps(t + se.gyro_time_offset_s)) + b +
                                se.gyro_noise_rps * Eigen::Vector3d(N(rng), N(rng), N(rng));
      rec.gyro(t, w.x(), w.y(), w.z());
      bias_end = b;
    }
  }
  {
    const double phase = U(rng) / se.range_rate_hz;
    for (long i = 0;; ++i) {
      const double t = -0.5 + phase + double(i) / se.range_rate_hz;
      if (t > t_end + 0.5) break;
      const Pose p = traj.pose(t);
      // Along the optical axis, to where it meets the ground (height / cos(tilt) on flat ground).
      const double k = ground.intersect(p.centre_w, p.world_R_cam().col(2));
      double r = k > 0 ? k : se.range_max_m;
      r += (se.range_noise_m + se.range_noise_rel * r) * N(rng);
      r = std::round(r / se.range_resolution_m) * se.range_resolution_m;
      r = std::clamp(r, se.range_min_m, se.range_max_m);
      if (U(rng) < se.range_no_echo_probability) r = se.range_max_m;
      rec.range(t, r);
    }
  }
  if (opt.write_attitude) {
    const double off_r = se.attitude_offset_sigma_rad * N(rng), off_p = se.attitude_offset_sigma_rad * N(rng);
    for (long i = 0;; ++i) {
      const double t = -0.5 + double(i) / se.attitude_rate_hz;
      if (t > t_end + 0.5) break;
      const Pose p = traj.pose(t);
      rec.attitude(t, p.roll_rad + off_r + se.attitude_noise_rad * N(rng), p.pitch_rad + off_p + se.attitude_noise_rad * N(rng));
    }
  }
  return gyro_bias;
}

}  // namespace

SimSummary simulate(const SimOptions& opt, const std::function<void(std::size_t, std::size_t)>& progress) {
  const auto wall0 = std::chrono::steady_clock::now();
  if (opt.out_dir.empty()) throw std::runtime_error("no output directory given");
  CameraModel<double> cam = opt.camera_path.empty() ? default_camera() : recorded::read_camera_yaml(opt.camera_path);
  const double fps = opt.fps > 0 ? opt.fps : (cam.fps > 0 ? cam.fps : 30.0);
  cam.fps = fps;
  if ((cam.width_px & 1) || (cam.height_px & 1))
    throw std::runtime_error("camera image " + std::to_string(cam.width_px) + "x" + std::to_string(cam.height_px) +
                             ": H.264 (4:2:0) needs an even width and height");
  if (!(opt.drop_probability >= 0 && opt.drop_probability < 1)) throw std::runtime_error("drop probability must be in [0, 1)");
  Trajectory traj = opt.trajectory_path.empty() ? make_preset(opt.preset, opt.seconds)
                                                : load_trajectory(opt.trajectory_path, opt.file_attitude);
  if (opt.vibration.amplitude_rad != 0) {
    if (!(opt.vibration.frequency_hz > 0)) throw std::runtime_error("vibration frequency must be positive");
    const double a = opt.vibration.amplitude_rad, w = 2 * M_PI * opt.vibration.frequency_hz;
    traj = traj.with_extra_tilt([a, w](double t) { return Eigen::Vector2d(a * std::sin(w * t), a * std::cos(w * t)); });
  }

  std::mt19937_64 rng(opt.seed);
  std::normal_distribution<double> N(0, 1);
  std::uniform_real_distribution<double> U(0, 1);
  // Capture times: nominal slots, jittered (never reordered), some slots lost.
  SimSummary sum;
  std::vector<double> times;
  const long slots = long(std::floor(traj.duration_s() * fps + 1e-9)) + 1;
  for (long k = 0; k < slots; ++k) {
    const double jitter = std::clamp(opt.jitter_s * N(rng), -0.3 / fps, 0.3 / fps);
    const bool drop = k > 0 && U(rng) < opt.drop_probability;
    if (drop) {
      ++sum.dropped;
      continue;
    }
    times.push_back(double(k) / fps + (k > 0 ? jitter : 0.0));
  }
  // camera.yaml now (with the calibration error, if any: the frames are rendered with `cam`);
  // frames.pts, vectors.bin and the sensor files as they are made.
  CameraModel<double> written = cam;
  written.fx *= 1 + opt.calibration_error.focal_rel;
  written.fy *= 1 + opt.calibration_error.focal_rel;
  written.cx += opt.calibration_error.principal_px.x();
  written.cy += opt.calibration_error.principal_px.y();
  written.k1 += opt.calibration_error.k1;
  recorded::RecordingWriterOptions wo;
  wo.sync = false;  // written as fast as it renders; no power to lose
  recorded::RecordingWriter rec(opt.out_dir, written, wo);

  GroundOptions go = opt.ground;
  if (go.texture_path.empty()) go.seed = opt.seed;
  const Ground ground(go);
  const bool pi_model = opt.encoder == EncoderModel::pi;
  if (pi_model && !(opt.pi.off_step_share >= 0 && opt.pi.off_step_share <= 1 && opt.pi.halo_share >= 0 && opt.pi.halo_share <= 1))
    throw std::runtime_error("Pi encoder model: shares must be in [0, 1]");
  RenderOptions render = opt.render;
  if (pi_model) render.noise_dn = opt.pi.image_noise_dn;
  const Renderer renderer(cam, ground, render);
  std::vector<MovingObject> objects;
  for (int i = 0; i < opt.moving_objects; ++i) {
    MovingObject o;
    o.radius_m = opt.object_radius_m;
    o.orbit_m = 0.2 + 0.12 * (i % 3) + 0.1 * U(rng);
    o.angular_rate_rps = (i % 2 ? -1 : 1) * (0.8 + 0.8 * U(rng));
    o.phase_rad = 2 * M_PI * U(rng);
    objects.push_back(o);
  }

  ffmpeg::LiveEncoderOptions eo;
  eo.width_px = cam.width_px;
  eo.height_px = cam.height_px;
  eo.fps = fps;
  eo.encoder = "libx264";
  eo.record_path = opt.out_dir + "/video.h264";
  eo.x264_preset = opt.x264_preset;
  eo.crf = opt.crf;
  // As the reference stream settings (README): 16×16 partitions, one reference, no B-frames, a
  // single I-frame, a wide search so that fast flights stay inside the Pi's ±64 px.
  eo.x264_params = "partitions=none:ref=1:bframes=0:scenecut=0:me=umh:merange=64";
  const int intra_period = pi_model ? opt.pi.intra_period : 0;
  if (pi_model) {
    // The Pi's encoder: its cheap search, and its intra period as keyint (picamera's default).
    eo.x264_params = "partitions=none:ref=1:bframes=0:scenecut=0:" + opt.pi.x264_search;
    if (intra_period > 0)
      eo.x264_params += ":keyint=" + std::to_string(intra_period) + ":min-keyint=" + std::to_string(intra_period);
  }
  ffmpeg::LiveEncoder encoder(eo);
  sum.encoder = encoder.encoder();

  PiVectorWriter pi(cam, ground, opt.seed, pi_model ? &opt.pi : nullptr);
  const std::size_t npx = std::size_t(cam.width_px) * std::size_t(cam.height_px);
  std::vector<std::uint8_t> prev(npx), cur(npx);
  ffmpeg::VectorFrame decoded;
  std::vector<double> errors;
  std::size_t outliers = 0, blocks = 0;
  Pose pose_prev;
  for (std::size_t k = 0; k < times.size(); ++k) {
    const double t = times[k];
    const double gain = 1.0 + opt.brightness_amplitude * std::sin(2 * M_PI * t / opt.brightness_period_s);
    renderer.render(traj, t, gain, objects, opt.seed, std::uint64_t(k), cur.data());
    if (!encoder.push(cur.data(), cam.width_px, t, decoded))
      throw std::runtime_error("libx264 held a frame back (it must not with zerolatency)");
    const Pose pose = traj.pose(t);
    if (k > 0 && intra_period > 0 && k % std::size_t(intra_period) == 0) {
      rec.frame(t, pi.intra_records());
    } else if (k > 0) {
      rec.frame(t, pi.records(decoded, prev.data(), cur.data(), pose_prev, pose, errors, outliers));
      blocks += std::size_t(InlineVectorLayout::h264(cam.width_px, cam.height_px).blocks());
    } else {
      rec.frame(t, nullptr);  // the first frame has no vectors
    }
    pose_prev = pose;
    std::swap(prev, cur);
    if (progress) progress(k + 1, times.size());
  }

  {
    const std::string path = opt.out_dir + "/truth.csv";
    File f = create(path);
    std::fprintf(f.get(), "t_s,x_m,y_m,height_m,roll_rad,pitch_rad,yaw_rad\n");
    Eigen::Vector3d last = traj.pose(times.front()).centre_w;
    for (double t : times) {
      const Pose p = traj.pose(t);
      std::fprintf(f.get(), "%.6f,%.7f,%.7f,%.7f,%.9f,%.9f,%.9f\n", t, p.centre_w.x(), p.centre_w.y(), p.height_m(), p.roll_rad,
                   p.pitch_rad, wrap_angle(p.yaw_rad));
      sum.path_length_m += (p.centre_w - last).head<2>().norm();
      last = p.centre_w;
    }
    close_checked(f, path);
  }
  sum.gyro_bias_rps = write_sensors(rec, opt, traj, ground, times.back(), rng, sum.gyro_bias_end_rps);
  rec.close();

  sum.frames = times.size();
  if (!errors.empty()) {
    std::nth_element(errors.begin(), errors.begin() + std::ptrdiff_t(errors.size() / 2), errors.end());
    sum.median_vector_error_px = errors[errors.size() / 2];
  }
  sum.outlier_share = blocks ? double(outliers) / double(blocks) : 0;
  sum.seconds_wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();
  return sum;
}

}  // namespace egoflow::sim
