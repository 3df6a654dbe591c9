// Example 5 — read the Raspberry Pi encoder's motion vectors from a pipe (core + pi, on the runtime's MotionSource).
//
// raspivid writes the encoder's vectors with -x (one block of (cols+1)·rows records
// {int8 x, int8 y, uint16 sad} per frame); pipe them in and fit each frame:
//
//   raspivid -t 0 -w 640 -h 480 -fps 30 -o /dev/null -x - | pi_pipe 640 480
//   pi_pipe 480 480 < data/sample/vectors.bin   # a recorded stream works the same
//
// Without a gyro and a range sensor this is image motion in px per frame; example 2 adds both.
#include <cstdio>
#include <egoflow/egoflow.hpp>
#include <egoflow/pi/raspivid.hpp>
#include <string>

int main(int argc, char** argv) {
  if (argc != 3) return std::fprintf(stderr, "usage: %s WIDTH HEIGHT < vectors\n", argv[0]), 2;
  egoflow::CameraModel<double> cam;
  cam.width_px = std::stoi(argv[1]), cam.height_px = std::stoi(argv[2]);
  egoflow::pi::RaspividOptions opt;
  opt.vectors_path = "-";  // stdin; a FIFO's path works too
  try {
    const auto source = egoflow::pi::open_raspivid(opt, cam);  // frames stamped on arrival (no -pts)
    const auto layout = egoflow::InlineVectorLayout::h264(cam.width_px, cam.height_px);
    egoflow::FieldFitWorkspace<float> ws(layout.blocks());
    egoflow::runtime::MotionFrame frame;
    std::size_t frames = 0, fitted = 0;
    while (source->next(frame)) {  // blocks until the encoder's next frame; false at the end
      ++frames;
      if (!frame.inline_records) continue;  // the first frame, or a Pi I-frame (all zero): no field
      const egoflow::InlineVectorFieldView<float> field(frame.inline_records, layout, frame.t_s);
      const auto fit = egoflow::fit_field_se2(field, egoflow::RansacOptions{}, ws);
      if (!fit.ok()) continue;
      ++fitted;
      if (fitted % 60 == 1)
        std::printf("frame %zu: (%+.2f, %+.2f) px, %+.4f rad, %zu/%zu blocks agree\n", frames, fit.model.translation().x(),
                    fit.model.translation().y(), fit.model.angle(), fit.num_inliers, field.size());
    }
    for (const auto& w : source->warnings()) std::fprintf(stderr, "warning: %s\n", w.c_str());
    std::printf("%zu frames, %zu fitted\n", frames, fitted);
    return fitted > 0 ? 0 : 1;
  } catch (const egoflow::runtime::SourceError& err) {  // names the path that cannot be opened
    std::fprintf(stderr, "%s\n", err.what());
    return 1;
  }
}
