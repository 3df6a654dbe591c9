#include "egoflow/runtime/estimate_csv.hpp"

#include <algorithm>
#include <cmath>

namespace egoflow::runtime {

const char* estimate_header() noexcept {
  return "t_s,vx_mps,vy_mps,vz_mps,yaw_rate_rps,x_m,y_m,yaw_rad,height_m,quality,inliers,status,valid,"
         "vectors,flags,sigma_vx_mps,sigma_vy_mps,vision_yaw_rate_rps,gyro_yaw_rate_rps,roll_rad,pitch_rad,"
         "residual_rms_px,gyro_bias_x_rps,gyro_bias_y_rps,gyro_bias_z_rps,ground_tilt_x_rad,ground_tilt_y_rad,"
         "encoder_sigma_px,outlier_share,sigma_yaw_rad\n";
}

void write_estimate_header(std::FILE* f) { std::fputs(estimate_header(), f); }

std::size_t format_estimate_row(char* buf, std::size_t size, const EgoMotionEstimate& e) noexcept {
  const int n = std::snprintf(
      buf, size,
      "%.6f,%.6f,%.6f,%.6f,%.7f,%.5f,%.5f,%.6f,%.4f,%u,%zu,%s,%d,%zu,%u,%.6f,%.6f,%.7f,%.7f,%.6f,%.6f,%.3f,%.6f,%.6f,%.6f,%.6f,%."
      "6f,%.4f,%.4f,%.6f\n",
      e.t_s, e.velocity_mps.x(), e.velocity_mps.y(), e.vz_mps, e.yaw_rate_rps, e.x_m, e.y_m, e.yaw_rad, e.height_m,
      unsigned(e.quality), e.inliers, to_string(e.status), e.valid ? 1 : 0, e.vectors, unsigned(e.flags),
      std::sqrt(std::max(0.0, e.velocity_cov(0, 0))), std::sqrt(std::max(0.0, e.velocity_cov(1, 1))), e.vision_yaw_rate_rps,
      e.gyro_yaw_rate_rps, e.roll_rad, e.pitch_rad, e.residual_rms_px, e.gyro_bias_rps.x(), e.gyro_bias_rps.y(),
      e.gyro_bias_rps.z(), e.ground_tilt_rad.x(), e.ground_tilt_rad.y(), e.encoder_sigma_px, e.outlier_share, e.yaw_sigma_rad);
  return n < 0 ? 0 : std::min(std::size_t(n), size ? size - 1 : 0);
}

void write_estimate_row(std::FILE* f, const EgoMotionEstimate& e) {
  char buf[512];
  const std::size_t n = format_estimate_row(buf, sizeof buf, e);
  std::fwrite(buf, 1, n, f);
}

}  // namespace egoflow::runtime
