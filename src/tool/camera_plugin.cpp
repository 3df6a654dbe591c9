// `camera:` motion sources of egoflow live as a module (V4L2 + FFmpeg; see modules.hpp): the
// camera's frames through the H.264 encoder — h264_v4l2m2m, the Pi's hardware encoder, where it
// opens — with the vectors decoded back.
#include <cstdio>

#include "camera_module.hpp"
#include "egoflow/ffmpeg/encoding_source.hpp"
#include "egoflow/v4l2/capture.hpp"
#include "modules.hpp"

namespace egoflow::tool {

namespace {

std::unique_ptr<runtime::MotionSource> open_camera(const std::string& device, const CameraModel<double>& cam, double origin,
                                                   const std::string& video, const std::atomic<bool>* stop) {
  v4l2::CaptureOptions co;
  co.path = device;
  co.width_px = cam.width_px;
  co.height_px = cam.height_px;
  co.fps = cam.fps > 0 ? cam.fps : 30;
  co.clock_origin_s = origin;
  auto capture = std::make_shared<v4l2::Capture>(co);
  if (capture->width_px() != cam.width_px || capture->height_px() != cam.height_px)
    throw v4l2::Error(device + ": gives " + std::to_string(capture->width_px()) + "x" + std::to_string(capture->height_px()) +
                      ", the camera calibration is for " + std::to_string(cam.width_px) + "x" + std::to_string(cam.height_px));
  auto frame = std::make_shared<v4l2::GreyFrame>();
  ffmpeg::LiveEncoderOptions eo;
  eo.width_px = cam.width_px;
  eo.height_px = cam.height_px;
  eo.fps = co.fps;
  eo.record_path = video;
  ffmpeg::FrameProvider next = [capture, frame, stop](const std::uint8_t*& luma, int& stride, double& t) {
    while (!(stop && *stop)) {
      const v4l2::CaptureStatus s = capture->next(*frame);
      if (s == v4l2::CaptureStatus::ok) {
        luma = frame->pixels.data();
        stride = frame->width_px;
        t = frame->t_s;
        return true;
      }
      std::fprintf(stderr, "\negoflow: camera: %s: %s\n", v4l2::to_string(s), capture->message().c_str());
      if (s == v4l2::CaptureStatus::device_lost) return false;
    }
    return false;
  };
  return ffmpeg::encoding_source(std::move(next), eo);
}

}  // namespace

}  // namespace egoflow::tool

extern "C" __attribute__((visibility("default"))) const void* egoflow_camera_module_v2(const char* tool_version) {
  static const egoflow::tool::CameraModule m{&egoflow::tool::open_camera};
  return egoflow::tool::same_version(tool_version) ? &m : nullptr;
}
