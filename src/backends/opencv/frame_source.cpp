#include "egoflow/opencv/frame_source.hpp"

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

namespace egoflow::opencv {

namespace {

void to_grey(const cv::Mat& in, cv::Mat& grey) {
  if (in.type() == CV_8UC1)
    in.copyTo(grey);
  else if (in.type() == CV_8UC3)
    cv::cvtColor(in, grey, cv::COLOR_BGR2GRAY);
  else if (in.type() == CV_8UC4)
    cv::cvtColor(in, grey, cv::COLOR_BGRA2GRAY);
  else
    throw Error("unsupported pixel type " + cv::typeToString(in.type()) + " (expected 8-bit grey, BGR or BGRA)");
}

// Frame `index`'s time: from the given list, else `fallback` (the file's own clock or index/fps).
// A list that ends before the frames do is an error, not a guess.
double frame_time(const FrameSourceOptions& opt, std::size_t index, const std::string& what, double fallback) {
  if (index < opt.frame_times_s.size()) return opt.frame_times_s[index];
  if (!opt.frame_times_s.empty())
    throw Error(what + ": frame " + std::to_string(index) + " has no time (the frame times list " +
                std::to_string(opt.frame_times_s.size()) + " frames)");
  return fallback;
}

class VideoSource final : public FrameSource {
 public:
  VideoSource(const std::string& path, const FrameSourceOptions& opt) : path_(path), opt_(opt) {
    if (!std::filesystem::exists(path) && path.find("://") == std::string::npos) throw Error(path + ": no such file");
    if (!cap_.open(path, cv::CAP_FFMPEG) || !cap_.isOpened())
      throw Error(path + ": cv::VideoCapture (FFmpeg backend) cannot open it as a video");
  }
  bool next(cv::Mat& grey, double& t_s) override {
    if (!cap_.read(frame_) || frame_.empty()) return false;
    try {
      to_grey(frame_, grey);
    } catch (const Error& e) {
      throw Error(path_ + ": frame " + std::to_string(index_) + ": " + e.what());
    }
    t_s = frame_time(opt_, index_, path_, cap_.get(cv::CAP_PROP_POS_MSEC) * 1e-3);
    ++index_;
    return true;
  }
  std::string name() const override { return path_; }

 private:
  std::string path_;
  FrameSourceOptions opt_;
  cv::VideoCapture cap_;
  cv::Mat frame_;
  std::size_t index_ = 0;
};

bool is_image(const std::filesystem::path& p) {
  std::string e = p.extension().string();
  std::transform(e.begin(), e.end(), e.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return e == ".png" || e == ".jpg" || e == ".jpeg" || e == ".bmp" || e == ".pgm" || e == ".tif" || e == ".tiff";
}

class ImageSequence final : public FrameSource {
 public:
  ImageSequence(const std::string& spec, const FrameSourceOptions& opt) : spec_(spec), opt_(opt) {
    namespace fs = std::filesystem;
    if (fs::is_directory(spec)) {
      for (const auto& e : fs::directory_iterator(spec))
        if (e.is_regular_file() && is_image(e.path())) files_.push_back(e.path().string());
      std::sort(files_.begin(), files_.end());
    } else if (spec.find('%') != std::string::npos) {
      // printf pattern: from index 0, else 1, while the files exist.
      char buf[4096];
      int first = 0;
      std::snprintf(buf, sizeof buf, spec.c_str(), 0);
      if (!fs::exists(buf)) first = 1;
      for (int i = first;; ++i) {
        std::snprintf(buf, sizeof buf, spec.c_str(), i);
        if (!fs::exists(buf)) break;
        files_.emplace_back(buf);
      }
    } else {
      throw Error(spec + ": neither a directory nor a printf pattern (e.g. frame_%05d.png)");
    }
    if (files_.empty()) throw Error(spec + ": no images found");
  }
  bool next(cv::Mat& grey, double& t_s) override {
    if (index_ >= files_.size()) return false;
    const std::string& f = files_[index_];
    const cv::Mat img = cv::imread(f, cv::IMREAD_GRAYSCALE);
    if (img.empty()) throw Error(f + ": cannot be read as an image");
    if (index_ > 0 && img.size() != size_)
      throw Error(f + ": " + std::to_string(img.cols) + "x" + std::to_string(img.rows) + ", the sequence's first image is " +
                  std::to_string(size_.width) + "x" + std::to_string(size_.height));
    size_ = img.size();
    img.copyTo(grey);
    t_s = frame_time(opt_, index_, f, double(index_) / opt_.fps);
    ++index_;
    return true;
  }
  std::string name() const override { return spec_; }

 private:
  std::string spec_;
  FrameSourceOptions opt_;
  std::vector<std::string> files_;
  std::size_t index_ = 0;
  cv::Size size_;
};

}  // namespace

std::unique_ptr<FrameSource> open_video(const std::string& path, const FrameSourceOptions& opt) {
  return std::make_unique<VideoSource>(path, opt);
}
std::unique_ptr<FrameSource> open_image_sequence(const std::string& spec, const FrameSourceOptions& opt) {
  return std::make_unique<ImageSequence>(spec, opt);
}

}  // namespace egoflow::opencv
