// `frames[:FILE]`: a video decoded to frames, the field from BlockMatcher (without FILE the
// recording's video.h264, with its frames.pts as the clock).
#include "egoflow/opencv/frame_source.hpp"
#include "egoflow/recorded/recording.hpp"

namespace egoflow::opencv {

namespace {
class FramesReplaySource final : public runtime::MotionSource {
 public:
  FramesReplaySource(const std::string& path, const CameraModel<double>& cam, const std::vector<double>& times,
                     const BlockMatcherOptions& opt)
      : matcher_(opt), path_(path) {
    FrameSourceOptions fo;
    fo.frame_times_s = times;
    video_ = open_video(path, fo);
    if (matcher_.configure(cam.width_px, cam.height_px) != Status::ok)
      throw recorded::FormatError(path + ": the camera's image size " + std::to_string(cam.width_px) + "x" +
                                  std::to_string(cam.height_px) + " is too small for block matching");
    vectors_.resize(matcher_.blocks());
    cam_w_ = cam.width_px;
    cam_h_ = cam.height_px;
  }
  bool next(runtime::MotionFrame& out) override {
    double t = 0;
    if (!video_->next(grey_, t)) return false;
    if (grey_.cols != cam_w_ || grey_.rows != cam_h_)
      throw recorded::FormatError(path_ + ": frame " + std::to_string(index_) + " is " + std::to_string(grey_.cols) + "x" +
                                  std::to_string(grey_.rows) + ", camera.yaml says " + std::to_string(cam_w_) + "x" +
                                  std::to_string(cam_h_));
    ++index_;
    out = runtime::MotionFrame{};
    out.t_s = t;
    const Status s = matcher_.push(view(grey_), Span<MotionVector<float>>(vectors_));
    if (s != Status::ok) {
      out.no_field_reason = s;
    } else {
      out.vectors = vectors_.data();
      out.count = vectors_.size();
    }
    return true;
  }

 private:
  BlockMatcher matcher_;
  std::string path_;
  std::unique_ptr<FrameSource> video_;
  cv::Mat grey_;
  std::vector<MotionVector<float>> vectors_;
  int cam_w_ = 0, cam_h_ = 0;
  std::size_t index_ = 0;
};
}  // namespace

void add_sources(runtime::SourceRegistry& reg, const BlockMatcherOptions& opt) {
  add_i420_sources(reg, opt);
  reg.motion.add("frames", "frames[:FILE]", [opt](const std::string& file, const runtime::OpenContext& ctx, const auto&) {
    if (!ctx.camera) throw runtime::SourceError("motion source 'frames:" + file + "': no camera model");
    const std::string path = file.empty() ? runtime::recording_file(ctx, "frames", "video.h264") : file;
    return std::unique_ptr<runtime::MotionSource>(new FramesReplaySource(path, *ctx.camera, ctx.frame_times_s, opt));
  });
}

void add_sources(runtime::SourceRegistry& reg) { add_sources(reg, BlockMatcherOptions{}); }

}  // namespace egoflow::opencv
