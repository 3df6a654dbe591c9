#include "egoflow/ffmpeg/h264_vectors.hpp"

#include "internal.hpp"

extern "C" {
#include <libavcodec/avcodec.h>
#include <libavformat/avformat.h>
#include <libavutil/motion_vector.h>
}

#include <cmath>

namespace egoflow::ffmpeg {

std::string detail::av_error(int err) {
  char buf[AV_ERROR_MAX_STRING_SIZE] = {0};
  av_strerror(err, buf, sizeof(buf));
  return buf;
}
using detail::av_error;

namespace detail {
// Exported vectors of a decoded frame → egoflow's field (shared by the file and live sources).
void fill_vectors(const AVFrame* frame, int width_px, int height_px, VectorFrame& out) {
  if (const AVFrameSideData* sd = av_frame_get_side_data(frame, AV_FRAME_DATA_MOTION_VECTORS)) {
    const auto* mv = reinterpret_cast<const AVMotionVector*>(sd->data);
    const std::size_t n = sd->size / sizeof(AVMotionVector);
    out.vectors.reserve(n);
    std::size_t future = 0;
    double area = 0;
    for (std::size_t i = 0; i < n; ++i) {
      const AVMotionVector& m = mv[i];
      if (m.source > 0) {  // from the future: a B-frame reference
        ++future;
        continue;
      }
      MotionVector<float> v;
      // FFmpeg's dst is the block centre on pixel edges (mb_x·16 + 8); ours is on pixel centres.
      v.centre_px = {float(m.dst_x) - 0.5f, float(m.dst_y) - 0.5f};
      const float scale = m.motion_scale ? float(m.motion_scale) : 4.0f;
      v.displacement_px = {float(m.motion_x) / scale, float(m.motion_y) / scale};  // src = dst + motion/scale
      v.width_px = m.w;
      v.height_px = m.h;
      v.weight = float(m.w) * float(m.h) / 256.0f;
      area += double(m.w) * double(m.h);
      out.vectors.push_back(v);
    }
    const double mbs = std::ceil(width_px / 16.0) * std::ceil(height_px / 16.0);
    out.intra_or_skipped = std::size_t(std::max(0.0, mbs - area / 256.0) + 0.5);
    if (future) {
      out.vectors.clear();
      out.status = Status::refused_reference;
    }
  }
  if (out.vectors.empty() && out.status == Status::ok) out.status = out.index == 0 ? Status::first_frame : Status::intra_frame;
}
}  // namespace detail

struct H264VectorSource::Impl {
  std::string url;
  H264Options opt;
  AVFormatContext* fmt = nullptr;
  AVCodecContext* dec = nullptr;
  AVPacket* pkt = nullptr;
  AVFrame* frame = nullptr;
  int stream = -1;
  bool export_mvs = true, eof_sent = false, done = false;
  std::int64_t out_index = 0;
  std::size_t damaged_packets = 0;
  StreamInfo info;
  std::vector<std::string> warnings;

  ~Impl() {
    av_frame_free(&frame);
    av_packet_free(&pkt);
    avcodec_free_context(&dec);
    if (fmt) avformat_close_input(&fmt);
  }

  void open() {
    const std::string path = url == "-" ? "pipe:0" : url;
    std::string format = opt.format;
    if (format.empty() && (url == "-" || url.rfind("pipe:", 0) == 0)) format = "h264";
    const AVInputFormat* ifmt = nullptr;
    if (!format.empty() && !(ifmt = av_find_input_format(format.c_str())))
      throw Error(url + ": unknown input format '" + format + "'");
    int err = avformat_open_input(&fmt, path.c_str(), ifmt, nullptr);
    if (err < 0) throw Error(url + ": cannot open: " + av_error(err));
    // Containers give the codec parameters in their header; find_stream_info is needed for raw
    // streams only and reads a few packets ahead (they stay buffered, nothing is lost).
    if ((err = avformat_find_stream_info(fmt, nullptr)) < 0) throw Error(url + ": cannot read stream info: " + av_error(err));
    stream = av_find_best_stream(fmt, AVMEDIA_TYPE_VIDEO, -1, -1, nullptr, 0);
    if (stream < 0) throw Error(url + ": no video stream (expected H.264)");
    const AVCodecParameters* par = fmt->streams[stream]->codecpar;
    if (par->codec_id != AV_CODEC_ID_H264)
      throw Error(url + ": video stream is " + avcodec_get_name(par->codec_id) + ", expected H.264");
    const AVCodec* codec = avcodec_find_decoder(AV_CODEC_ID_H264);
    if (!codec) throw Error("libavcodec has no H.264 decoder");
    dec = avcodec_alloc_context3(codec);
    pkt = av_packet_alloc();
    frame = av_frame_alloc();
    if (!dec || !pkt || !frame) throw Error("out of memory");
    avcodec_parameters_to_context(dec, par);
    dec->thread_count = 1;  // no frame-threading delay: a field as soon as its frame is decoded
    dec->flags |= AV_CODEC_FLAG_LOW_DELAY;
    if (export_mvs) dec->flags2 |= AV_CODEC_FLAG2_EXPORT_MVS;
    if ((err = avcodec_open2(dec, codec, nullptr)) < 0) throw Error(url + ": cannot open the H.264 decoder: " + av_error(err));
    info.width_px = par->width;
    info.height_px = par->height;
    info.max_reference_frames = dec->refs;
    info.reorder_delay = par->video_delay > 0 ? par->video_delay : dec->has_b_frames;
    info.container = fmt->iformat ? fmt->iformat->name : "";
    info.time_base_s = av_q2d(fmt->streams[stream]->time_base);
    check_stream();
  }

  void check_stream() {
    if (info.max_reference_frames > 1)
      warnings.push_back(url + ": the stream allows " + std::to_string(info.max_reference_frames) +
                         " reference frames; AVMotionVector has no reference index, so vectors to older frames "
                         "read as motion since the previous frame. Encode with one reference frame.");
    if (info.reorder_delay > 0)
      warnings.push_back(url + ": the stream has B-frames (reorder delay " + std::to_string(info.reorder_delay) +
                         "); their vectors are refused. Encode without B-frames.");
  }

  // Decoder output → the caller's frame. Returns false if there is nothing (yet).
  bool receive(VectorFrame& out) {
    const int err = avcodec_receive_frame(dec, frame);
    if (err == AVERROR(EAGAIN)) return false;
    if (err == AVERROR_EOF) {
      done = true;
      return false;
    }
    if (err < 0) {
      ++damaged_packets;
      warnings.push_back(url + ": decode error: " + av_error(err));
      return false;
    }
    out.index = out_index++;
    out.vectors.clear();
    out.intra_or_skipped = 0;
    out.status = Status::ok;
    out.picture_type = av_get_picture_type_char(frame->pict_type);
    if (!opt.frame_times_s.empty()) {
      if (out.index < static_cast<std::int64_t>(opt.frame_times_s.size())) {
        out.t_s = opt.frame_times_s[static_cast<std::size_t>(out.index)];
      } else {
        out.t_s = opt.frame_times_s.back();
        out.status = Status::bad_time;
        warnings.push_back(url + ": more frames than frame times (frame " + std::to_string(out.index) + ")");
      }
    } else {
      const std::int64_t pts = frame->best_effort_timestamp;
      out.t_s = pts == AV_NOPTS_VALUE ? double(out.index) / 30.0 : double(pts) * info.time_base_s;
    }
    // A damaged slice is not an error of receive_frame: the decoder conceals it (copies from the
    // neighbours) and says so only in the frame's flags. Those vectors are not measurements.
    if (frame->decode_error_flags || (frame->flags & AV_FRAME_FLAG_CORRUPT)) {
      ++damaged_packets;
      warnings.push_back(url + ": frame " + std::to_string(out.index) + " (packet at byte offset " +
                         std::to_string(frame->pkt_pos) +
                         ") decoded with errors and concealed; its vectors are not used (bad_frame)");
      out.status = Status::bad_frame;
    }
    detail::fill_vectors(frame, info.width_px, info.height_px, out);
    av_frame_unref(frame);
    return true;
  }

  bool next(VectorFrame& out) {
    while (!done) {
      if (receive(out)) return true;
      if (done) break;
      if (eof_sent) {
        // Drained but not EOF: the decoder has nothing more.
        done = true;
        break;
      }
      const int err = av_read_frame(fmt, pkt);
      if (err < 0) {
        if (err != AVERROR_EOF) {
          ++damaged_packets;
          warnings.push_back(url + ": read error: " + av_error(err) + " (stream ends here)");
        }
        avcodec_send_packet(dec, nullptr);  // flush
        eof_sent = true;
        continue;
      }
      if (pkt->stream_index == stream) {
        const int s = avcodec_send_packet(dec, pkt);
        if (s < 0 && s != AVERROR(EAGAIN)) {
          ++damaged_packets;
          warnings.push_back(url + ": damaged packet at byte offset " + std::to_string(pkt->pos) + ": " + av_error(s) +
                             " (skipped)");
        }
      }
      av_packet_unref(pkt);
    }
    return false;
  }
};

H264VectorSource::H264VectorSource(const std::string& url, const H264Options& opt) : H264VectorSource(url, opt, true) {}

H264VectorSource::H264VectorSource(const std::string& url, const H264Options& opt, bool export_mvs)
    : impl_(std::make_unique<Impl>()) {
  impl_->url = url;
  impl_->opt = opt;
  impl_->export_mvs = export_mvs;
  av_log_set_level(AV_LOG_QUIET);  // errors are reported through warnings() and exceptions
  impl_->open();
}

H264VectorSource::~H264VectorSource() = default;

std::unique_ptr<H264VectorSource> H264VectorSource::plain_decoder(const std::string& url, const H264Options& opt) {
  return std::unique_ptr<H264VectorSource>(new H264VectorSource(url, opt, false));
}

const StreamInfo& H264VectorSource::info() const noexcept { return impl_->info; }
const std::vector<std::string>& H264VectorSource::warnings() const noexcept { return impl_->warnings; }
bool H264VectorSource::next(VectorFrame& out) { return impl_->next(out); }

}  // namespace egoflow::ffmpeg
