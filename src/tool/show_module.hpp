#pragma once
// What the picture module (egoflow_show_plugin.so, OpenCV) gives the tool.
#include <string>

namespace egoflow::tool {
struct ShowOptions {
  std::string dir;
  std::string source = "vectors";  ///< vectors, h264 or frames, as for replay
  long frame = -1;                 ///< ≥ 1: draw this frame (its pair with the one before) to `png`
  std::string png;
  std::string video;         ///< draw every frame pair into this video (.mp4, .avi, .mkv)
  double arrow_scale = 1.0;  ///< vectors drawn this many times their length
  int width_px = 0;          ///< resize the picture to this width (0: the camera's)
};
struct ShowModule {
  /// Returns the number of pictures drawn; throws std::runtime_error / FormatError on bad input.
  std::size_t (*show)(const ShowOptions&);
};
}  // namespace egoflow::tool
