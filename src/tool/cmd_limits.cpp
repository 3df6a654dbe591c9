// egoflow limits --fps F --height H [...]: the detectable velocity range against height (the
// paper's Fig. 3). A ground displacement d between frames moves the image by f·d/h pixels, so a
// source that measures displacements up to D px with a resolution of q px sees speeds from
// (q/2)·h·F/f (half a quantum is where a rounded vector first leaves zero) to D·h·F/f.
#include <cstdio>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "commands.hpp"
#include "egoflow/recorded/recording.hpp"
#include "plotting.hpp"

namespace egoflow::tool {

namespace {
struct SourceLimits {
  const char* name;
  double max_px, quantum_px;
};
constexpr SourceLimits kSources[] = {
    {"Pi encoder vectors (2 px, +-64 px)", 64.0, 2.0},
    {"H.264 quarter-pel vectors (+-64 px search)", 64.0, 0.25},
    // Sub-pixel matching has no quantum; its noise (~0.1 px on textured ground, bench_matcher)
    // plays the part of half a quantum.
    {"egoflow block matching (~0.1 px, +-64 px)", 64.0, 0.2},
};
}  // namespace

void add_limits(CLI::App& app) {
  auto* cmd = app.add_subcommand("limits", "Minimum and maximum detectable velocity against height");
  struct Args {
    double fps = 30, focal = 0;
    std::vector<double> heights;
    std::string camera, plot;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("--fps", a->fps, "Frame rate (Hz)")->check(CLI::PositiveNumber);
  cmd->add_option("--height", a->heights, "Height(s) in metres (default 0.3 0.5 1 1.5 2 3 4 5)")->check(CLI::PositiveNumber);
  cmd->add_option("--focal-px", a->focal, "Focal length in pixels (default: from --camera, else 530)")
      ->check(CLI::PositiveNumber);
  cmd->add_option("--camera", a->camera, "camera.yaml to take the focal length (and fps) from");
  cmd->add_option("--plot", a->plot, "Also draw the curves (0.3 to 5 m) to this PNG (needs python3-matplotlib)");
  cmd->callback([a]() {
    double f = a->focal, fps = a->fps;
    if (!a->camera.empty()) {
      const auto cam = recorded::read_camera_yaml(a->camera);
      if (f <= 0) f = cam.focal();
      if (cam.fps > 0) fps = cam.fps;
    }
    if (f <= 0) f = 530.0;
    std::vector<double> hs = a->heights;
    if (hs.empty()) hs = {0.3, 0.5, 1.0, 1.5, 2.0, 3.0, 4.0, 5.0};
    std::printf("focal %.1f px, %.1f fps: v = displacement_px * height * fps / focal\n\n", f, fps);
    std::printf("| height (m) |");
    for (const auto& s : kSources) std::printf(" %s min / max (m/s) |", s.name);
    std::printf("\n|---:|");
    for (std::size_t i = 0; i < sizeof(kSources) / sizeof(kSources[0]); ++i) std::printf("---:|");
    std::printf("\n");
    for (double h : hs) {
      std::printf("| %.2f |", h);
      for (const auto& s : kSources) std::printf(" %.4f / %.2f |", 0.5 * s.quantum_px * h * fps / f, s.max_px * h * fps / f);
      std::printf("\n");
    }
    if (a->plot.empty()) return;
    const std::string csv = a->plot + ".csv";
    std::unique_ptr<std::FILE, int (*)(std::FILE*)> out(std::fopen(csv.c_str(), "wb"), &std::fclose);
    if (!out) throw std::runtime_error(csv + ": cannot create");
    std::fprintf(out.get(), "height_m");
    for (const auto& s : kSources) std::fprintf(out.get(), ",\"%s min\",\"%s max\"", s.name, s.name);
    std::fprintf(out.get(), "\n");
    for (int i = 0; i <= 94; ++i) {
      const double h = 0.3 + 0.05 * i;
      std::fprintf(out.get(), "%.3f", h);
      for (const auto& s : kSources)
        std::fprintf(out.get(), ",%.6f,%.6f", 0.5 * s.quantum_px * h * fps / f, s.max_px * h * fps / f);
      std::fprintf(out.get(), "\n");
    }
    out.reset();
    char title[128];
    std::snprintf(title, sizeof title, "focal %.0f px, %.0f fps", f, fps);
    run_plot_script("limits_plot.py", {csv, a->plot, "--title", title});
    std::printf("\nplot written to %s\n", a->plot.c_str());
  });
}

}  // namespace egoflow::tool
