#pragma once
// Test helper: renders a procedural ground texture under a known similarity per frame and
// encodes the frames with libx264 through libavcodec into a raw Annex B file.
extern "C" {
#include <libavcodec/avcodec.h>
#include <libavformat/avformat.h>
#include <libavutil/opt.h>
}
#include <Eigen/Core>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <functional>
#include <stdexcept>
#include <string>
#include <vector>

#include "egoflow/core/geometry/se2.hpp"
#include "support/render.hpp"

namespace egoflow::testing {

/// Frame k shows the texture through world_T_frame(k): pixel p shows texture(world_T_frame(k)·p).
/// The true vector of a block at p in frame k (to its content in frame k−1) is then
/// world_T_frame(k−1)⁻¹·world_T_frame(k)·p − p.
inline void write_h264(
    const std::string& path, int w, int h, int frames, const std::function<Sim2d(int)>& world_T_frame,
    const std::string& x264_params = "partitions=none:keyint=100000:min-keyint=100000:scenecut=0:me=umh:merange=64",
    const std::string& preset = "fast") {
  av_log_set_level(AV_LOG_ERROR);
  const AVCodec* codec = avcodec_find_encoder_by_name("libx264");
  if (!codec) throw std::runtime_error("no libx264 encoder in libavcodec");
  AVCodecContext* c = avcodec_alloc_context3(codec);
  c->width = w;
  c->height = h;
  c->pix_fmt = AV_PIX_FMT_YUV420P;
  c->time_base = AVRational{1, 30};
  c->framerate = AVRational{30, 1};
  c->max_b_frames = 0;
  c->refs = 1;
  c->thread_count = 1;
  av_opt_set(c->priv_data, "preset", preset.c_str(), 0);
  av_opt_set(c->priv_data, "tune", "zerolatency", 0);
  av_opt_set(c->priv_data, "x264-params", x264_params.c_str(), 0);
  av_opt_set(c->priv_data, "crf", "18", 0);
  // A .mkv or .mp4 path is muxed through libavformat; anything else is raw Annex B.
  const bool container = path.size() > 4 && (path.substr(path.size() - 4) == ".mkv" || path.substr(path.size() - 4) == ".mp4");
  AVFormatContext* oc = nullptr;
  AVStream* st = nullptr;
  if (container) {
    avformat_alloc_output_context2(&oc, nullptr, nullptr, path.c_str());
    if (!oc) throw std::runtime_error("no muxer for " + path);
    c->flags |= AV_CODEC_FLAG_GLOBAL_HEADER;
  }
  if (avcodec_open2(c, codec, nullptr) < 0) throw std::runtime_error("cannot open libx264");
  if (container) {
    st = avformat_new_stream(oc, nullptr);
    avcodec_parameters_from_context(st->codecpar, c);
    st->time_base = c->time_base;
    if (avio_open(&oc->pb, path.c_str(), AVIO_FLAG_WRITE) < 0 || avformat_write_header(oc, nullptr) < 0)
      throw std::runtime_error("cannot write " + path);
  }
  AVFrame* f = av_frame_alloc();
  f->format = c->pix_fmt;
  f->width = w;
  f->height = h;
  av_frame_get_buffer(f, 0);
  AVPacket* pkt = av_packet_alloc();
  std::FILE* out = container ? nullptr : std::fopen(path.c_str(), "wb");
  auto drain = [&]() {
    while (avcodec_receive_packet(c, pkt) == 0) {
      if (container) {
        av_packet_rescale_ts(pkt, c->time_base, st->time_base);
        pkt->stream_index = st->index;
        av_interleaved_write_frame(oc, pkt);
      } else {
        std::fwrite(pkt->data, 1, std::size_t(pkt->size), out);
      }
      av_packet_unref(pkt);
    }
  };
  for (int k = 0; k < frames; ++k) {
    av_frame_make_writable(f);
    const std::vector<std::uint8_t> luma = render_luma(w, h, world_T_frame(k));
    for (int y = 0; y < h; ++y) std::memcpy(f->data[0] + y * f->linesize[0], luma.data() + y * w, std::size_t(w));
    for (int y = 0; y < h / 2; ++y)
      for (int x = 0; x < w / 2; ++x) f->data[1][y * f->linesize[1] + x] = f->data[2][y * f->linesize[2] + x] = 128;
    f->pts = k;
    avcodec_send_frame(c, f);
    drain();
  }
  avcodec_send_frame(c, nullptr);
  drain();
  if (container) {
    av_write_trailer(oc);
    avio_closep(&oc->pb);
    avformat_free_context(oc);
  } else {
    std::fclose(out);
  }
  av_packet_free(&pkt);
  av_frame_free(&f);
  avcodec_free_context(&c);
}

}  // namespace egoflow::testing
