#include "egoflow/ffmpeg/encoding_source.hpp"

namespace egoflow::ffmpeg {

namespace {

class EncodingSource final : public runtime::MotionSource {
 public:
  EncodingSource(FrameProvider next, const LiveEncoderOptions& opt) : next_(std::move(next)), enc_(opt) {}
  // One frame per call, in the camera's order, each with its own time: a field the encoder gave
  // back late still belongs to the frame it was taken at.
  bool next(runtime::MotionFrame& out) override {
    while (!enc_.pop(vf_)) {
      if (ended_) return false;
      const std::uint8_t* luma = nullptr;
      int stride = 0;
      double t = 0;
      if (!next_(luma, stride, t)) {
        ended_ = true;
        enc_.flush();
        continue;
      }
      if (enc_.push(luma, stride, t, vf_)) break;
    }
    out = runtime::MotionFrame{};
    out.t_s = vf_.t_s;
    if (vf_.status == Status::bad_time) {
      warnings_.push_back(enc_.encoder() + " gave back a frame it was never given (pts " + std::to_string(vf_.index) + ")");
      out.no_field_reason = Status::bad_time;
    } else if (vf_.index == 0) {
      out.no_field_reason = Status::first_frame;
    } else if (vf_.status != Status::ok || vf_.vectors.empty()) {
      out.no_field_reason = vf_.status != Status::ok ? vf_.status : Status::no_consensus;  // an intra frame
    } else {
      out.vectors = vf_.vectors.data();
      out.count = vf_.vectors.size();
    }
    return true;
  }
  std::vector<std::string> warnings() const override { return warnings_; }

 private:
  FrameProvider next_;
  LiveEncoder enc_;
  VectorFrame vf_;
  bool ended_ = false;
  std::vector<std::string> warnings_;
};

}  // namespace

std::unique_ptr<runtime::MotionSource> encoding_source(FrameProvider next, const LiveEncoderOptions& opt) {
  return std::make_unique<EncodingSource>(std::move(next), opt);
}

}  // namespace egoflow::ffmpeg
