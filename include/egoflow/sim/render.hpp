#pragma once
// The simulator's camera: a pinhole camera with OpenCV's distortion looking at a flat textured
// ground, rendered with supersampling, mip-mapped texture filtering and motion blur.
#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "egoflow/core/geometry/camera.hpp"
#include "egoflow/sim/trajectory.hpp"

namespace egoflow::sim {

struct GroundOptions {
  std::string texture_path;  ///< an image file (any format OpenCV reads; used as grey); empty: procedural
  double texel_m = 0.002;    ///< ground size of one texture pixel
  bool mirror = true;        ///< mirrored tiling (seamless for any photo); false: plain repetition
  /// Not flat ground: a plane sloping by these angles along world x and y (the ground's z, down,
  /// is tan(slope_x)·x + tan(slope_y)·y; the texture is laid on its x, y).
  Eigen::Vector2d slope_rad = Eigen::Vector2d::Zero();
  double contrast = 1.0;   ///< around mid-grey
  std::uint64_t seed = 1;  ///< the procedural texture's
};

/// An unbounded ground plane covered by a texture, filtered for any viewing distance.
class Ground {
 public:
  explicit Ground(const GroundOptions& opt);  ///< throws std::runtime_error naming an unreadable image
  /// Mip levels and blend for texels of `footprint_m` on the ground.
  struct Lod {
    int level = 0;
    float blend = 0;  ///< weight of level + 1
  };
  Lod lod(double footprint_m) const noexcept;
  /// Texture value (0–1) at ground point (x, y), trilinear.
  float sample(double x_m, double y_m, const Lod& lod) const noexcept;
  /// Where the ray from centre c along d meets the ground: its parameter k (c + k·d), or a
  /// negative value when it does not (the horizon, or the ground behind the camera).
  double intersect(const Eigen::Vector3d& c, const Eigen::Vector3d& d) const noexcept;
  int width_px() const noexcept { return levels_.front().w; }
  int height_px() const noexcept { return levels_.front().h; }
  double texel_m() const noexcept { return opt_.texel_m; }

 private:
  struct Level {
    int w = 0, h = 0;
    std::vector<float> v;
  };
  float bilinear(const Level& l, double u, double v) const noexcept;
  int wrap(int i, int n) const noexcept;
  GroundOptions opt_;
  Eigen::Vector2d slope_tan_;  ///< tan of the slope: intersect() runs per ray
  std::vector<Level> levels_;
};

/// A disc on the ground that moves on its own (a person, an animal, a shadow): it follows the
/// vehicle's ground point at `orbit_m`, circling it, so it stays in view and never moves with the ground.
struct MovingObject {
  double radius_m = 0.15;
  double orbit_m = 0.3;
  double angular_rate_rps = 1.0;
  double phase_rad = 0;
};

struct RenderOptions {
  int supersample = 2;        ///< n×n samples per pixel
  double exposure_s = 0.004;  ///< the samples are spread over the exposure (motion blur); 0: none
  double noise_dn = 1.0;      ///< Gaussian image noise, σ in grey levels
  /// Rolling shutter: rows are exposed one after another over this time (0: a global shutter);
  /// the frame's time is its middle row's. bottom_up: the last row first.
  double readout_s = 0;
  bool bottom_up = false;
};

class Renderer {
 public:
  Renderer(const CameraModel<double>& cam, const Ground& ground, const RenderOptions& opt);
  /// Renders the frame exposed around t_s (centre of the exposure) into `out` (width × height
  /// bytes, no padding). `gain` scales the brightness; `object_centres_w` are the objects'
  /// ground positions at t_s. Noise is drawn from (seed, frame), so frames are reproducible.
  void render(const Trajectory& traj, double t_s, double gain, const std::vector<MovingObject>& objects, std::uint64_t seed,
              std::uint64_t frame, std::uint8_t* out) const;
  /// The ground point of every object at t_s.
  static std::vector<Eigen::Vector2d> object_positions(const Trajectory& traj, double t_s,
                                                       const std::vector<MovingObject>& objects);

 private:
  CameraModel<double> cam_;
  const Ground& ground_;
  RenderOptions opt_;
  std::vector<float> rays_;  ///< undistorted normalised (x, y) of every subsample
};

}  // namespace egoflow::sim
