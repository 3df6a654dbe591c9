// Rectification (pipeline/rectification.hpp) and the clustered covariance
// (robust/clustered_covariance.hpp) on their own. Fields are made by projecting flat ground
// through a known camera: a pure rotation rectifies to no motion at all, a translation under a
// tilted, distorted camera to one uniform shift f·d/h; the raw-pixel Jacobian matches finite
// differences. The clustered covariance matches the scatter of a least-squares fit whose errors are
// shared within image tiles — twenty times what independent errors would say.
#include <catch2/catch.hpp>
#include <cmath>
#include <random>
#include <vector>

#include "egoflow/core/field/motion_field.hpp"
#include "egoflow/core/geometry/rotation.hpp"
#include "egoflow/core/pipeline/rectification.hpp"

using namespace egoflow;

namespace {
CameraModel<double> camera(bool distorted) {
  CameraModel<double> c;
  c.width_px = 640, c.height_px = 480;
  c.fx = 600, c.fy = 604, c.cx = 319.5, c.cy = 239.5;
  if (distorted) c.k1 = -0.12, c.k2 = 0.03, c.p1 = 1e-3;
  return c;
}

// Ray (z = 1) of a pixel, through the distortion.
Eigen::Vector3d ray(const CameraModel<double>& cam, const Eigen::Vector2d& px) {
  const Eigen::Vector2d n = cam.undistort(px, 30);
  return {n.x(), n.y(), 1.0};
}
Eigen::Vector2d pixel(const CameraModel<double>& cam, const Eigen::Vector3d& r) {
  return cam.project(Eigen::Vector2d(r.x() / r.z(), r.y() / r.z()));
}

// A 16-px grid of blocks whose previous position is where(centre).
template <class S, class Where>
std::vector<MotionVector<S>> make_field(const Where& where) {
  std::vector<MotionVector<S>> v;
  for (int r = 0; r < 30; ++r)
    for (int c = 0; c < 40; ++c) {
      MotionVector<S> mv;
      const Eigen::Vector2d centre(16 * c + 7.5, 16 * r + 7.5);
      mv.centre_px = centre.cast<S>();
      mv.displacement_px = (where(centre) - centre).template cast<S>();
      v.push_back(mv);
    }
  return v;
}
}  // namespace

TEMPLATE_TEST_CASE("A pure rotation rectifies to no motion", "[rectification]", float, double) {
  using S = TestType;
  const CameraModel<double> cam = camera(true);
  const Eigen::Matrix3d prev_R_cur = so3_exp(Eigen::Vector3d(0.02, -0.015, 0.03)).toRotationMatrix();
  // x_prev = prev_R_cur · x_cur: the content of a current pixel was at the rotated ray's pixel.
  const auto field = make_field<S>([&](const Eigen::Vector2d& c) { return pixel(cam, prev_R_cur * ray(cam, c)); });
  RectifiedField<S> rf(cam.cast<S>(), field.size(), TileGrid(128, 640, 480), false);
  const Eigen::Matrix3d level_R_cam = rotation_from_rpy(0.05, -0.08, 0.0);
  REQUIRE(rf.rectify(MotionFieldView<S>(field.data(), field.size(), 0.0), level_R_cam, prev_R_cur, S(1), false) == Status::ok);
  REQUIRE(rf.size() == field.size());
  const double tol = std::is_same<S, float>::value ? 2e-2 : 1e-6;  // px; float: 24-bit positions of ~±600 px
  double worst = 0;
  for (std::size_t k = 0; k < rf.size(); ++k)
    worst = std::max({worst, std::abs(double(rf.dst_x[k] - rf.src_x[k])), std::abs(double(rf.dst_y[k] - rf.src_y[k]))});
  CHECK(worst < tol);
  // Without the gyro's rotation the same field moves by f·angle: several px.
  RectifiedField<S> raw(cam.cast<S>(), field.size(), TileGrid(128, 640, 480), false);
  REQUIRE(raw.rectify(MotionFieldView<S>(field.data(), field.size(), 0.0), level_R_cam, Eigen::Matrix3d::Identity(), S(1),
                      false) == Status::ok);
  CHECK(std::abs(double(raw.dst_x[0] - raw.src_x[0])) > 5.0);
}

TEMPLATE_TEST_CASE("A translation under a tilted, distorted camera rectifies to a uniform f·d/h", "[rectification]", float,
                   double) {
  using S = TestType;
  const CameraModel<double> cam = camera(true);
  const Eigen::Matrix3d level_R_cam = rotation_from_rpy(0.1, -0.06, 0.0);  // level → no yaw
  const double h = 1.5;                                                    // m, ground at level z = h
  const Eigen::Vector3d d(0.04, -0.025, 0.0);                              // current − previous position, level frame
  // The ground point seen at a current pixel, and where the previous camera (at −d) saw it.
  const auto field = make_field<S>([&](const Eigen::Vector2d& c) {
    const Eigen::Vector3d l = level_R_cam * ray(cam, c);
    const Eigen::Vector3d X = l * (h / l.z());
    return pixel(cam, level_R_cam.transpose() * (X + d));
  });
  RectifiedField<S> rf(cam.cast<S>(), field.size(), TileGrid(128, 640, 480), true);
  REQUIRE(rf.rectify(MotionFieldView<S>(field.data(), field.size(), 0.0), level_R_cam, Eigen::Matrix3d::Identity(), S(1), true) ==
          Status::ok);
  const double f = cam.focal(), tol = std::is_same<S, float>::value ? 2e-2 : 1e-6;
  double worst = 0;
  for (std::size_t k = 0; k < rf.size(); ++k) {
    worst = std::max(worst, std::abs(double(rf.dst_x[k] - rf.src_x[k]) - f * d.x() / h));
    worst = std::max(worst, std::abs(double(rf.dst_y[k] - rf.src_y[k]) - f * d.y() / h));
  }
  CHECK(worst < tol);
  // Tiles of 128 px: the last block (632, 472) is in the last tile of a 5 × 4 grid.
  CHECK(rf.tile[rf.size() - 1] == 19);
  CHECK(rf.tile[0] == 0);

  if (std::is_same<S, double>::value) {
    // d dst / d (raw previous pixel) against central differences.
    const std::size_t k = 517;
    const MotionVector<S> base = field[k];
    for (int axis = 0; axis < 2; ++axis) {
      const double step = 1e-3;
      double out[2][2];
      for (int sgn = 0; sgn < 2; ++sgn) {
        MotionVector<S> mv = base;
        mv.displacement_px[axis] += S(sgn ? step : -step);
        RectifiedField<S> one(cam.cast<S>(), 1, TileGrid(128, 640, 480), true);
        REQUIRE(one.rectify(MotionFieldView<S>(&mv, 1, 0.0), level_R_cam, Eigen::Matrix3d::Identity(), S(1), true) == Status::ok);
        out[sgn][0] = double(one.dst_x[0]), out[sgn][1] = double(one.dst_y[0]);
      }
      const S* j = rf.jacobian_of(k);
      CHECK(double(j[axis]) == Approx((out[1][0] - out[0][0]) / (2 * step)).epsilon(1e-6));
      CHECK(double(j[2 + axis]) == Approx((out[1][1] - out[0][1]) / (2 * step)).epsilon(1e-6));
    }
  }
}

TEST_CASE("Rectification skips invalid and zero-weight vectors and refuses non-finite ones", "[rectification]") {
  const CameraModel<double> cam = camera(false);
  std::vector<MotionVector<double>> v(4);
  for (int i = 0; i < 4; ++i) v[i].centre_px = Eigen::Vector2d(100 + 16 * i, 200);
  v[1].valid = false;
  v[2].weight = 0;
  RectifiedField<double> rf(cam, 4, TileGrid(128, 640, 480), false);
  REQUIRE(rf.rectify(MotionFieldView<double>(v.data(), 4, 0.0), Eigen::Matrix3d::Identity(), Eigen::Matrix3d::Identity(), 1.0,
                     false) == Status::ok);
  REQUIRE(rf.size() == 2);
  CHECK(rf.field_index[0] == 0);
  CHECK(rf.field_index[1] == 3);
  v[3].displacement_px.x() = std::nan("");
  CHECK(rf.rectify(MotionFieldView<double>(v.data(), 4, 0.0), Eigen::Matrix3d::Identity(), Eigen::Matrix3d::Identity(), 1.0,
                   false) == Status::non_finite_input);
  RectifiedField<double> small(cam, 3, TileGrid(128, 640, 480), false);
  CHECK(small.rectify(MotionFieldView<double>(v.data(), 4, 0.0), Eigen::Matrix3d::Identity(), Eigen::Matrix3d::Identity(), 1.0,
                      false) == Status::workspace_too_small);
  // A ray at the horizon is not ground: a camera pitched 90° sees the image's upper half above it.
  std::vector<MotionVector<double>> sky(1);
  sky[0].centre_px = Eigen::Vector2d(320, 20);
  RectifiedField<double> rs(cam, 1, TileGrid(128, 640, 480), false);
  REQUIRE(rs.rectify(MotionFieldView<double>(sky.data(), 1, 0.0), rot_x(kPi / 2), Eigen::Matrix3d::Identity(), 1.0, false) ==
          Status::ok);
  CHECK(rs.size() == 0);
}

namespace {
// 40 × 30 blocks of 16 px, level coordinates centred on the image: tiles of 128 px → 5 × 4 tiles,
// 64 blocks each but 48 in the last row.
struct Grid {
  std::vector<double> sx, sy;
  std::vector<std::size_t> tile;
};
Grid grid(const TileGrid& tiles) {
  Grid g;
  for (int r = 0; r < 30; ++r)
    for (int c = 0; c < 40; ++c) {
      g.sx.push_back(16 * c + 8 - 320.0);
      g.sy.push_back(16 * r + 8 - 240.0);
      g.tile.push_back(tiles.tile_of(16 * c + 8, 16 * r + 8));
    }
  return g;
}
}  // namespace

TEST_CASE("The clustered covariance matches the scatter of a fit whose errors are shared within tiles",
          "[clustered_covariance]") {
  const TileGrid tiles(128, 640, 480);
  REQUIRE(tiles.count() == 20);
  const Grid g = grid(tiles);
  const std::size_t n = g.sx.size();
  ClusteredCovariance cov(tiles);
  std::mt19937_64 rng(6);
  std::normal_distribution<double> z(0, 1);
  const double sd_tile = 0.2, sd_one = 0.3;  // px: an error shared by a tile's blocks, and each block's own
  // Least squares of (t_x, t_y, θ) at θ = 0, s = 1: J_i = [I | (−s_y, s_x)].
  Eigen::Matrix3d A = Eigen::Matrix3d::Zero();
  for (std::size_t i = 0; i < n; ++i) {
    Eigen::Matrix<double, 2, 3> J;
    J << 1, 0, -g.sy[i], 0, 1, g.sx[i];
    A += J.transpose() * J;
  }
  const Eigen::Matrix3d Ai = A.inverse();
  const int trials = 400;
  Eigen::Vector3d sum2 = Eigen::Vector3d::Zero(), mean_cov = Eigen::Vector3d::Zero();
  std::vector<double> rx(n), ry(n);
  for (int t = 0; t < trials; ++t) {
    double shared[20][2];
    for (auto& s : shared)
      for (double& v : s) v = z(rng) * sd_tile;
    Eigen::Vector3d gsum = Eigen::Vector3d::Zero();
    for (std::size_t i = 0; i < n; ++i) {
      // An error shared by the tile, and the block's own.
      rx[i] = shared[g.tile[i]][0] + sd_one * z(rng);
      ry[i] = shared[g.tile[i]][1] + sd_one * z(rng);
      gsum += Eigen::Vector3d(rx[i], ry[i], -g.sy[i] * rx[i] + g.sx[i] * ry[i]);
    }
    const Eigen::Vector3d beta = Ai * gsum;  // the fit
    sum2 += beta.cwiseProduct(beta);
    const Eigen::Matrix3d C = cov(n, 0.0, 0.0, false, 0.0, [&](std::size_t i) {
      ClusterDatum d;
      d.sx = g.sx[i], d.sy = g.sy[i], d.w = 1, d.tile = g.tile[i];
      d.rx = rx[i] - (beta(0) - beta(2) * g.sy[i]);  // residuals of the fit, as the estimator gives them
      d.ry = ry[i] - (beta(1) + beta(2) * g.sx[i]);
      return d;
    });
    mean_cov += C.diagonal() / trials;
  }
  const Eigen::Vector3d scatter = sum2 / trials;
  for (int p = 0; p < 3; ++p) CHECK(mean_cov(p) / scatter(p) == Approx(1.0).margin(0.25));
  // What independent errors would say (σ²·A⁻¹) is far below: the tiles' shared error dominates.
  const double iid = (sd_tile * sd_tile + sd_one * sd_one) * Ai(0, 0);
  CHECK(scatter(0) > 10 * iid);
}

TEST_CASE("The clustered covariance counts a rounding error shared by each tile where residuals are zero",
          "[clustered_covariance]") {
  const TileGrid tiles(128, 640, 480);
  const Grid g = grid(tiles);
  ClusteredCovariance cov(tiles);
  const double sd = 0.5;
  const Eigen::Matrix3d C = cov(g.sx.size(), 0.0, 0.0, true, sd, [&](std::size_t i) {
    ClusterDatum d;
    d.sx = g.sx[i], d.sy = g.sy[i], d.w = 1, d.tile = g.tile[i];
    d.j[0] = d.j[3] = 1;  // raw pixels are level pixels
    return d;
  });
  // t_x: each tile's n_t blocks share one error sd: sd²·Σ n_t²/N²·C/(C−1) (the grid is centred: A is diagonal).
  const double n = double(g.sx.size()), sum_nt2 = 15 * 64.0 * 64.0 + 5 * 48.0 * 48.0;
  const double expected = sd * sd * sum_nt2 / (n * n) * 20.0 / 19.0;
  CHECK(C(0, 0) == Approx(expected).epsilon(1e-9));
  CHECK(C(1, 1) == Approx(expected).epsilon(1e-9));
  // Fewer than 4 tiles with data: unknown (zero).
  const Eigen::Matrix3d few = cov(3, 0.0, 0.0, true, sd, [&](std::size_t i) {
    ClusterDatum d;
    d.sx = g.sx[i], d.sy = g.sy[i], d.w = 1, d.tile = g.tile[i];
    return d;
  });
  CHECK(few.isZero());
}
