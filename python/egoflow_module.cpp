// egoflow's Python module: the library for people who analyse flights on the desktop. NumPy in
// and out; the GIL is released while C++ works; errors are Python exceptions carrying the C++
// message (file, line, what was expected).
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

#include "egoflow/egoflow.hpp"
#include "egoflow/runtime/estimate_csv.hpp"
#include "egoflow/runtime/recording_sources.hpp"
#include "egoflow/version.hpp"
#include "scoring.hpp"
#ifdef EGOFLOW_PY_HAVE_FFMPEG
#include "egoflow/ffmpeg/replay_source.hpp"
#endif
#ifdef EGOFLOW_PY_HAVE_OPENCV
#include "egoflow/opencv/frame_source.hpp"
#endif

namespace py = pybind11;
using namespace egoflow;

namespace {

// The estimate CSV's columns, by name, in its order.
std::vector<std::string> estimate_columns() {
  std::string h = runtime::estimate_header();
  if (!h.empty() && h.back() == '\n') h.pop_back();
  std::vector<std::string> cols;
  for (std::size_t a = 0, b; a <= h.size(); a = b + 1) {
    b = h.find(',', a);
    if (b == std::string::npos) b = h.size();
    cols.push_back(h.substr(a, b - a));
  }
  return cols;
}

py::dict replay(const std::string& path, const std::string& source, bool single_precision, bool use_gyro, bool use_attitude,
                double fixed_height_m) {
  runtime::ReplayOptions opt;
  opt.source = source;
  opt.single_precision = single_precision;
  opt.use_gyro = use_gyro;
  opt.use_attitude = use_attitude;
  opt.fixed_height_m = fixed_height_m;
  if (source == "h264") {
#ifdef EGOFLOW_PY_HAVE_FFMPEG
    opt.source_factory = ffmpeg::h264_replay_source();
#else
    throw py::value_error("source 'h264': this build has no ffmpeg component");
#endif
  } else if (source == "frames") {
#ifdef EGOFLOW_PY_HAVE_OPENCV
    opt.source_factory = opencv::frames_replay_source();
#else
    throw py::value_error("source 'frames': this build has no opencv component");
#endif
  } else if (source != "vectors") {
    throw py::value_error("source '" + source + "': expected vectors, h264 or frames");
  }
  // Each row as the CSV writes it, then parsed: the arrays hold exactly what `egoflow replay
  // --output` holds, to the last bit.
  const std::vector<std::string> cols = estimate_columns();
  std::vector<std::vector<double>> num(cols.size());
  std::vector<std::string> status;
  runtime::RunSummary summary;
  {
    py::gil_scoped_release nogil;
    char row[512];
    summary = runtime::replay(path, opt, [&](const EgoMotionEstimate& e) {
      runtime::format_estimate_row(row, sizeof row, e);
      char* p = row;
      for (std::size_t c = 0; c < cols.size(); ++c) {
        char* end = std::strchr(p, c + 1 < cols.size() ? ',' : '\n');
        if (!end) end = p + std::strlen(p);
        if (cols[c] == "status")
          status.emplace_back(p, std::size_t(end - p));
        else
          num[c].push_back(std::strtod(p, nullptr));
        p = end + 1;
      }
    });
  }
  py::dict out;
  for (std::size_t c = 0; c < cols.size(); ++c) {
    if (cols[c] == "status") {
      out["status"] = py::array(py::cast(status));
    } else if (cols[c] == "valid") {
      py::array_t<bool> a(py::ssize_t(num[c].size()));
      auto m = a.mutable_unchecked<1>();
      for (py::ssize_t i = 0; i < a.shape(0); ++i) m(i) = num[c][std::size_t(i)] != 0;
      out["valid"] = a;
    } else {
      out[py::str(cols[c])] = py::array_t<double>(py::ssize_t(num[c].size()), num[c].data());
    }
  }
  py::list warnings;
  for (const auto& w : summary.warnings) warnings.append(w);
  out.attr("__setitem__")("_warnings", warnings);
  return out;
}

std::vector<double> column(const py::dict& d, const char* name) {
  if (!d.contains(name)) throw py::key_error(std::string("estimates: no column '") + name + "'");
  auto a = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(d[name]);
  if (!a || a.ndim() != 1) throw py::value_error(std::string("estimates['") + name + "']: expected a 1-D numeric array");
  return std::vector<double>(a.data(), a.data() + a.size());
}

py::dict score(const std::string& path, const py::dict& est) {
  const char* names[] = {"t_s", "vx_mps", "vy_mps", "yaw_rate_rps", "x_m", "y_m", "yaw_rad", "valid"};
  std::vector<std::vector<double>> c;
  for (const char* n : names) c.push_back(column(est, n));
  for (const auto& v : c)
    if (v.size() != c[0].size()) throw py::value_error("estimates: columns of different lengths");
  std::vector<tool::EstimateRow> rows(c[0].size());
  for (std::size_t i = 0; i < rows.size(); ++i)
    rows[i] = {c[0][i], c[1][i], c[2][i], c[3][i], c[4][i], c[5][i], c[6][i], c[7][i] != 0};
  const tool::Score s = tool::score(recorded::read_truth(path + "/truth.csv"), rows);
  py::dict d;
  d["pairs"] = s.pairs;
  d["valid"] = s.valid;
  d["matched"] = s.matched;
  d["mean_velocity_error_mps"] = s.mean_velocity_error_mps;
  d["std_velocity_error_mps"] = s.std_velocity_error_mps;
  d["yaw_rate_rms_dps"] = s.yaw_rate_rms_dps;
  d["final_position_error_m"] = s.final_position_error_m;
  d["final_position_error_pct"] = s.final_position_error_pct();
  d["path_length_m"] = s.path_length_m;
  return d;
}

// (N, 2) float32 or float64 arrays (any layout: copied into the field) → a fit.
template <class Model, class Fit>
py::dict fit(py::array cur, py::array prev, py::object weights, double max_error_px, double confidence,
             std::size_t max_iterations, std::uint64_t seed, Fit&& fit_fn) {
  auto as2 = [](py::array a, const char* what) {
    auto d = py::array_t<double, py::array::forcecast>::ensure(a);
    if (!d || d.ndim() != 2 || d.shape(1) != 2)
      throw py::value_error(std::string(what) + ": expected an (N, 2) array of numbers");
    return d;
  };
  const auto c = as2(cur, "cur_xy"), p = as2(prev, "prev_xy");
  if (c.shape(0) != p.shape(0)) throw py::value_error("cur_xy and prev_xy: different numbers of points");
  const std::size_t n = std::size_t(c.shape(0));
  std::vector<double> w(n, 1.0);
  if (!weights.is_none()) {
    auto wa = py::array_t<double, py::array::forcecast>::ensure(weights);
    if (!wa || wa.ndim() != 1 || std::size_t(wa.shape(0)) != n) throw py::value_error("weights: expected N numbers");
    for (std::size_t i = 0; i < n; ++i) w[i] = wa.at(py::ssize_t(i));
  }
  std::vector<MotionVector<double>> mv(n);
  auto cu = c.template unchecked<2>();
  auto pu = p.template unchecked<2>();
  for (std::size_t i = 0; i < n; ++i) {
    mv[i].centre_px = {cu(py::ssize_t(i), 0), cu(py::ssize_t(i), 1)};
    mv[i].displacement_px = Eigen::Vector2d(pu(py::ssize_t(i), 0), pu(py::ssize_t(i), 1)) - mv[i].centre_px;
    mv[i].weight = w[i];
  }
  RansacOptions opt;
  opt.max_error_px = max_error_px;
  opt.confidence = confidence;
  opt.max_iterations = max_iterations;
  opt.seed = seed;
  FieldFitWorkspace<double> ws(std::max<std::size_t>(n, 1));
  py::dict d;
  {
    auto r = [&] {
      py::gil_scoped_release nogil;
      return fit_fn(MotionFieldView<double>(mv.data(), n, 0.0), opt, ws);
    }();
    py::array_t<bool> mask{py::ssize_t(n)};
    auto m = mask.template mutable_unchecked<1>();
    for (std::size_t i = 0; i < n; ++i) m(py::ssize_t(i)) = i < r.inlier_mask.size() && r.inlier_mask[i] != 0;
    d["status"] = to_string(r.status);
    d["ok"] = r.ok();
    d["translation"] = py::make_tuple(r.model.translation().x(), r.model.translation().y());
    d["angle_rad"] = r.model.angle();
    if constexpr (Model::dof == 4) d["scale"] = r.model.scale();
    d["inliers"] = mask;
    d["num_inliers"] = r.num_inliers;
    d["iterations"] = r.iterations;
    d["residual_rms_px"] = r.residual_rms;
    py::array_t<double> cov({py::ssize_t(Model::dof), py::ssize_t(Model::dof)});
    auto cm = cov.mutable_unchecked<2>();
    for (int i = 0; i < Model::dof; ++i)
      for (int j = 0; j < Model::dof; ++j) cm(i, j) = r.covariance(i, j);
    d["covariance"] = cov;
  }
  return d;
}

template <class Row>
py::dict columns_of(const std::vector<std::string>& names, const std::vector<Row>& rows) {
  py::dict d;
  for (std::size_t c = 0; c < names.size(); ++c) {
    py::array_t<double> a(py::ssize_t(rows.size()));
    auto m = a.mutable_unchecked<1>();
    for (std::size_t i = 0; i < rows.size(); ++i) m(py::ssize_t(i)) = rows[i][c];
    d[py::str(names[c])] = a;
  }
  return d;
}

py::dict read_recording(const std::string& path) {
  py::dict d;
  const CameraModel<double> cam = recorded::read_camera_yaml(path + "/camera.yaml");
  py::dict c;
  c["width_px"] = cam.width_px;
  c["height_px"] = cam.height_px;
  c["fps"] = cam.fps;
  d["camera"] = c;
  const std::vector<double> t = recorded::read_frames_pts(path + "/frames.pts");
  d["frame_t_s"] = py::array_t<double>(py::ssize_t(t.size()), t.data());
  auto csv = [&](const char* file, const std::vector<std::string>& header) -> py::object {
    const std::string p = path + "/" + file;
    if (!recorded::file_exists(p)) return py::none();
    recorded::CsvReader r(p, header);
    std::vector<std::vector<double>> rows;
    for (std::vector<double> v; r.next(v);) rows.push_back(v);
    return columns_of(header, rows);
  };
  d["gyro"] = csv("gyro.csv", recorded::gyro_header());
  d["range"] = csv("range.csv", recorded::range_header());
  d["attitude"] = csv("attitude.csv", recorded::attitude_header());
  d["truth"] = csv("truth.csv", recorded::truth_header());
  return d;
}

}  // namespace

PYBIND11_MODULE(egoflow, m) {
  m.doc() = "egoflow: camera ego-motion from macroblock motion vectors (replay, score, robust fits, recordings)";
  m.attr("__version__") = std::to_string(EGOFLOW_VERSION_MAJOR) + "." + std::to_string(EGOFLOW_VERSION_MINOR) + "." +
                          std::to_string(EGOFLOW_VERSION_PATCH);
  py::register_exception<recorded::FormatError>(m, "FormatError", PyExc_ValueError);
  py::register_exception<runtime::SourceError>(m, "SourceError", PyExc_ValueError);
  m.def("replay", &replay, py::arg("path"), py::arg("source") = "vectors", py::arg("single_precision") = false,
        py::arg("use_gyro") = true, py::arg("use_attitude") = true, py::arg("fixed_height_m") = 0.0,
        "Runs the pipeline over a recording directory; returns the estimate CSV's columns as 1-D arrays\n"
        "(the same names and, to the last bit, the same values as `egoflow replay --output`).\n"
        "source: 'vectors' (vectors.bin), 'h264' (video.h264's vectors), 'frames' (block matching).");
  m.def("score", &score, py::arg("path"), py::arg("estimates"),
        "Scores estimates (a dict of arrays as replay() returns) against path/truth.csv.");
  m.def(
      "fit_field_se2",
      [](py::array cur, py::array prev, py::object w, double e, double conf, std::size_t it, std::uint64_t seed) {
        return fit<SE2d>(cur, prev, w, e, conf, it, seed,
                         [](const auto& f, const RansacOptions& o, auto& ws) { return fit_field_se2(f, o, ws); });
      },
      py::arg("cur_xy"), py::arg("prev_xy"), py::arg("weights") = py::none(), py::arg("max_error_px") = 2.0,
      py::arg("confidence") = 0.999, py::arg("max_iterations") = 2000, py::arg("seed") = RansacOptions{}.seed,
      "Robust rigid fit prev ≈ R(angle)·cur + translation over (N, 2) arrays (float32 or float64, any layout:\n"
      "copied). Returns a dict: status, ok, translation, angle_rad, inliers (bool array), num_inliers,\n"
      "iterations, residual_rms_px, covariance (tx, ty, θ).");
  m.def(
      "fit_field_sim2",
      [](py::array cur, py::array prev, py::object w, double e, double conf, std::size_t it, std::uint64_t seed) {
        return fit<Sim2d>(cur, prev, w, e, conf, it, seed,
                          [](const auto& f, const RansacOptions& o, auto& ws) { return fit_field_sim2(f, o, ws); });
      },
      py::arg("cur_xy"), py::arg("prev_xy"), py::arg("weights") = py::none(), py::arg("max_error_px") = 2.0,
      py::arg("confidence") = 0.999, py::arg("max_iterations") = 2000, py::arg("seed") = RansacOptions{}.seed,
      "As fit_field_se2 with a scale: prev ≈ s·R(angle)·cur + translation; adds 'scale'.");
  m.def(
      "to_pandas",
      [](const py::dict& d) {
        py::dict cols;
        for (auto item : d)
          if (py::str(item.first).cast<std::string>().rfind('_', 0) != 0) cols[item.first] = item.second;
        return py::module_::import("pandas").attr("DataFrame")(cols);
      },
      py::arg("columns"), "A dict of arrays (replay()'s) as a pandas DataFrame (needs pandas: python3-pandas).");
  m.def("read_recording", &read_recording, py::arg("path"),
        "A recording directory as arrays: camera, frame_t_s, gyro, range, attitude, truth (None when absent).");
}
