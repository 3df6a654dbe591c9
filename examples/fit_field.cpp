// Example 1 — fit one motion-vector field (core only).
//
// A field is a list of MotionVector: where a block is in the current frame (centre_px) and where
// its content was in the previous one (centre + displacement_px). fit_field_se2 finds the rigid
// motion prev_T_curr (rotation + translation, in pixels) that most vectors agree on (RANSAC), and
// tells you which vectors those were. Here: a camera that turned by 1° and moved (4, −2) px, with
// every seventh vector an outlier (a moving object, a wrong match).
#include <cmath>
#include <cstdio>
#include <egoflow/egoflow.hpp>
#include <vector>

int main() {
  using egoflow::MotionVector;
  const double angle = 1.0 * M_PI / 180, tx = 4.0, ty = -2.0;
  std::vector<MotionVector<double>> field;
  for (int row = 0; row < 30; ++row)
    for (int col = 0; col < 40; ++col) {
      MotionVector<double> mv;
      mv.centre_px = {16.0 * col + 8, 16.0 * row + 8};
      // Where the block's content was: prev_T_curr applied to the centre.
      const double x = mv.centre_px.x(), y = mv.centre_px.y();
      const Eigen::Vector2d prev(std::cos(angle) * x - std::sin(angle) * y + tx, std::sin(angle) * x + std::cos(angle) * y + ty);
      mv.displacement_px = prev - mv.centre_px;
      if ((row * 40 + col) % 7 == 0) mv.displacement_px += Eigen::Vector2d(15, 9);  // an outlier
      field.push_back(mv);
    }

  // The workspace is sized once; fitting does not allocate (call it every frame).
  egoflow::FieldFitWorkspace<double> ws(field.size());
  egoflow::RansacOptions ransac;  // defaults: 2-px inlier threshold, adaptive iteration count
  const egoflow::MotionFieldView<double> view(field.data(), field.size(), /*t_s=*/0.0);
  const auto fit = egoflow::fit_field_se2(view, ransac, ws);
  if (!fit.ok()) {  // no exceptions in the core: a status says what went wrong
    std::printf("fit failed: %s\n", egoflow::to_string(fit.status));
    return 1;
  }
  std::printf("rotation %.3f deg, translation (%.3f, %.3f) px\n", fit.model.angle() * 180 / M_PI, fit.model.translation().x(),
              fit.model.translation().y());
  std::printf("%zu of %zu vectors agree (residual RMS %.2g px) after %zu iterations\n", fit.num_inliers, field.size(),
              double(fit.residual_rms), fit.iterations);
  // ws.field_mask[i] flags field[i] as an inlier; the covariance is of (t_x, t_y, θ).
  std::printf("σ(t_x) = %.2g px, σ(θ) = %.2g rad\n", std::sqrt(fit.covariance(0, 0)), std::sqrt(fit.covariance(2, 2)));
  const bool right = std::abs(fit.model.angle() - angle) < 1e-6 && std::abs(fit.model.translation().x() - tx) < 1e-6;
  return right && ws.field_mask[0] == 0 && ws.field_mask[1] == 1 ? 0 : 1;
}
