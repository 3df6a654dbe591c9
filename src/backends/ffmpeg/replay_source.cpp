#include "egoflow/ffmpeg/replay_source.hpp"

namespace egoflow::ffmpeg {

namespace {
class H264ReplaySource final : public runtime::MotionSource {
 public:
  H264ReplaySource(const std::string& dir, const CameraModel<double>& cam, const std::vector<double>& times)
      : src_(dir + "/video.h264", [&] {
          H264Options o;
          o.frame_times_s = times;
          o.format = "h264";  // the format's video.h264 is raw Annex B
          return o;
        }()) {
    if (src_.info().width_px != cam.width_px || src_.info().height_px != cam.height_px)
      throw recorded::FormatError(dir + "/video.h264: " + std::to_string(src_.info().width_px) + "x" +
                                  std::to_string(src_.info().height_px) + " frames, camera.yaml says " +
                                  std::to_string(cam.width_px) + "x" + std::to_string(cam.height_px));
  }
  bool next(runtime::MotionFrame& out) override {
    if (!src_.next(frame_)) return false;
    out = runtime::MotionFrame{};
    out.t_s = frame_.t_s;
    if (frame_.status != Status::ok) {
      out.no_field_reason = frame_.status;
    } else {
      out.vectors = frame_.vectors.data();
      out.count = frame_.vectors.size();
    }
    return true;
  }
  std::vector<std::string> warnings() const override { return src_.warnings(); }

 private:
  H264VectorSource src_;
  VectorFrame frame_;
};
}  // namespace

runtime::MotionSourceFactory h264_replay_source() {
  return [](const std::string& dir, const CameraModel<double>& cam, const std::vector<double>& times) {
    return std::unique_ptr<runtime::MotionSource>(new H264ReplaySource(dir, cam, times));
  };
}

}  // namespace egoflow::ffmpeg
