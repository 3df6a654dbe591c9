// egoflow's robust SE(2)/Sim(2) fit against OpenCV's on identical generated fields, same process.
// Cases: 900 vectors (480×480) and 7,931 vectors (1640×1232), 50 % and 85 % outliers, σ = 0.5 px.
// Error: RMS end-point error of the fitted transform against the truth over all block centres (px).
// The last line is `ratio_vs_opencv_ransac=<OpenCV estimateAffinePartial2D time / egoflow adaptive
// SE(2) time>` for the 900-vector, 50 %-outlier case.
#include <benchmark/benchmark.h>

#include <Eigen/Geometry>
#include <cstdio>
#include <map>
#include <opencv2/calib3d.hpp>
#include <string>
#include <vector>

#include "egoflow/egoflow.hpp"
#include "support/synthetic.hpp"

using namespace egoflow;

namespace {

constexpr double kNoisePx = 0.5;
constexpr double kThresholdPx = 1.5;  // 3σ, the same for every method
constexpr int kFieldsPerCase = 16;
constexpr double kConfidence = 0.99;  // OpenCV's default, used for every method

struct Case {
  int width, height;
  double outliers;
  std::vector<std::vector<MotionVector<float>>> fields;
  std::vector<std::vector<cv::Point2f>> from, to;
  std::vector<Sim2d> truth;
};

Case& get_case(int width, int height, double outliers) {
  static std::map<std::string, Case> cases;
  const std::string key = std::to_string(width) + "x" + std::to_string(height) + "/" + std::to_string(outliers);
  auto it = cases.find(key);
  if (it != cases.end()) return it->second;
  Case c{width, height, outliers, {}, {}, {}, {}};
  for (int k = 0; k < kFieldsPerCase; ++k) {
    // A varied set of rigid truths (the SE(2) the sensor sees at constant height): yaw up to ±3°,
    // translation up to ±20 px.
    const double th = 0.05 * std::sin(1.7 * k), sc = 1.0;
    const Sim2d truth(sc, th, Eigen::Vector2d(20 * std::sin(0.9 * k + 1), 20 * std::cos(1.3 * k)));
    testing::FieldSpec spec;
    spec.width_px = width;
    spec.height_px = height;
    spec.noise_px = kNoisePx;
    spec.outlier_ratio = outliers;
    auto f = testing::make_field<float>(truth, spec, testing::seed_from(key + std::to_string(k)));
    std::vector<cv::Point2f> a, b;
    for (const auto& mv : f) {
      a.emplace_back(mv.centre_px.x(), mv.centre_px.y());
      b.emplace_back(mv.previous_px().x(), mv.previous_px().y());
    }
    c.fields.push_back(std::move(f));
    c.from.push_back(std::move(a));
    c.to.push_back(std::move(b));
    c.truth.push_back(truth);
  }
  return cases.emplace(key, std::move(c)).first->second;
}

template <class Transform>
double endpoint_rms(const Transform& est, const Sim2d& truth, const std::vector<MotionVector<float>>& f) {
  double ss = 0;
  for (const auto& mv : f) {
    const Eigen::Vector2d p = mv.centre_px.cast<double>();
    ss += (est(p) - truth * p).squaredNorm();
  }
  return std::sqrt(ss / double(f.size()));
}

enum class Method { egoflow_se2, egoflow_sim2, egoflow_paper, cv_partial_ransac, cv_affine_usac };

void run(benchmark::State& state, Method method, int width, int height, double outliers) {
  Case& c = get_case(width, height, outliers);
  FieldFitWorkspace<float> ws(c.fields[0].size());
  RansacOptions opt = method == Method::egoflow_paper ? RansacOptions::paper() : RansacOptions{};
  opt.max_error_px = kThresholdPx;
  opt.confidence = kConfidence;
  // The timed loop only fits; the error is computed afterwards from the last model of each field.
  using Affine = Eigen::Matrix<double, 2, 3>;
  std::vector<Affine> models(c.fields.size(), Affine::Zero());
  std::vector<std::uint8_t> fitted(c.fields.size(), 0);
  long failures = 0;
  std::size_t k = 0;
  for (auto _ : state) {
    const auto& f = c.fields[k];
    bool ok = true;
    Affine M;
    switch (method) {
      case Method::egoflow_se2:
      case Method::egoflow_paper: {
        const auto r = fit_field_se2(MotionFieldView<float>(f.data(), f.size(), 0.0), opt, ws);
        ok = r.ok();
        M = r.model.cast<double>().matrix().topRows<2>();
        break;
      }
      case Method::egoflow_sim2: {
        const auto r = fit_field_sim2(MotionFieldView<float>(f.data(), f.size(), 0.0), opt, ws);
        ok = r.ok();
        M = r.model.cast<double>().matrix().topRows<2>();
        break;
      }
      case Method::cv_partial_ransac:
      case Method::cv_affine_usac: {
        cv::Mat inl;
        const cv::Mat A = method == Method::cv_partial_ransac
                              ? cv::estimateAffinePartial2D(c.from[k], c.to[k], inl, cv::RANSAC, kThresholdPx, 2000, kConfidence)
                              : cv::estimateAffine2D(c.from[k], c.to[k], inl, cv::USAC_DEFAULT, kThresholdPx, 2000, kConfidence);
        ok = !A.empty();
        if (ok)
          for (int r = 0; r < 2; ++r)
            for (int q = 0; q < 3; ++q) M(r, q) = A.at<double>(r, q);
        break;
      }
    }
    benchmark::DoNotOptimize(M);
    if (ok)
      models[k] = M, fitted[k] = 1;
    else
      ++failures;
    k = (k + 1) % c.fields.size();
  }
  double err_sum = 0;
  long fits = 0;
  for (std::size_t j = 0; j < c.fields.size(); ++j) {
    if (!fitted[j]) continue;
    const Affine& M = models[j];
    err_sum +=
        endpoint_rms([&](const Eigen::Vector2d& p) { return Eigen::Vector2d(M * p.homogeneous()); }, c.truth[j], c.fields[j]);
    ++fits;
  }
  state.counters["err_px"] = fits ? err_sum / double(fits) : -1.0;
  state.counters["failures"] = double(failures);
  state.counters["vectors"] = double(c.fields[0].size());
}

struct Row {
  double us_per_fit = 0, err_px = 0;  // benchmarks report in microseconds
};
std::map<std::string, Row> g_rows;

class CollectingReporter : public benchmark::ConsoleReporter {
 public:
  void ReportRuns(const std::vector<Run>& runs) override {
    for (const auto& r : runs) {
      // With --benchmark_repetitions keep the median only (the machine's timing noise is large).
      if (r.run_type == Run::RT_Aggregate && r.aggregate_name != "median") continue;
      std::string name = r.benchmark_name();
      if (r.run_type == Run::RT_Aggregate) name = name.substr(0, name.size() - std::string("_median").size());
      Row row;
      row.us_per_fit = r.GetAdjustedRealTime();
      auto it = r.counters.find("err_px");
      if (it != r.counters.end()) row.err_px = it->second.value;
      g_rows[name] = row;
    }
    ConsoleReporter::ReportRuns(runs);
  }
};

const char* name_of(Method m) {
  switch (m) {
    case Method::egoflow_se2:
      return "egoflow_se2_adaptive";
    case Method::egoflow_sim2:
      return "egoflow_sim2_adaptive";
    case Method::egoflow_paper:
      return "egoflow_paper_210";
    case Method::cv_partial_ransac:
      return "cv_estimateAffinePartial2D_RANSAC";
    case Method::cv_affine_usac:
      return "cv_estimateAffine2D_USAC_DEFAULT";
  }
  return "?";
}

}  // namespace

int main(int argc, char** argv) {
  cv::setNumThreads(1);  // one core for everyone
  // Default: 5 repetitions, medians reported (override with --benchmark_repetitions=N).
  std::vector<char*> args(argv, argv + argc);
  static char reps[] = "--benchmark_repetitions=5", aggr[] = "--benchmark_report_aggregates_only=true";
  bool has_reps = false;
  for (int i = 1; i < argc; ++i) has_reps = has_reps || std::string(argv[i]).rfind("--benchmark_repetitions", 0) == 0;
  if (!has_reps) args.push_back(reps), args.push_back(aggr);
  argc = int(args.size());
  argv = args.data();
  const Method methods[] = {Method::egoflow_se2, Method::egoflow_sim2, Method::egoflow_paper, Method::cv_partial_ransac,
                            Method::cv_affine_usac};
  struct Size {
    int w, h;
  };
  const Size sizes[] = {{480, 480}, {1640, 1232}};
  for (const Size s : sizes)
    for (const double out : {0.5, 0.85})
      for (const Method m : methods) {
        const std::string name = std::string(name_of(m)) + "/" + std::to_string(s.w) + "x" + std::to_string(s.h) + "/outliers_" +
                                 std::to_string(int(out * 100));
        benchmark::RegisterBenchmark(name.c_str(), run, m, s.w, s.h, out)->Unit(benchmark::kMicrosecond);
      }
  benchmark::Initialize(&argc, argv);
  CollectingReporter reporter;
  benchmark::RunSpecifiedBenchmarks(&reporter);

  std::printf("\n| case | method | time per fit (us) | error (px RMS) |\n|---|---|---:|---:|\n");
  for (const auto& [name, row] : g_rows) {
    const auto slash = name.find('/');
    std::printf("| %s | %s | %.1f | %.4f |\n", name.substr(slash + 1).c_str(), name.substr(0, slash).c_str(), row.us_per_fit,
                row.err_px);
  }
  const auto a = g_rows.find("cv_estimateAffinePartial2D_RANSAC/480x480/outliers_50");
  const auto b = g_rows.find("egoflow_se2_adaptive/480x480/outliers_50");
  if (a != g_rows.end() && b != g_rows.end() && b->second.us_per_fit > 0)
    std::printf("ratio_vs_opencv_ransac=%.2f\n", a->second.us_per_fit / b->second.us_per_fit);
  else
    std::printf("ratio_vs_opencv_ransac=n/a (filtered out)\n");
  return 0;
}
