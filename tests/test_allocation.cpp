// Proves the per-call fit allocates nothing once the workspace is sized: the global operator new
// of this test program counts every allocation.
#include <catch2/catch.hpp>

#include "egoflow/egoflow.hpp"
#include "support/count_allocations.hpp"
#include "support/synthetic.hpp"

using egoflow::testing::g_allocations;

using namespace egoflow;

TEMPLATE_TEST_CASE("fit_field allocates nothing per call", "[allocation]", float, double) {
  using S = TestType;
  testing::FieldSpec spec;
  spec.noise_px = 0.5;
  spec.outlier_ratio = 0.5;
  const auto field = testing::make_field<S>(Sim2d(1.0, 0.02, Eigen::Vector2d(3, 1)), spec, 7);
  FieldFitWorkspace<S> ws(field.size());
  MotionFieldView<S> view(field.data(), field.size(), 0.0);
  const long before = g_allocations.load();
  int ok = 0;
  for (int i = 0; i < 50; ++i) {
    RansacOptions opt;
    opt.seed = static_cast<std::uint64_t>(i);
    ok += fit_field_se2(view, opt, ws).ok();
    ok += fit_field_sim2(view, opt, ws).ok();
  }
  const long after = g_allocations.load();
  CHECK(ok == 100);
  CHECK(after - before == 0);
}
