// `egoflow replay DIR --source frames`: video.h264 decoded to frames, the field from BlockMatcher.
#include "egoflow/opencv/frame_source.hpp"

namespace egoflow::opencv {

namespace {
class FramesReplaySource final : public runtime::MotionSource {
 public:
  FramesReplaySource(const std::string& dir, const CameraModel<double>& cam, const std::vector<double>& times,
                     const BlockMatcherOptions& opt)
      : matcher_(opt), dir_(dir) {
    FrameSourceOptions fo;
    fo.frame_times_s = times;
    video_ = open_video(dir + "/video.h264", fo);
    if (matcher_.configure(cam.width_px, cam.height_px) != Status::ok)
      throw recorded::FormatError(dir + "/camera.yaml: image size " + std::to_string(cam.width_px) + "x" +
                                  std::to_string(cam.height_px) + " is too small for block matching");
    vectors_.resize(matcher_.blocks());
    cam_w_ = cam.width_px;
    cam_h_ = cam.height_px;
  }
  bool next(runtime::MotionFrame& out) override {
    double t = 0;
    if (!video_->next(grey_, t)) return false;
    if (grey_.cols != cam_w_ || grey_.rows != cam_h_)
      throw recorded::FormatError(dir_ + "/video.h264: frame " + std::to_string(index_) + " is " + std::to_string(grey_.cols) +
                                  "x" + std::to_string(grey_.rows) + ", camera.yaml says " + std::to_string(cam_w_) + "x" +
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
  std::string dir_;
  std::unique_ptr<FrameSource> video_;
  cv::Mat grey_;
  std::vector<MotionVector<float>> vectors_;
  int cam_w_ = 0, cam_h_ = 0;
  std::size_t index_ = 0;
};
}  // namespace

runtime::MotionSourceFactory frames_replay_source(const BlockMatcherOptions& opt) {
  return [opt](const std::string& dir, const CameraModel<double>& cam, const std::vector<double>& times) {
    return std::unique_ptr<runtime::MotionSource>(new FramesReplaySource(dir, cam, times, opt));
  };
}

}  // namespace egoflow::opencv
