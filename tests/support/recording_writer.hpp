#pragma once
// Writes a small recording in the project's format from an analytic trajectory (2-px vectors in
// the raspivid layout, 200 Hz gyro, 10 Hz range, 50 Hz attitude, truth), for parser and
// end-to-end tests.
#include <sys/stat.h>

#include <cmath>
#include <cstdio>
#include <string>

#include "egoflow/recorded/recording.hpp"
#include "support/scene.hpp"

namespace egoflow::testing {

inline std::string make_temp_dir(const std::string& name) {
  std::string tmpl = "/tmp/egoflow_test_" + name + "_XXXXXX";
  char* d = mkdtemp(tmpl.data());
  return d ? std::string(d) : std::string();
}

inline void write_recording(const std::string& dir, const Trajectory& traj, double seconds, bool attitude = true) {
  const CameraModel<double> cam = test_camera();
  recorded::write_camera_yaml(dir + "/camera.yaml", cam);
  const int frames = int(std::round(seconds * 30)) + 1;
  std::vector<double> t(static_cast<std::size_t>(frames));
  for (int k = 0; k < frames; ++k) t[std::size_t(k)] = k / 30.0;
  recorded::write_frames_pts(dir + "/frames.pts", t);
  std::FILE* v = std::fopen((dir + "/vectors.bin").c_str(), "wb");
  FieldOptions fo;
  fo.quantum_px = 2;
  for (int k = 1; k < frames; ++k) {
    const auto f = render_field(traj, cam, t[std::size_t(k - 1)], t[std::size_t(k)], fo);
    for (int r = 0; r < 30; ++r) {
      for (int c = 0; c < 31; ++c) {
        std::uint8_t rec[4] = {0, 0, 0, 0};
        if (c < 30) {
          const auto& mv = f[std::size_t(r * 30 + c)];
          rec[0] =
              static_cast<std::uint8_t>(static_cast<std::int8_t>(std::lround(std::clamp(mv.displacement_px.x(), -64.0, 64.0))));
          rec[1] =
              static_cast<std::uint8_t>(static_cast<std::int8_t>(std::lround(std::clamp(mv.displacement_px.y(), -64.0, 64.0))));
          rec[2] = 0x10;
        }
        std::fwrite(rec, 1, 4, v);
      }
    }
  }
  std::fclose(v);
  std::FILE* g = std::fopen((dir + "/gyro.csv").c_str(), "wb");
  std::fprintf(g, "t_s,wx_rps,wy_rps,wz_rps\n");
  for (int i = -100; i <= int(seconds * 200) + 100; ++i) {
    const double tg = i * 0.005;
    const Eigen::Vector3d w = body_rate(traj, tg);
    std::fprintf(g, "%.6f,%.7f,%.7f,%.7f\n", tg, w.x(), w.y(), w.z());
  }
  std::fclose(g);
  std::FILE* r = std::fopen((dir + "/range.csv").c_str(), "wb");
  std::fprintf(r, "t_s,range_m\n");
  for (int i = -5; i <= int(seconds * 10) + 5; ++i) {
    const Pose p = traj(i * 0.1);
    std::fprintf(r, "%.6f,%.4f\n", i * 0.1, p.height() / (std::cos(p.roll) * std::cos(p.pitch)));
  }
  std::fclose(r);
  if (attitude) {
    std::FILE* a = std::fopen((dir + "/attitude.csv").c_str(), "wb");
    std::fprintf(a, "t_s,roll_rad,pitch_rad\n");
    for (int i = -25; i <= int(seconds * 50) + 25; ++i)
      std::fprintf(a, "%.6f,%.7f,%.7f\n", i * 0.02, traj(i * 0.02).roll, traj(i * 0.02).pitch);
    std::fclose(a);
  }
  std::FILE* tr = std::fopen((dir + "/truth.csv").c_str(), "wb");
  std::fprintf(tr, "t_s,x_m,y_m,height_m,roll_rad,pitch_rad,yaw_rad\n");
  for (double tk : t) {
    const Pose p = traj(tk);
    std::fprintf(tr, "%.6f,%.7f,%.7f,%.7f,%.9f,%.9f,%.9f\n", tk, p.centre_w.x(), p.centre_w.y(), p.height(), p.roll, p.pitch,
                 p.yaw);
  }
  std::fclose(tr);
}

}  // namespace egoflow::testing
