#include "egoflow/ffmpeg/encoding_source.hpp"

namespace egoflow::ffmpeg {

namespace {

class EncodingSource final : public runtime::MotionSource {
 public:
  EncodingSource(FrameProvider next, const LiveEncoderOptions& opt) : next_(std::move(next)), enc_(opt) {}
  bool next(runtime::MotionFrame& out) override {
    const std::uint8_t* luma = nullptr;
    int stride = 0;
    double t = 0;
    if (!next_(luma, stride, t)) return false;
    out = runtime::MotionFrame{};
    out.t_s = t;
    if (!enc_.push(luma, stride, t, vf_)) {
      // With one reference, no B-frames and zero latency the encoder never holds a frame back.
      warnings_.push_back(enc_.encoder() + " held back the frame at " + std::to_string(t) + " s");
      out.no_field_reason = Status::no_consensus;
    } else if (index_ == 0) {
      out.no_field_reason = Status::first_frame;
    } else if (vf_.status != Status::ok || vf_.vectors.empty()) {
      out.no_field_reason = vf_.status != Status::ok ? vf_.status : Status::no_consensus;  // an intra frame
    } else {
      out.vectors = vf_.vectors.data();
      out.count = vf_.vectors.size();
    }
    ++index_;
    return true;
  }
  std::vector<std::string> warnings() const override { return warnings_; }

 private:
  FrameProvider next_;
  LiveEncoder enc_;
  VectorFrame vf_;
  std::size_t index_ = 0;
  std::vector<std::string> warnings_;
};

}  // namespace

std::unique_ptr<runtime::MotionSource> encoding_source(FrameProvider next, const LiveEncoderOptions& opt) {
  return std::make_unique<EncodingSource>(std::move(next), opt);
}

}  // namespace egoflow::ffmpeg
