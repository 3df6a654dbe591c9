// libFuzzer target over the H.264 extractor's input path: arbitrary bytes as a raw Annex B stream
// (through an in-memory file), decoded with vector export and converted to egoflow's field. Only
// ffmpeg::Error may escape; every delivered vector must be finite and inside the partition limits.
#include <sys/mman.h>
#include <unistd.h>

#include <cmath>
#include <cstdint>
#include <string>

#include "egoflow/ffmpeg/h264_vectors.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const int fd = memfd_create("egoflow_fuzz_h264", 0);
  if (fd < 0) return 0;
  if (size && write(fd, data, size) != static_cast<ssize_t>(size)) {
    close(fd);
    return 0;
  }
  try {
    egoflow::ffmpeg::H264Options o;
    o.format = "h264";
    egoflow::ffmpeg::H264VectorSource src("/proc/self/fd/" + std::to_string(fd), o);
    egoflow::ffmpeg::VectorFrame f;
    for (int n = 0; n < 64 && src.next(f); ++n)
      for (const auto& v : f.vectors)
        if (!v.centre_px.allFinite() || !v.displacement_px.allFinite() || v.width_px > 16 || v.height_px > 16) __builtin_trap();
  } catch (const egoflow::ffmpeg::Error&) {
  }
  close(fd);
  return 0;
}
