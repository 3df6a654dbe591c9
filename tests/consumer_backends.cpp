// A consumer of two compiled components (recorded, opencv) through the package's targets: their
// libraries, include paths and dependencies come with the targets.
#include <cstdio>
#include <egoflow/opencv/block_matcher.hpp>
#include <egoflow/recorded/recording.hpp>

int main() {
  egoflow::opencv::BlockMatcher matcher;
  if (matcher.configure(64, 48) != egoflow::Status::ok || matcher.blocks() != 12) return 1;
  try {
    egoflow::recorded::read_camera_yaml("/nonexistent/camera.yaml");
  } catch (const egoflow::recorded::FormatError& e) {
    std::printf("recorded: %s\nopencv: %d×%d blocks\n", e.what(), matcher.cols(), matcher.rows());
    return 0;
  }
  return 1;
}
