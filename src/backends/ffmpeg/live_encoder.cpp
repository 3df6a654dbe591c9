#include "egoflow/ffmpeg/live_encoder.hpp"

extern "C" {
#include <libavcodec/avcodec.h>
#include <libavutil/opt.h>
}

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <deque>

#include "internal.hpp"

namespace egoflow::ffmpeg {

struct LiveEncoder::Impl {
  LiveEncoderOptions opt;
  std::string name;
  AVCodecContext* enc = nullptr;
  AVCodecContext* dec = nullptr;
  AVFrame* in = nullptr;
  AVFrame* decoded = nullptr;
  AVPacket* pkt = nullptr;
  std::FILE* record = nullptr;
  std::int64_t next_pts = 0;
  std::deque<std::pair<std::int64_t, double>> pending;  // (pts, t) of frames in the encoder, in order
  std::deque<std::vector<std::uint8_t>> held;           // hold_frames: copies waiting for the encoder
  std::deque<double> held_t;
  std::deque<VectorFrame> ready;  // decoded fields not yet taken
  bool flushed = false;

  ~Impl() {
    if (record) std::fclose(record);
    av_frame_free(&in);
    av_frame_free(&decoded);
    av_packet_free(&pkt);
    avcodec_free_context(&enc);
    avcodec_free_context(&dec);
  }

  // Opens encoder `which`; returns an error message or "".
  std::string open_encoder(const std::string& which) {
    const AVCodec* codec = avcodec_find_encoder_by_name(which.c_str());
    if (!codec) return which + ": not in this libavcodec";
    AVCodecContext* c = avcodec_alloc_context3(codec);
    c->width = opt.width_px;
    c->height = opt.height_px;
    c->pix_fmt = AV_PIX_FMT_YUV420P;
    c->time_base = AVRational{1, 1000};
    c->framerate = av_d2q(opt.fps, 1000);
    c->max_b_frames = 0;
    c->refs = 1;
    c->thread_count = 1;
    c->gop_size = opt.intra_period > 0 ? opt.intra_period : 1 << 30;
    if (which == "libx264") {
      av_opt_set(c->priv_data, "preset", opt.x264_preset.c_str(), 0);
      if (opt.zerolatency) av_opt_set(c->priv_data, "tune", "zerolatency", 0);
      av_opt_set(c->priv_data, "crf", std::to_string(opt.crf).c_str(), 0);
      std::string params = opt.x264_params;
      params += opt.intra_period > 0 ? ":keyint=" + std::to_string(opt.intra_period) : ":keyint=infinite";
      av_opt_set(c->priv_data, "x264-params", params.c_str(), 0);
    } else {
      c->bit_rate = std::int64_t(opt.bitrate_kbps) * 1000;
    }
    const int err = avcodec_open2(c, codec, nullptr);
    if (err < 0) {
      avcodec_free_context(&c);
      return which + ": " + detail::av_error(err);
    }
    enc = c;
    name = which;
    return "";
  }

  void open() {
    if (opt.width_px <= 0 || opt.height_px <= 0 || (opt.width_px & 1) || (opt.height_px & 1))
      throw Error("live encoder: frame size must be positive and even, got " + std::to_string(opt.width_px) + "x" +
                  std::to_string(opt.height_px));
    av_log_set_level(AV_LOG_QUIET);
    std::string why;
    if (opt.encoder == "auto") {
      const std::string hw = open_encoder("h264_v4l2m2m");
      if (!enc) {
        const std::string sw = open_encoder("libx264");
        if (!enc) throw Error("live encoder: no H.264 encoder opens (" + hw + "; " + sw + ")");
      }
    } else if (opt.encoder == "libx264" || opt.encoder == "h264_v4l2m2m") {
      why = open_encoder(opt.encoder);
      if (!enc) throw Error("live encoder: " + why);
    } else {
      throw Error("live encoder: unknown encoder '" + opt.encoder + "' (auto, libx264, h264_v4l2m2m)");
    }
    const AVCodec* h264 = avcodec_find_decoder(AV_CODEC_ID_H264);
    dec = avcodec_alloc_context3(h264);
    dec->thread_count = 1;
    dec->flags |= AV_CODEC_FLAG_LOW_DELAY;
    dec->flags2 |= AV_CODEC_FLAG2_EXPORT_MVS;
    if (avcodec_open2(dec, h264, nullptr) < 0) throw Error("live encoder: cannot open the H.264 decoder");
    in = av_frame_alloc();
    decoded = av_frame_alloc();
    pkt = av_packet_alloc();
    in->format = AV_PIX_FMT_YUV420P;
    in->width = opt.width_px;
    in->height = opt.height_px;
    if (av_frame_get_buffer(in, 0) < 0) throw Error("live encoder: out of memory");
    for (int y = 0; y < opt.height_px / 2; ++y) {  // grey: constant chroma
      std::memset(in->data[1] + y * in->linesize[1], 128, std::size_t(opt.width_px / 2));
      std::memset(in->data[2] + y * in->linesize[2], 128, std::size_t(opt.width_px / 2));
    }
    if (!opt.record_path.empty() && !(record = std::fopen(opt.record_path.c_str(), "wb")))
      throw Error(opt.record_path + ": cannot create: " + std::strerror(errno));
  }

  bool push(const std::uint8_t* luma, int stride, double t_s, VectorFrame& out) {
    if (opt.hold_frames > 0) {
      held.emplace_back(std::size_t(opt.width_px) * std::size_t(opt.height_px));
      for (int y = 0; y < opt.height_px; ++y)
        std::memcpy(held.back().data() + std::size_t(y) * std::size_t(opt.width_px), luma + std::ptrdiff_t(y) * stride,
                    std::size_t(opt.width_px));
      held_t.push_back(t_s);
      if (int(held.size()) > opt.hold_frames) {
        encode(held.front().data(), opt.width_px, held_t.front());
        held.pop_front();
        held_t.pop_front();
      }
    } else {
      encode(luma, stride, t_s);
    }
    return pop(out);
  }

  bool pop(VectorFrame& out) {
    if (ready.empty()) return false;
    std::swap(out, ready.front());
    ready.pop_front();
    return true;
  }

  void flush() {
    if (flushed) return;
    while (!held.empty()) {
      encode(held.front().data(), opt.width_px, held_t.front());
      held.pop_front();
      held_t.pop_front();
    }
    flushed = true;
    avcodec_send_frame(enc, nullptr);  // drain: the encoder gives back every frame it holds
    drain();
  }

  void encode(const std::uint8_t* luma, int stride, double t_s) {
    if (flushed) throw Error(name + ": frame pushed after flush");
    if (av_frame_make_writable(in) < 0) throw Error("live encoder: frame buffer not writable");
    for (int y = 0; y < opt.height_px; ++y)
      std::memcpy(in->data[0] + y * in->linesize[0], luma + std::ptrdiff_t(y) * stride, std::size_t(opt.width_px));
    in->pts = next_pts++;
    pending.emplace_back(in->pts, t_s);
    const int err = avcodec_send_frame(enc, in);
    if (err < 0) throw Error(name + ": encode failed: " + detail::av_error(err));
    drain();
  }

  // Every packet the encoder has, through the decoder; every field it yields, stamped with the
  // time of the frame whose pts it carries.
  void drain() {
    int err;
    while ((err = avcodec_receive_packet(enc, pkt)) == 0) {
      if (record) std::fwrite(pkt->data, 1, std::size_t(pkt->size), record);
      if (avcodec_send_packet(dec, pkt) >= 0) receive_decoded();
      av_packet_unref(pkt);
    }
    if (flushed) {
      avcodec_send_packet(dec, nullptr);
      receive_decoded();
    }
  }

  void receive_decoded() {
    while (avcodec_receive_frame(dec, decoded) == 0) {
      const std::int64_t pts = decoded->best_effort_timestamp != AV_NOPTS_VALUE ? decoded->best_effort_timestamp : decoded->pts;
      // Frames leave in their order (one reference, no B-frames): the pts names which one.
      while (!pending.empty() && pts != AV_NOPTS_VALUE && pending.front().first < pts) pending.pop_front();
      VectorFrame f;
      if (!pending.empty() && (pts == AV_NOPTS_VALUE || pending.front().first == pts)) {
        f.index = pending.front().first;
        f.t_s = pending.front().second;
        pending.pop_front();
      } else {
        f.index = pts;
        f.t_s = NAN;
        f.status = Status::bad_time;  // a pts the encoder never saw: no interval to pair it with
      }
      f.picture_type = av_get_picture_type_char(decoded->pict_type);
      if (f.status == Status::ok) detail::fill_vectors(decoded, opt.width_px, opt.height_px, f);
      av_frame_unref(decoded);
      ready.push_back(std::move(f));
    }
  }
};

LiveEncoder::LiveEncoder(const LiveEncoderOptions& opt) : impl_(std::make_unique<Impl>()) {
  impl_->opt = opt;
  impl_->open();
}
LiveEncoder::~LiveEncoder() = default;
const std::string& LiveEncoder::encoder() const noexcept { return impl_->name; }
bool LiveEncoder::push(const std::uint8_t* luma, int stride, double t_s, VectorFrame& out) {
  return impl_->push(luma, stride, t_s, out);
}
bool LiveEncoder::pop(VectorFrame& out) { return impl_->pop(out); }
void LiveEncoder::flush() { impl_->flush(); }

}  // namespace egoflow::ffmpeg
