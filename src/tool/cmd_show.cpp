// egoflow show DIR [--frame N | --video out.mp4] [--source vectors|h264|frames]
#include <cstdio>
#include <memory>

#include "commands.hpp"
#include "modules.hpp"
#include "show_module.hpp"

namespace egoflow::tool {

void add_show(CLI::App& app) {
  auto* cmd = app.add_subcommand(
      "show", "Draw the motion-vector field, the fit's inliers and outliers and the fitted motion on the frames");
  auto o = std::make_shared<ShowOptions>();
  cmd->add_option("dir", o->dir, "Recording directory")->required();
  auto* frame = cmd->add_option("--frame", o->frame, "Draw this frame's field (N >= 1: the pair N-1 -> N) into a PNG");
  auto* video = cmd->add_option("--video", o->video, "Draw every frame pair into this video (.mp4, .avi)");
  frame->excludes(video);
  cmd->add_option("--output,-o", o->png, "PNG for --frame (default show_<N>.png)");
  cmd->add_option("--source", o->source, "Motion source, as for replay")
      ->check(CLI::IsMember({"vectors", "h264", "frames"}))
      ->capture_default_str();
  cmd->add_option("--arrow-scale", o->arrow_scale, "Draw vectors this many times their length")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  cmd->add_option("--width", o->width_px, "Resize the picture to this width in pixels")->check(CLI::PositiveNumber);
  cmd->callback([o]() {
    if (o->frame < 0 && o->video.empty()) throw CLI::ValidationError("show", "give --frame N or --video OUT");
    ShowOptions opt = *o;
    if (opt.frame >= 0 && opt.png.empty()) opt.png = "show_" + std::to_string(opt.frame) + ".png";
    const std::size_t n = module<ShowModule>("show", "egoflow show")->show(opt);
    if (opt.frame >= 0)
      std::printf("frame %ld drawn to %s\n", opt.frame, opt.png.c_str());
    else
      std::printf("%zu frame pairs drawn to %s\n", n, opt.video.c_str());
  });
}

}  // namespace egoflow::tool
