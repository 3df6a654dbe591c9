// Example 2 — run the ego-motion estimator on a recording's vectors (core + recorded).
//
// A recording (docs/recording-format.md) holds the Pi encoder's motion vectors (vectors.bin, one
// raspivid -x block per frame), the frame times (frames.pts), the gyro (gyro.csv) and the range
// (range.csv). The estimator takes sensor samples in time order and one field per frame; each
// update gives the velocity over the last frame interval, in m/s, in the heading at the
// interval's middle, and the integrated pose. Usage: replay_vectors RECORDING_DIR
#include <cstdio>
#include <egoflow/core/pipeline/ego_motion.hpp>
#include <egoflow/recorded/recording.hpp>
#include <string>
#include <vector>

int main(int argc, char** argv) {
  if (argc != 2) return std::fprintf(stderr, "usage: %s RECORDING_DIR\n", argv[0]), 2;
  const std::string dir = argv[1];
  namespace rec = egoflow::recorded;
  try {
    egoflow::EgoMotionOptions opt;
    opt.camera = rec::read_camera_yaml(dir + "/camera.yaml");  // intrinsics, size, rate
    const std::vector<double> frame_t = rec::read_frames_pts(dir + "/frames.pts");
    const auto layout = egoflow::InlineVectorLayout::h264(opt.camera.width_px, opt.camera.height_px);
    rec::InlineVectorReader vectors(dir + "/vectors.bin", layout);  // frame 0 has no vectors
    rec::CsvReader gyro(dir + "/gyro.csv", rec::gyro_header()), range(dir + "/range.csv", rec::range_header());
    egoflow::EgoMotionEstimator<float> est(opt);  // float, as on the Pi; allocates here only

    std::vector<double> g(4), r(2);
    bool have_g = gyro.next(g), have_r = range.next(r);
    double x = 0, y = 0;
    std::size_t valid = 0;
    for (std::size_t k = 0; k < frame_t.size(); ++k) {
      const double t = frame_t[k];
      // Sensors first, up to the frame (the gyro a little past it: its samples must cover the interval).
      for (; have_g && g[0] <= t + 0.02; have_g = gyro.next(g)) est.add_gyro({g[0], Eigen::Vector3d(g[1], g[2], g[3])});
      for (; have_r && r[0] <= t; have_r = range.next(r)) est.add_range({r[0], r[1]});
      if (k == 0) {
        est.update_without_field(t, egoflow::Status::first_frame);
        continue;
      }
      const std::uint8_t* records = vectors.next();
      if (!records) break;
      const egoflow::EgoMotionEstimate e = est.update(egoflow::InlineVectorFieldView<float>(records, layout, t));
      if (!e.valid) continue;  // e.status says why (no range, intra frame, no consensus, ...)
      ++valid;
      x = e.x_m, y = e.y_m;
      if (k % 100 == 0)
        std::printf("t %6.2f s  v (%+.3f, %+.3f) m/s  yaw rate %+.3f rad/s  h %.2f m  quality %u\n", t, e.velocity_mps.x(),
                    e.velocity_mps.y(), e.yaw_rate_rps, e.height_m, unsigned(e.quality));
    }
    std::printf("%zu valid estimates of %zu frames, end position (%.2f, %.2f) m\n", valid, frame_t.size(), x, y);
    return valid > frame_t.size() / 2 ? 0 : 1;
  } catch (const rec::FormatError& err) {  // the backends throw; the message names file and line
    std::fprintf(stderr, "%s\n", err.what());
    return 1;
  }
}
