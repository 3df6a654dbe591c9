// The simulator's camera: geometry against a direct ray cast, tiling, shifts, noise, blur, objects.
#include <catch2/catch.hpp>
#include <cmath>
#include <numeric>

#include "egoflow/sim/render.hpp"
#include "support/scene.hpp"

using namespace egoflow;
using namespace egoflow::sim;

namespace {

CameraModel<double> small_camera(double k1 = 0) { return testing::pinhole_camera(160, 120, 180, k1); }

Trajectory still(Pose p) {
  return Trajectory(
      [p](double) {
        return PathPoint{p.centre_w.x(), p.centre_w.y(), p.height_m(), p.yaw_rad};
      },
      Attitude::level, 1, [p](double) { return Eigen::Vector2d(p.roll_rad, p.pitch_rad); });
}

std::vector<std::uint8_t> render(const CameraModel<double>& cam, const Ground& g, const RenderOptions& ro, const Trajectory& t,
                                 double gain = 1, const std::vector<MovingObject>& objects = {}, std::uint64_t frame = 0) {
  std::vector<std::uint8_t> img(std::size_t(cam.width_px * cam.height_px));
  Renderer(cam, g, ro).render(t, 0.5, gain, objects, 3, frame, img.data());
  return img;
}

double mean_abs_diff(const std::vector<std::uint8_t>& a, const std::vector<std::uint8_t>& b, int w, int h, int shift_x,
                     int margin) {
  double s = 0;
  int n = 0;
  for (int y = margin; y < h - margin; ++y)
    for (int x = margin; x < w - margin; ++x) {
      s += std::abs(int(a[std::size_t(y * w + x)]) - int(b[std::size_t(y * w + x + shift_x)]));
      ++n;
    }
  return s / n;
}

}  // namespace

TEST_CASE("ground tiling: mirrored copies are reflections, repeated ones are periodic", "[sim][render]") {
  GroundOptions go;
  go.texel_m = 0.01;
  const Ground mirror(go);
  go.mirror = false;
  const Ground repeat(go);
  const double W = mirror.width_px() * 0.01, H = mirror.height_px() * 0.01;
  const Ground::Lod lod0 = mirror.lod(0.001);
  CHECK(lod0.level == 0);
  CHECK(lod0.blend == 0.0f);
  for (double x : {0.0123, 0.5, 3.3}) {
    CHECK(mirror.sample(x, 0.37, lod0) == Approx(mirror.sample(-x, 0.37, lod0)).margin(1e-5));
    CHECK(mirror.sample(W + x, 0.37, lod0) == Approx(mirror.sample(W - x, 0.37, lod0)).margin(1e-5));
    CHECK(repeat.sample(x + W, 0.37 - 2 * H, lod0) == Approx(repeat.sample(x, 0.37, lod0)).margin(1e-5));
  }
  // Coarser levels hold the mean: the texture averaged over a large footprint tends to mid-grey.
  const Ground::Lod far = mirror.lod(0.64);
  CHECK(far.level >= 5);
  CHECK(std::abs(mirror.sample(1.0, 1.0, far) - mirror.sample(2.5, 0.5, far)) < 0.1);
  CHECK_THROWS_WITH(Ground(GroundOptions{"/nonexistent.png"}), Catch::Contains("/nonexistent.png"));
}

TEST_CASE("every pixel shows the ground point its distorted ray meets", "[sim][render]") {
  const CameraModel<double> cam = small_camera(-0.2);
  GroundOptions go;
  go.texel_m = 0.004;
  const Ground g(go);
  RenderOptions ro;
  ro.supersample = 1;
  ro.exposure_s = 0;
  ro.noise_dn = 0;
  Pose p;
  p.centre_w = Eigen::Vector3d(0.3, -0.2, -1.1);
  p.roll_rad = 0.1;
  p.pitch_rad = -0.07;
  p.yaw_rad = 0.6;
  const auto img = render(cam, g, ro, still(p));
  const double depth = p.height_m() / p.world_R_cam()(2, 2);
  const Ground::Lod lod = g.lod(depth / cam.focal());
  for (const auto& px : {Eigen::Vector2i(0, 0), Eigen::Vector2i(159, 119), Eigen::Vector2i(80, 60), Eigen::Vector2i(13, 101)}) {
    const Eigen::Vector2d n = cam.undistort(px.cast<double>(), 30);
    const Eigen::Vector3d d = p.world_R_cam() * Eigen::Vector3d(n.x(), n.y(), 1);
    const Eigen::Vector3d X = p.centre_w + (p.height_m() / d.z()) * d;
    const double expected = 255.0 * g.sample(X.x(), X.y(), lod);
    CHECK(int(img[std::size_t(px.y() * cam.width_px + px.x())]) == Approx(expected).margin(0.51));
  }
}

TEST_CASE("a sideways move by k pixels' worth of ground shifts the image by k pixels", "[sim][render]") {
  const CameraModel<double> cam = small_camera();
  GroundOptions go;
  go.texel_m = 0.005;
  const Ground g(go);
  RenderOptions ro;
  ro.noise_dn = 0;
  ro.exposure_s = 0;
  Pose a;
  a.centre_w = Eigen::Vector3d(0, 0, -1);
  Pose b = a;
  b.centre_w.x() += 4 * 1.0 / cam.fx;  // 4 px at 1 m
  const auto ia = render(cam, g, ro, still(a)), ib = render(cam, g, ro, still(b));
  // b(x) shows what a showed at x + 4 (the ground moved left in the image).
  const double shifted = mean_abs_diff(ib, ia, cam.width_px, cam.height_px, 4, 6);
  const double unshifted = mean_abs_diff(ib, ia, cam.width_px, cam.height_px, 0, 6);
  INFO("shifted " << shifted << " unshifted " << unshifted);
  CHECK(shifted < 0.7);
  CHECK(unshifted > 10 * shifted);
}

TEST_CASE("image effects: noise, brightness, motion blur, moving objects", "[sim][render]") {
  const CameraModel<double> cam = small_camera();
  GroundOptions go;
  go.texel_m = 0.005;
  const Ground g(go);
  RenderOptions clean;
  clean.noise_dn = 0;
  clean.exposure_s = 0;
  Pose p;
  const auto base = render(cam, g, clean, still(p));
  SECTION("noise has the requested sigma and is reproducible per frame") {
    RenderOptions noisy = clean;
    noisy.noise_dn = 3;
    const auto n1 = render(cam, g, noisy, still(p)), n2 = render(cam, g, noisy, still(p)),
               n3 = render(cam, g, noisy, still(p), 1, {}, 1);
    CHECK(n1 == n2);
    CHECK(n1 != n3);
    double s = 0, s2 = 0;
    for (std::size_t i = 0; i < base.size(); ++i) {
      const double d = double(n1[i]) - double(base[i]);
      s += d;
      s2 += d * d;
    }
    const double N = double(base.size());
    // σ of the difference: noise plus the rounding of both images (1/12 each); ±5 % at this N.
    CHECK(std::sqrt(s2 / N - (s / N) * (s / N)) == Approx(std::sqrt(9.0 + 1.0 / 12)).epsilon(0.05));
    CHECK(std::abs(s / N) < 0.1);
  }
  SECTION("brightness gain") {
    const auto bright = render(cam, g, clean, still(p), 1.2);
    double ratio = 0;
    for (std::size_t i = 0; i < base.size(); ++i) ratio += double(bright[i]) / std::max(1.0, double(base[i]));
    CHECK(ratio / double(base.size()) == Approx(1.2).epsilon(0.02));
  }
  SECTION("motion blur smooths along the motion") {
    const Trajectory fast([](double t) { return PathPoint{2.0 * t, 0, 1, 0}; }, Attitude::level, 1);  // 2 m/s at 1 m
    RenderOptions blur = clean;
    blur.exposure_s = 0.01;  // 2 cm = 3.6 px of smear
    const auto sharp = render(cam, g, clean, fast), smeared = render(cam, g, blur, fast);
    auto energy = [&](const std::vector<std::uint8_t>& img, int dx, int dy) {
      double e = 0;
      for (int y = 2; y < cam.height_px - 2; ++y)
        for (int x = 2; x < cam.width_px - 2; ++x)
          e += std::pow(double(img[std::size_t((y + dy) * cam.width_px + x + dx)]) - img[std::size_t(y * cam.width_px + x)], 2);
      return e;
    };
    CHECK(energy(smeared, 1, 0) < 0.7 * energy(sharp, 1, 0));  // along the motion: smoothed
    CHECK(energy(smeared, 0, 1) / energy(sharp, 0, 1) > energy(smeared, 1, 0) / energy(sharp, 1, 0));  // across: less so
  }
  SECTION("a moving object covers its disc and nothing else") {
    MovingObject o;
    o.radius_m = 0.1;
    o.orbit_m = 0.3;
    o.angular_rate_rps = 0;
    o.phase_rad = 0;  // at (+0.3, 0) m: 0.3·fx = 54 px right of the centre
    const auto with = render(cam, g, clean, still(p), 1, {o});
    const auto where = Renderer::object_positions(still(p), 0.5, {o});
    CHECK(where.front().x() == Approx(0.3));
    int inside = 0, outside = 0, changed_inside = 0;
    for (int y = 0; y < cam.height_px; ++y)
      for (int x = 0; x < cam.width_px; ++x) {
        const double gx = (x - cam.cx) / cam.fx - 0.3, gy = (y - cam.cy) / cam.fy;
        const double r = std::hypot(gx, gy);
        const bool diff = with[std::size_t(y * cam.width_px + x)] != base[std::size_t(y * cam.width_px + x)];
        if (r < 0.09) {
          ++inside;
          changed_inside += diff;
        } else if (r > 0.11) {
          outside += diff;
        }
      }
    CHECK(outside == 0);
    CHECK(changed_inside > 0.9 * inside);
  }
}
