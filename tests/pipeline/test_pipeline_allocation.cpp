// The pipeline allocates nothing per frame once constructed: the global operator new of this
// program counts every allocation while 60 frames (fields prepared beforehand) go through it.
#include <algorithm>
#include <catch2/catch.hpp>
#include <cmath>

#include "egoflow/core/field/motion_field.hpp"
#include "egoflow/core/pipeline/ego_motion.hpp"
#include "support/count_allocations.hpp"
#include "support/scene.hpp"

using egoflow::testing::g_allocations;

using namespace egoflow;
using namespace egoflow::testing;

TEMPLATE_TEST_CASE("EgoMotionEstimator::update allocates nothing per frame", "[allocation]", float, double) {
  using S = TestType;
  const Trajectory traj = [](double t) {
    Pose p;
    p.centre_w = Eigen::Vector3d(0.5 * t, 0.1 * t, -1.0 - 0.1 * t);
    p.yaw = 0.3 * t;
    p.roll = 0.05 * std::sin(3 * t);
    return p;
  };
  const int frames = 70;
  std::vector<std::vector<MotionVector<S>>> fields;
  FieldOptions fo;
  fo.quantum_px = 2;
  fo.outlier_ratio = 0.2;
  for (int k = 1; k <= frames; ++k) {
    const auto f = render_field(traj, test_camera(), (k - 1) / 30.0, k / 30.0, fo);
    std::vector<MotionVector<S>> fs(f.size());
    for (std::size_t i = 0; i < f.size(); ++i) {
      fs[i].centre_px = f[i].centre_px.template cast<S>();
      fs[i].displacement_px = f[i].displacement_px.template cast<S>();
    }
    fields.push_back(std::move(fs));
  }
  // The same fields in the raspivid layout (whole-pixel records): the Pi-vector path, where the
  // rounded vectors are fitted as intervals together with the ground's tilt.
  const InlineVectorLayout layout = InlineVectorLayout::h264(480, 480);
  std::vector<std::vector<std::uint8_t>> records;
  for (const auto& f : fields) records.push_back(inline_records(f, layout));
  // Three paths: the sub-pixel one with the tilt fit on every frame (its evidence test off), the
  // same with the test on (this field has no tilt: the plain fit is taken), the Pi-vector one.
  for (const int path : {0, 1, 2}) {
    const bool inline_records = path == 2;
    INFO((inline_records ? "InlineVectorFieldView (Pi vectors)"
          : path == 0    ? "MotionFieldView, tilt fit"
                         : "MotionFieldView, tilt evidence test"));
    EgoMotionOptions opt;
    opt.camera = test_camera();
    opt.plain_fit_guard.tilt_evidence.enabled = path != 0;
    EgoMotionEstimator<S> est(opt);
    double tg = -0.5, tr = -0.5, ta = -0.5;
    auto feed = [&](double t) {
      for (; tg <= t + 0.02; tg += 0.005) est.add_gyro({tg, body_rate(traj, tg)});
      for (; tr <= t; tr += 0.1) est.add_range({tr, traj(tr).height(), RangeStatus::good});
      for (; ta <= t; ta += 0.02) est.add_attitude({ta, traj(ta).roll, traj(ta).pitch});
    };
    feed(0);
    est.update_without_field(0.0, Status::first_frame);
    int valid = 0;
    std::uint16_t flags = 0xFFFF, any_flags = 0;
    long counted = -1;
    for (int k = 1; k <= frames; ++k) {
      const double t = k / 30.0;
      if (k == 11) counted = g_allocations.load();  // 10 frames of warm-up
      feed(t);
      const auto i = std::size_t(k - 1);
      const EgoMotionEstimate e = inline_records ? est.update(InlineVectorFieldView<S>(records[i].data(), layout, t))
                                                 : est.update(MotionFieldView<S>(fields[i].data(), fields[i].size(), t));
      valid += e.valid;
      flags &= e.flags;
      any_flags |= e.flags;
    }
    const long during = g_allocations.load() - counted;
    CHECK(valid == frames);
    CHECK(during == 0);
    // Every frame went through the final fit with the tilt (path 1: some through the plain
    // fit instead), and the rounded ones through the interval fit.
    if (path == 1) {
      CHECK((any_flags & flag_plain_fit) != 0);
    } else {
      CHECK((flags & flag_ground_tilt) != 0);
    }
    CHECK(((flags & flag_dequantised) != 0) == inline_records);
  }
}
