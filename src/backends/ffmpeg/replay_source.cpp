#include "egoflow/ffmpeg/replay_source.hpp"

#include "egoflow/recorded/recording.hpp"

namespace egoflow::ffmpeg {

namespace {
class H264ReplaySource final : public runtime::MotionSource {
 public:
  H264ReplaySource(const std::string& path, const CameraModel<double>& cam, const std::vector<double>& times)
      : src_(path, [&] {
          H264Options o;
          o.frame_times_s = times;
          o.format = "h264";  // the format's video.h264 is raw Annex B
          return o;
        }()) {
    if (src_.info().width_px != cam.width_px || src_.info().height_px != cam.height_px)
      throw recorded::FormatError(path + ": " + std::to_string(src_.info().width_px) + "x" +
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

void add_sources(runtime::SourceRegistry& reg) {
  add_rpicam_source(reg);
  reg.motion.add("h264", "h264[:FILE]", [](const std::string& file, const runtime::OpenContext& ctx, const auto&) {
    if (!ctx.camera) throw runtime::SourceError("motion source 'h264:" + file + "': no camera model");
    const std::string path = file.empty() ? runtime::recording_file(ctx, "h264", "video.h264") : file;
    return std::unique_ptr<runtime::MotionSource>(new H264ReplaySource(path, *ctx.camera, ctx.frame_times_s));
  });
}

}  // namespace egoflow::ffmpeg
