#include "egoflow/sim/render.hpp"

#include <algorithm>
#include <cmath>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <random>
#include <stdexcept>

#include "egoflow/recorded/recording.hpp"

namespace egoflow::sim {

namespace {

// Periodic value noise (period `n` texels at every octave), so the procedural ground tiles
// without seams. Written here: OpenCV has no noise generator of this kind.
std::vector<float> procedural_texture(int n, std::uint64_t seed) {
  auto hash = [seed](int i, int j, int o) {
    std::uint64_t h = seed * 0x9E3779B97F4A7C15ull + std::uint64_t(i) * 0xBF58476D1CE4E5B9ull +
                      std::uint64_t(j) * 0x94D049BB133111EBull + std::uint64_t(o) * 0xD6E8FEB86659FD93ull;
    h ^= h >> 31;
    h *= 0x9E3779B97F4A7C15ull;
    h ^= h >> 29;
    return float(h >> 40) / float(1 << 24);
  };
  std::vector<float> img(std::size_t(n) * std::size_t(n), 0.0f);
  float amp = 0.5f, total = 0;
  for (int o = 0, cells = 16; o < 6 && cells <= n; ++o, cells *= 2, amp *= 0.62f) {
    const float scale = float(cells) / float(n);
    for (int y = 0; y < n; ++y)
      for (int x = 0; x < n; ++x) {
        const float u = float(x) * scale, v = float(y) * scale;
        const int i = int(u), j = int(v);
        const float fu = u - float(i), fv = v - float(j);
        const float su = fu * fu * (3 - 2 * fu), sv = fv * fv * (3 - 2 * fv);
        const int i1 = (i + 1) % cells, j1 = (j + 1) % cells;
        const float a = hash(i, j, o), b = hash(i1, j, o), c = hash(i, j1, o), d = hash(i1, j1, o);
        img[std::size_t(y) * std::size_t(n) + std::size_t(x)] +=
            amp * ((a * (1 - su) + b * su) * (1 - sv) + (c * (1 - su) + d * su) * sv);
      }
    total += amp;
  }
  // Pebbles: small discs of their own brightness give the sharp edges a real ground has.
  std::mt19937_64 rng(seed ^ 0x5eed);
  std::uniform_real_distribution<float> U(0, 1);
  for (int k = 0; k < n * n / 400; ++k) {
    const float cx = U(rng) * float(n), cy = U(rng) * float(n), r = 1.5f + 5.0f * U(rng) * U(rng), val = U(rng) * total;
    for (int dy = -int(r) - 1; dy <= int(r) + 1; ++dy)
      for (int dx = -int(r) - 1; dx <= int(r) + 1; ++dx) {
        const float d = std::hypot(float(dx) + 0.5f - (cx - std::floor(cx)), float(dy) + 0.5f - (cy - std::floor(cy)));
        const float w = std::clamp(r - d + 0.5f, 0.0f, 1.0f);
        if (w <= 0) continue;
        const int x = ((int(cx) + dx) % n + n) % n, y = ((int(cy) + dy) % n + n) % n;
        float& p = img[std::size_t(y) * std::size_t(n) + std::size_t(x)];
        p = (1 - w) * p + w * val;
      }
  }
  for (float& p : img) p = 0.1f + 0.8f * p / total;
  return img;
}

// splitmix64 → standard normal (Box–Muller): a per-row generator that is cheap to seed, so the
// noise of a frame does not depend on how rows are split between threads.
struct RowNoise {
  std::uint64_t s;
  bool have = false;
  float spare = 0;
  std::uint64_t next() {
    std::uint64_t z = (s += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
  }
  float normal() {
    if (have) {
      have = false;
      return spare;
    }
    const double u1 = (double(next() >> 11) + 1.0) * 0x1.0p-53, u2 = double(next() >> 11) * 0x1.0p-53;
    const double r = std::sqrt(-2.0 * std::log(u1));
    spare = float(r * std::sin(2 * M_PI * u2));
    have = true;
    return float(r * std::cos(2 * M_PI * u2));
  }
};

}  // namespace

Ground::Ground(const GroundOptions& opt) : opt_(opt), slope_tan_(std::tan(opt.slope_rad.x()), std::tan(opt.slope_rad.y())) {
  if (!(opt.texel_m > 0)) throw std::runtime_error("texel size must be positive, got " + std::to_string(opt.texel_m) + " m");
  Level base;
  if (opt.texture_path.empty()) {
    base.w = base.h = 1024;
    base.v = procedural_texture(1024, opt.seed);
  } else {
    if (!recorded::file_exists(opt.texture_path)) throw std::runtime_error(opt.texture_path + ": cannot open the texture image");
    const cv::Mat img = cv::imread(opt.texture_path, cv::IMREAD_GRAYSCALE);
    if (img.empty())
      throw std::runtime_error(opt.texture_path + ": cannot read the texture image (expected a PNG, JPEG, PGM, ... file)");
    if (img.cols < 16 || img.rows < 16)
      throw std::runtime_error(opt.texture_path + ": texture is " + std::to_string(img.cols) + "x" + std::to_string(img.rows) +
                               " pixels, expected at least 16x16");
    base.w = img.cols;
    base.h = img.rows;
    base.v.resize(std::size_t(base.w) * std::size_t(base.h));
    for (int y = 0; y < base.h; ++y)
      for (int x = 0; x < base.w; ++x)
        base.v[std::size_t(y) * std::size_t(base.w) + std::size_t(x)] = float(img.at<std::uint8_t>(y, x)) / 255.0f;
  }
  if (opt.contrast != 1.0)
    for (float& p : base.v) p = std::clamp(0.5f + float(opt.contrast) * (p - 0.5f), 0.0f, 1.0f);
  levels_.push_back(std::move(base));
  // Mip levels by 2×2 box averaging of even-sized levels: consistent with both tilings.
  while (levels_.back().w >= 8 && levels_.back().h >= 8 && levels_.size() < 12) {
    const Level& a = levels_.back();
    Level b;
    b.w = a.w / 2;
    b.h = a.h / 2;
    b.v.resize(std::size_t(b.w) * std::size_t(b.h));
    for (int y = 0; y < b.h; ++y)
      for (int x = 0; x < b.w; ++x) {
        const float* r0 = &a.v[std::size_t(2 * y) * std::size_t(a.w) + std::size_t(2 * x)];
        const float* r1 = r0 + a.w;
        b.v[std::size_t(y) * std::size_t(b.w) + std::size_t(x)] = 0.25f * (r0[0] + r0[1] + r1[0] + r1[1]);
      }
    levels_.push_back(std::move(b));
  }
}

Ground::Lod Ground::lod(double footprint_m) const noexcept {
  const double l = std::log2(std::max(1.0, footprint_m / opt_.texel_m));
  Lod d;
  d.level = std::min(int(l), int(levels_.size()) - 2);
  d.blend = float(std::clamp(l - d.level, 0.0, 1.0));
  return d;
}

int Ground::wrap(int i, int n) const noexcept {
  if (!opt_.mirror) return ((i % n) + n) % n;
  int m = ((i % (2 * n)) + 2 * n) % (2 * n);
  return m < n ? m : 2 * n - 1 - m;
}

float Ground::bilinear(const Level& l, double u, double v) const noexcept {
  const double fu = std::floor(u), fv = std::floor(v);
  const int i = int(fu), j = int(fv);
  const float a = float(u - fu), b = float(v - fv);
  const int x0 = wrap(i, l.w), x1 = wrap(i + 1, l.w), y0 = wrap(j, l.h), y1 = wrap(j + 1, l.h);
  const float* r0 = &l.v[std::size_t(y0) * std::size_t(l.w)];
  const float* r1 = &l.v[std::size_t(y1) * std::size_t(l.w)];
  return (1 - b) * ((1 - a) * r0[x0] + a * r0[x1]) + b * ((1 - a) * r1[x0] + a * r1[x1]);
}

float Ground::sample(double x_m, double y_m, const Lod& lod) const noexcept {
  // Texel centres at integer + 0.5 of each level; level k texels are 2^k base texels.
  const double s0 = 1.0 / (opt_.texel_m * double(1 << lod.level));
  const float a = bilinear(levels_[std::size_t(lod.level)], x_m * s0 - 0.5, y_m * s0 - 0.5);
  if (lod.blend <= 0) return a;
  const float b = bilinear(levels_[std::size_t(lod.level) + 1], x_m * s0 * 0.5 - 0.5, y_m * s0 * 0.5 - 0.5);
  return a + lod.blend * (b - a);
}

double Ground::intersect(const Eigen::Vector3d& c, const Eigen::Vector3d& d) const noexcept {
  // Ground: z = a·x + b·y (z down). c.z + k·d.z = a·(c.x + k·d.x) + b·(c.y + k·d.y).
  const double a = slope_tan_.x(), b = slope_tan_.y();
  const double den = d.z() - a * d.x() - b * d.y();
  if (den <= 1e-6) return -1;  // above the horizon
  return (a * c.x() + b * c.y() - c.z()) / den;
}

Renderer::Renderer(const CameraModel<double>& cam, const Ground& ground, const RenderOptions& opt)
    : cam_(cam), ground_(ground), opt_(opt) {
  if (opt_.supersample < 1 || opt_.supersample > 4) throw std::runtime_error("supersampling must be 1 to 4 per axis");
  const int n = opt_.supersample;
  rays_.resize(std::size_t(cam.width_px) * std::size_t(cam.height_px) * std::size_t(n * n) * 2);
  std::size_t k = 0;
  for (int y = 0; y < cam.height_px; ++y)
    for (int x = 0; x < cam.width_px; ++x)
      for (int sy = 0; sy < n; ++sy)
        for (int sx = 0; sx < n; ++sx) {
          // Pixel (x, y) covers [x − ½, x + ½]: OpenCV's convention, centre at the integer.
          const Eigen::Vector2d p(x - 0.5 + (sx + 0.5) / n, y - 0.5 + (sy + 0.5) / n);
          const Eigen::Vector2d r = cam.undistort(p, 20);
          rays_[k++] = float(r.x());
          rays_[k++] = float(r.y());
        }
}

std::vector<Eigen::Vector2d> Renderer::object_positions(const Trajectory& traj, double t_s,
                                                        const std::vector<MovingObject>& objects) {
  std::vector<Eigen::Vector2d> out;
  const Pose p = traj.pose(t_s);
  for (const MovingObject& o : objects) {
    const double a = o.phase_rad + o.angular_rate_rps * t_s;
    out.emplace_back(p.centre_w.x() + o.orbit_m * std::cos(a), p.centre_w.y() + o.orbit_m * std::sin(a));
  }
  return out;
}

void Renderer::render(const Trajectory& traj, double t_s, double gain, const std::vector<MovingObject>& objects,
                      std::uint64_t seed, std::uint64_t frame, std::uint8_t* out) const {
  const int n = opt_.supersample, ns = n * n;
  // One pose per time slot of the exposure; each subsample of a pixel takes a different slot.
  struct Slot {
    Eigen::Matrix3d R;
    Eigen::Vector3d C;
    std::vector<Eigen::Vector2d> objects;
    std::vector<double> object_angle;
  };
  auto make_slots = [&](double t_centre, std::vector<Slot>& slots) {
    slots.resize(static_cast<std::size_t>(ns));
    for (int s = 0; s < ns; ++s) {
      const double t = t_centre + opt_.exposure_s * ((s + 0.5) / ns - 0.5);
      const Pose p = traj.pose(t);
      Slot& sl = slots[std::size_t(s)];
      sl.R = p.world_R_cam();
      sl.C = p.centre_w;
      sl.objects = object_positions(traj, t, objects);
      sl.object_angle.clear();
      for (const MovingObject& o : objects) sl.object_angle.push_back(o.phase_rad + o.angular_rate_rps * t);
    }
  };
  const int W = cam_.width_px, H = cam_.height_px;
  // A rolling shutter exposes row y at t_s + readout·(y/(H − 1) − ½) (the frame's time is its
  // middle row's); a global one exposes every row at t_s, and the slots are made once.
  auto row_time = [&](int y) {
    if (opt_.readout_s <= 0 || H < 2) return t_s;
    const double r = double(opt_.bottom_up ? H - 1 - y : y) / double(H - 1);
    return t_s + opt_.readout_s * (r - 0.5);
  };
  std::vector<Slot> global_slots;
  if (opt_.readout_s <= 0) make_slots(t_s, global_slots);
  // Filter the texture for the ground spacing of the subsamples at the image centre.
  const Pose p0 = traj.pose(t_s);
  const Eigen::Vector3d axis = p0.world_R_cam() * Eigen::Vector3d(0, 0, 1);
  const double k_axis = ground_.intersect(p0.centre_w, axis);
  const double depth = k_axis > 0 ? k_axis : p0.height_m() / std::max(0.2, p0.world_R_cam()(2, 2));
  const Ground::Lod lod = ground_.lod(depth / (cam_.focal() * n));
  cv::parallel_for_(cv::Range(0, H), [&](const cv::Range& rows) {
    std::vector<Slot> row_slots;
    for (int y = rows.start; y < rows.end; ++y) {
      if (opt_.readout_s > 0) make_slots(row_time(y), row_slots);
      const std::vector<Slot>& slots = opt_.readout_s > 0 ? row_slots : global_slots;
      RowNoise noise{seed * 0x2545F4914F6CDD1Dull ^ (frame << 20) ^ std::uint64_t(y)};
      const float* ray = &rays_[std::size_t(y) * std::size_t(W) * std::size_t(ns) * 2];
      for (int x = 0; x < W; ++x) {
        float acc = 0;
        for (int s = 0; s < ns; ++s, ray += 2) {
          const Slot& sl = slots[std::size_t((s + x * 3 + y * 5) % ns)];  // scramble slots between pixels
          const Eigen::Vector3d d = sl.R * Eigen::Vector3d(ray[0], ray[1], 1.0);
          const double k = ground_.intersect(sl.C, d);
          if (k <= 0) continue;  // above the horizon: black
          const double gx = sl.C.x() + k * d.x(), gy = sl.C.y() + k * d.y();
          float v = -1;
          for (std::size_t o = 0; o < objects.size(); ++o) {
            const double ox = gx - sl.objects[o].x(), oy = gy - sl.objects[o].y();
            if (ox * ox + oy * oy < objects[o].radius_m * objects[o].radius_m) {
              // The object's own texture, turning with it: the ground's, inverted, far away.
              const double c = std::cos(sl.object_angle[o]), sn = std::sin(sl.object_angle[o]);
              v = 1.0f - ground_.sample(500.0 + c * ox + sn * oy, 500.0 - sn * ox + c * oy, lod);
              break;
            }
          }
          if (v < 0) v = ground_.sample(gx, gy, lod);
          acc += v;
        }
        float px = float(gain) * 255.0f * acc / float(ns);
        if (opt_.noise_dn > 0) px += float(opt_.noise_dn) * noise.normal();
        out[std::size_t(y) * std::size_t(W) + std::size_t(x)] = std::uint8_t(std::clamp(std::lround(px), 0L, 255L));
      }
    }
  });
}

}  // namespace egoflow::sim
