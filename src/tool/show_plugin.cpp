// `egoflow show`: the motion-vector field drawn on the camera frames, the fit's inliers and
// outliers in different colours, and the fitted motion — as the paper's figures show it.
#include <cmath>
#include <cstdio>
#include <cstring>
#include <memory>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>
#include <stdexcept>

#include "egoflow/core/solvers/procrustes.hpp"
#include "egoflow/ffmpeg/replay_source.hpp"
#include "egoflow/opencv/frame_source.hpp"
#include "egoflow/runtime/recording_sources.hpp"
#include "modules.hpp"
#include "show_module.hpp"

namespace egoflow::tool {

namespace {

const cv::Scalar kInlier(60, 200, 60), kOutlier(40, 40, 230), kInvalid(150, 150, 150), kFit(0, 215, 255);

// The least-squares motion of the inliers, prev_T_curr in pixels (the picture's own fit: the
// estimator's lives in normalised, rectified coordinates).
bool fit_inliers(const std::vector<MotionVector<float>>& v, const std::vector<std::uint8_t>& in, Sim2<double>& prev_T_curr) {
  std::vector<double> sx, sy, dx, dy;
  for (std::size_t i = 0; i < v.size(); ++i)
    if (in[i]) {
      sx.push_back(v[i].centre_px.x());
      sy.push_back(v[i].centre_px.y());
      dx.push_back(v[i].previous_px().x());
      dy.push_back(v[i].previous_px().y());
    }
  if (sx.size() < 2) return false;
  Correspondences<double> c{sx.data(), sy.data(), dx.data(), dy.data(), nullptr, sx.size()};
  return fit_sim2_least_squares(c, nullptr, sx.size(), prev_T_curr);
}

void draw(cv::Mat& img, const runtime::FieldInspection& fi, double scale, double arrow_scale) {
  const auto& v = *fi.vectors;
  const auto& in = *fi.inliers;
  auto pt = [&](const Eigen::Vector2d& p) { return cv::Point2d((p.x() + 0.5) * scale - 0.5, (p.y() + 0.5) * scale - 0.5); };
  // Image flow is −displacement: draw each arrow from where the content was to where it is.
  for (std::size_t i = 0; i < v.size(); ++i) {
    const Eigen::Vector2d c = v[i].centre_px.cast<double>(), d = v[i].displacement_px.cast<double>();
    const cv::Scalar& col = !v[i].valid ? kInvalid : (in[i] ? kInlier : kOutlier);
    cv::arrowedLine(img, pt(c + arrow_scale * d), pt(c), col, 1, cv::LINE_AA, 0, 0.3);
  }
  Sim2<double> T;
  if (fit_inliers(v, in, T)) {
    // The fitted motion on a coarse grid, and the previous frame's outline where it now lies.
    const int step = 64;
    for (int y = step / 2; y < img.rows / scale; y += step)
      for (int x = step / 2; x < img.cols / scale; x += step) {
        const Eigen::Vector2d c(x, y), d = T * c - c;
        cv::arrowedLine(img, pt(c + arrow_scale * d), pt(c), kFit, 2, cv::LINE_AA, 0, 0.3);
      }
    const Sim2<double> curr_T_prev = T.inverse();
    const double W = img.cols / scale - 1, H = img.rows / scale - 1;
    std::vector<cv::Point> outline;
    for (const Eigen::Vector2d& p :
         {Eigen::Vector2d(0, 0), Eigen::Vector2d(W, 0), Eigen::Vector2d(W, H), Eigen::Vector2d(0, H)}) {
      const Eigen::Vector2d q = p + arrow_scale * (curr_T_prev * p - p);
      outline.emplace_back(pt(q));
    }
    cv::polylines(img, outline, true, kFit, 1, cv::LINE_AA);
  }
  const EgoMotionEstimate& e = *fi.estimate;
  std::size_t valid = 0;
  for (const auto& m : v) valid += m.valid;
  char lines[3][128];
  std::snprintf(lines[0], sizeof lines[0], "frame %zu  t %.3f s  %s", fi.frame, e.t_s, to_string(e.status));
  std::snprintf(lines[1], sizeof lines[1], "v %+.3f %+.3f m/s  yaw rate %+.1f deg/s", e.velocity_mps.x(), e.velocity_mps.y(),
                e.yaw_rate_rps * 180 / M_PI);
  std::snprintf(lines[2], sizeof lines[2], "height %.2f m  inliers %zu of %zu%s", e.height_m, e.inliers, valid,
                arrow_scale != 1 ? "  (arrows scaled)" : "");
  const double fs = std::max(0.35, 0.42 * img.cols / 480.0);
  for (int k = 0; k < 3; ++k) {
    const cv::Point at(6, int(17 * fs / 0.42) * (k + 1));
    cv::putText(img, lines[k], at, cv::FONT_HERSHEY_SIMPLEX, fs, cv::Scalar(0, 0, 0), 3, cv::LINE_AA);
    cv::putText(img, lines[k], at, cv::FONT_HERSHEY_SIMPLEX, fs, cv::Scalar(255, 255, 255), 1, cv::LINE_AA);
  }
  // Legend.
  const int y0 = img.rows - 10;
  const std::pair<const char*, cv::Scalar> legend[] = {
      {"inlier", kInlier}, {"outlier", kOutlier}, {"no measurement", kInvalid}, {"fitted motion", kFit}};
  int x0 = 6;
  for (const auto& [label, col] : legend) {
    cv::rectangle(img, cv::Rect(x0, y0 - 9, 10, 10), col, cv::FILLED);
    cv::rectangle(img, cv::Rect(x0, y0 - 9, 10, 10), cv::Scalar(0, 0, 0), 1);
    cv::putText(img, label, cv::Point(x0 + 14, y0), cv::FONT_HERSHEY_SIMPLEX, 0.8 * fs, cv::Scalar(0, 0, 0), 3, cv::LINE_AA);
    cv::putText(img, label, cv::Point(x0 + 14, y0), cv::FONT_HERSHEY_SIMPLEX, 0.8 * fs, cv::Scalar(255, 255, 255), 1,
                cv::LINE_AA);
    x0 += 22 + int(double(std::strlen(label)) * 8.5 * fs / 0.42);
  }
}

std::size_t show(const ShowOptions& o) {
  const CameraModel<double> cam = recorded::read_camera_yaml(o.dir + "/camera.yaml");
  const std::vector<double> times = recorded::read_frames_pts(o.dir + "/frames.pts");
  if (o.frame < 0 && o.video.empty()) throw std::runtime_error("show: give --frame N or --video OUT");
  if (o.frame >= 0 && (o.frame < 1 || std::size_t(o.frame) >= times.size()))
    throw std::runtime_error("show: --frame " + std::to_string(o.frame) + " is not a frame pair of " + o.dir + " (1 to " +
                             std::to_string(times.size() - 1) + "; frame 0 has no field)");
  runtime::ReplayOptions ro;
  ro.source = o.source;
  ro.sources = runtime::registry_with({ffmpeg::add_sources, opencv::add_sources});
  // The pictures: the recording's own video where it has one, a grey canvas otherwise.
  std::unique_ptr<opencv::FrameSource> video;
  if (recorded::file_exists(o.dir + "/video.h264")) {
    opencv::FrameSourceOptions fo;
    fo.frame_times_s = times;
    video = opencv::open_video(o.dir + "/video.h264", fo);
  }
  std::size_t decoded = 0;
  cv::Mat grey, canvas;
  const double scale = o.width_px > 0 ? double(o.width_px) / cam.width_px : 1.0;
  const cv::Size size(int(std::lround(cam.width_px * scale)), int(std::lround(cam.height_px * scale)));
  cv::VideoWriter writer;
  if (!o.video.empty()) {
    const double fps = cam.fps > 0 ? cam.fps : 30;
    for (const char* cc : {"avc1", "mp4v", "MJPG"}) {
      if (writer.open(o.video, cv::VideoWriter::fourcc(cc[0], cc[1], cc[2], cc[3]), fps, size)) break;
    }
    if (!writer.isOpened()) throw std::runtime_error(o.video + ": no video writer opens for this file (try .mp4 or .avi)");
  }
  std::size_t drawn = 0;
  ro.inspect = [&](const runtime::FieldInspection& fi) {
    if (o.frame >= 0 && fi.frame != std::size_t(o.frame)) return;
    double t = 0;
    while (video && decoded <= fi.frame) {
      if (!video->next(grey, t)) {
        video.reset();
        break;
      }
      ++decoded;
    }
    if (video && !grey.empty())
      cv::cvtColor(grey, canvas, cv::COLOR_GRAY2BGR);
    else
      canvas = cv::Mat(cam.height_px, cam.width_px, CV_8UC3, cv::Scalar(70, 70, 70));
    if (scale != 1.0) cv::resize(canvas, canvas, size, 0, 0, cv::INTER_AREA);
    draw(canvas, fi, scale, o.arrow_scale);
    ++drawn;
    if (writer.isOpened()) writer.write(canvas);
    if (o.frame >= 0 && !cv::imwrite(o.png, canvas, {cv::IMWRITE_PNG_COMPRESSION, 9}))
      throw std::runtime_error(o.png + ": cannot write the picture");
  };
  runtime::replay(o.dir, ro, [](const EgoMotionEstimate&) {});
  return drawn;
}

}  // namespace

}  // namespace egoflow::tool

extern "C" __attribute__((visibility("default"))) const void* egoflow_show_module_v2(const char* tool_version) {
  static const egoflow::tool::ShowModule m{&egoflow::tool::show};
  return egoflow::tool::same_version(tool_version) ? &m : nullptr;
}
