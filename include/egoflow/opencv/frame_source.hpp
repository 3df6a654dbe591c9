#pragma once
// Grey frames for the block matcher: from a video file or stream (cv::VideoCapture through
// OpenCV's FFmpeg backend) or from an image sequence (a printf pattern such as frame_%05d.png, or a
// directory of images taken in name order). V4L2 cameras are egoflow::v4l2::Capture.
#include <memory>
#include <opencv2/core.hpp>
#include <stdexcept>
#include <string>
#include <vector>

#include "egoflow/opencv/block_matcher.hpp"
#include "egoflow/runtime/registry.hpp"

namespace egoflow::opencv {

/// A source could not be opened, or delivered something that is not a frame; the message names it.
class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

class FrameSource {
 public:
  virtual ~FrameSource() = default;
  /// The next frame as 8-bit grey (the Mat is reused between calls) and its time; false at the end.
  virtual bool next(cv::Mat& grey, double& t_s) = 0;
  /// What the source reads, for messages.
  virtual std::string name() const = 0;
};

struct FrameSourceOptions {
  /// Frame times by index (e.g. frames.pts); empty: the file's timestamps, or index / fps.
  std::vector<double> frame_times_s;
  double fps = 30.0;  ///< image sequences without frame times
};

/// A video file or stream URL through cv::VideoCapture (CAP_FFMPEG). Throws Error if it cannot be
/// opened.
std::unique_ptr<FrameSource> open_video(const std::string& path, const FrameSourceOptions& opt = {});
/// Images named by a printf pattern ("dir/frame_%05d.png", from index 0 or 1) or every image of a
/// directory (.png .jpg .jpeg .bmp .pgm .tif .tiff) in name order. Throws Error if none exist, and
/// from next() for an image that cannot be read or differs in size from the first.
std::unique_ptr<FrameSource> open_image_sequence(const std::string& pattern_or_dir, const FrameSourceOptions& opt = {});

/// Adds `frames[:FILE]`, `i420[:FILE]` and `rpicam-yuv:FRAMES:PTS` to the registry's motion sources: the video decoded
/// (OpenContext's frame times as the clock), each field computed with a BlockMatcher of these options.
void add_sources(runtime::SourceRegistry& registry, const BlockMatcherOptions& opt);
/// The same with the default BlockMatcherOptions (for runtime::registry_with).
void add_sources(runtime::SourceRegistry& registry);
/// `rpicam-yuv:FRAMES:PTS` (rpicam-vid's raw I420 frames and --save-pts times) and `i420[:FILE]`
/// (a recording's frames.i420) alone; add_sources adds them too (src/backends/opencv/i420_source.cpp).
void add_i420_sources(runtime::SourceRegistry& registry, const BlockMatcherOptions& opt);

}  // namespace egoflow::opencv
