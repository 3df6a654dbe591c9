// libFuzzer target over every parser of the recording format and the core's handling of raw
// encoder vectors. The first byte picks the parser; the rest is the file's content, handed over
// through an in-memory file (memfd) so the real path-based readers run unchanged.
// Only FormatError may escape a reader; anything else (a crash, a sanitizer report, another
// exception) is a finding.
#include <sys/mman.h>
#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <string>
#include <vector>

#include "egoflow/egoflow.hpp"
#include "egoflow/recorded/recording.hpp"
#include "egoflow/sim/trajectory.hpp"

namespace {
struct MemFile {
  int fd = -1;
  std::string path;
  MemFile(const std::uint8_t* data, std::size_t size) {
    fd = memfd_create("egoflow_fuzz", 0);
    if (fd >= 0 && size) {
      if (write(fd, data, size) != static_cast<ssize_t>(size)) {
        close(fd);
        fd = -1;
      }
    }
    path = "/proc/self/fd/" + std::to_string(fd);
  }
  ~MemFile() {
    if (fd >= 0) close(fd);
  }
};
}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size < 1) return 0;
  const std::uint8_t which = data[0] % 6;
  MemFile f(data + 1, size - 1);
  if (f.fd < 0) return 0;
  try {
    switch (which) {
      case 0: (void)egoflow::recorded::read_camera_yaml(f.path); break;
      case 1: (void)egoflow::recorded::read_frames_pts(f.path); break;
      case 2: {
        egoflow::recorded::CsvReader r(f.path, egoflow::recorded::gyro_header());
        std::vector<double> v;
        while (r.next(v)) {
        }
        break;
      }
      case 3: (void)egoflow::recorded::read_truth(f.path); break;
      case 5: {
        // The simulator's trajectory files (by-name CSV columns, Hermite waypoints).
        const egoflow::sim::Trajectory t = egoflow::sim::load_trajectory(f.path);
        for (double tt : {-1.0, 0.0, 0.5 * t.duration_s(), t.duration_s() + 1.0}) (void)t.body_rate_rps(tt);
        break;
      }
      case 4: {
        // Arbitrary vector records through the reader, the inline view and the robust fit.
        const egoflow::InlineVectorLayout layout{96, 64, 16};
        egoflow::recorded::InlineVectorReader r(f.path, layout);
        egoflow::FieldFitWorkspace<float> ws(layout.blocks());
        while (const std::uint8_t* frame = r.next()) {
          const egoflow::InlineVectorFieldView<float> view(frame, layout, 0.0);
          const auto res = egoflow::fit_field_se2(view, egoflow::RansacOptions{}, ws);
          if (res.ok() && !(std::isfinite(res.model.angle()) && res.model.translation().allFinite())) __builtin_trap();
        }
        break;
      }
    }
  } catch (const egoflow::recorded::FormatError&) {
  }
  return 0;
}
