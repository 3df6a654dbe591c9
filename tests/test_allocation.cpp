// Proves the per-call fit allocates nothing once the workspace is sized: the global operator new
// of this test program counts every allocation.
#include <catch2/catch.hpp>
#include <atomic>
#include <cstdlib>
#include <new>

#include "egoflow/egoflow.hpp"
#include "support/synthetic.hpp"

namespace {
std::atomic<long> g_allocations{0};
}
void* operator new(std::size_t n) {
  ++g_allocations;
  if (void* p = std::malloc(n ? n : 1)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t n) { return operator new(n); }
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }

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
