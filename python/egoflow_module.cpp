// egoflow's Python module: the library for people who analyse flights on the desktop. NumPy in
// and out; the GIL is released while C++ works; errors are Python exceptions carrying the C++
// message (file, line, what was expected).
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <cstdlib>
#include <cstring>
#include <memory>
#include <string>
#include <vector>

#include "egoflow/egoflow.hpp"
#include "egoflow/runtime/estimate_csv.hpp"
#include "egoflow/runtime/options.hpp"
#include "egoflow/runtime/recording_sources.hpp"
#include "egoflow/version.hpp"
#include "scoring.hpp"
#ifdef EGOFLOW_PY_HAVE_FFMPEG
#include "egoflow/ffmpeg/replay_source.hpp"
#endif
#ifdef EGOFLOW_PY_HAVE_OPENCV
#include "egoflow/opencv/block_matcher.hpp"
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

// egoflow.RecordingCutWarning (a UserWarning), set up by the module.
PyObject* g_cut_warning = nullptr;

// A recording cut at its end is replayed, and said so through Python's warnings (filterable,
// turnable into errors with `warnings.simplefilter("error", egoflow.RecordingCutWarning)`).
void warn_cut(const std::string& text) {
  if (text.empty()) return;
  if (PyErr_WarnEx(g_cut_warning ? g_cut_warning : PyExc_UserWarning, text.c_str(), 1) != 0) throw py::error_already_set();
}

// The module's motion sources: the recording stand-ins and the components this build has (a
// scheme it lacks says so through the registry's "this program has not added ...").
std::shared_ptr<const runtime::SourceRegistry> python_sources() {
  static const std::shared_ptr<const runtime::SourceRegistry> reg = runtime::registry_with({
#ifdef EGOFLOW_PY_HAVE_FFMPEG
      ffmpeg::add_sources,
#endif
#ifdef EGOFLOW_PY_HAVE_OPENCV
      opencv::add_sources,
#endif
  });
  return reg;
}

// Python's keywords for the option table (runtime::estimator_options()): each converted, checked
// and applied in the table's order; an unknown one is a TypeError listing the known ones.
runtime::ReplayOptions options_from(const py::kwargs& kw, bool estimator_only, const std::string& what) {
  using runtime::OptionKind;
  std::string names;
  for (const auto& o : runtime::estimator_options())
    if (!(estimator_only && o.replay_only)) names += (names.empty() ? "" : ", ") + o.name;
  for (const auto& item : kw) {
    const std::string k = py::str(item.first);
    const auto* o = runtime::find_estimator_option(k);
    if (!o || (estimator_only && o->replay_only))
      throw py::type_error(what + "() got an unexpected keyword argument '" + k + "' (options: " + names + ")");
  }
  runtime::ReplayOptions opt;
  std::vector<std::string> given;
  for (const auto& o : runtime::estimator_options()) {
    if (!kw.contains(o.name)) continue;
    const py::object v = kw[py::str(o.name)];
    runtime::OptionValue val;
    const auto wrong = [&] {
      return py::type_error(o.name + ": expected " + runtime::expected_text(o) + ", found " +
                            std::string(py::str(py::type::of(v).attr("__name__"))));
    };
    switch (o.kind) {
      case OptionKind::number:
        if (py::isinstance<py::str>(v) || py::isinstance<py::bool_>(v) || !PyNumber_Check(v.ptr())) throw wrong();
        val.numbers = {v.cast<double>()};
        break;
      case OptionKind::boolean:
        if (py::isinstance<py::str>(v)) throw wrong();
        val.boolean = v.cast<bool>();
        break;
      case OptionKind::choice:
        if (!py::isinstance<py::str>(v)) throw wrong();
        val.text = v.cast<std::string>();
        break;
      case OptionKind::numbers: {
        if (py::isinstance<py::str>(v)) throw wrong();
        const auto a = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(v);
        if (!a) throw wrong();
        val.numbers.assign(a.data(), a.data() + a.size());
        break;
      }
    }
    const std::string bad = runtime::check_option(o, val);
    if (!bad.empty()) throw py::value_error(o.name + ": " + bad);
    o.apply(opt, val);
    given.push_back(o.name);
  }
  const std::string bad = runtime::check_options(opt, given);
  if (!bad.empty()) throw py::value_error(bad);
  return opt;
}

// The options' lines of a docstring: "name (unit, default X): help".
std::string options_doc(bool estimator_only) {
  const runtime::ReplayOptions defaults;
  std::string d;
  for (const auto& o : runtime::estimator_options()) {
    if (estimator_only && o.replay_only) continue;
    d += "\n  " + o.name + " (" + (o.unit.empty() ? "" : o.unit + ", ") + "default " + runtime::to_string(o, o.get(defaults)) +
         "): " + o.help;
  }
  return d;
}

py::dict replay(const std::string& path, const std::string& source, const py::kwargs& options) {
  runtime::ReplayOptions opt = options_from(options, false, "replay");
  opt.source = source;
  opt.sources = python_sources();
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
  for (const auto& w : summary.warnings) {
    warnings.append(w);
    if (w.rfind("recording cut: ", 0) == 0) warn_cut(w);
  }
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
  std::vector<scoring::EstimateRow> rows(c[0].size());
  for (std::size_t i = 0; i < rows.size(); ++i)
    rows[i] = {c[0][i], c[1][i], c[2][i], c[3][i], c[4][i], c[5][i], c[6][i], c[7][i] != 0};
  const scoring::Score s = scoring::score(recorded::read_truth(path + "/truth.csv"), rows);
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

// An Eigen matrix as a new (rows, cols) float64 array.
template <class M>
py::array_t<double> matrix_array(const M& m) {
  py::array_t<double> a({py::ssize_t(m.rows()), py::ssize_t(m.cols())});
  auto u = a.template mutable_unchecked<2>();
  for (py::ssize_t i = 0; i < a.shape(0); ++i)
    for (py::ssize_t j = 0; j < a.shape(1); ++j) u(i, j) = m(i, j);
  return a;
}

// An (N, 2) array of numbers as float64 (any dtype or layout: converted, copied only when needed).
py::array_t<double, py::array::forcecast> as_n2(const py::object& o, const char* what) {
  auto d = py::array_t<double, py::array::forcecast>::ensure(o);
  if (!d || d.ndim() != 2 || d.shape(1) != 2) throw py::value_error(std::string(what) + ": expected an (N, 2) array of numbers");
  return d;
}

// (N, 2) float32 or float64 arrays (any layout: copied into the field) → a fit.
template <class Model, class Fit>
py::dict fit(py::array cur, py::array prev, py::object weights, double max_error_px, double confidence,
             std::size_t max_iterations, std::uint64_t seed, Fit&& fit_fn) {
  const auto c = as_n2(cur, "cur_xy"), p = as_n2(prev, "prev_xy");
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
    d["covariance"] = matrix_array(r.covariance);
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
  // As replay() reads it: a recording cut at its end gives its whole records and one warning.
  recorded::RecordingIndex ix = recorded::index_recording(path, recorded::file_exists(path + "/vectors.bin"));
  const CameraModel<double>& cam = ix.camera;
  py::dict c;
  c["width_px"] = cam.width_px;
  c["height_px"] = cam.height_px;
  c["fps"] = cam.fps;
  d["camera"] = c;
  const std::vector<double>& t = ix.frame_times_s;
  d["frame_t_s"] = py::array_t<double>(py::ssize_t(t.size()), t.data());
  auto csv = [&](const char* file, const std::vector<std::string>& header) -> py::object {
    const std::string p = path + "/" + file;
    if (!recorded::file_exists(p)) return py::none();
    recorded::CsvReader r(p, header, &ix.cut);
    std::vector<std::vector<double>> rows;
    for (std::vector<double> v; r.next(v);) rows.push_back(v);
    return columns_of(header, rows);
  };
  d["gyro"] = csv("gyro.csv", recorded::gyro_header());
  d["range"] = csv("range.csv", recorded::range_header());
  d["attitude"] = csv("attitude.csv", recorded::attitude_header());
  d["truth"] = csv("truth.csv", recorded::truth_header());
  d["gyro_calibration"] = py::none();
  if (recorded::file_exists(path + "/gyro_calibration.csv")) {
    const recorded::RecordedGyroCalibration g = recorded::read_gyro_calibration(path + "/gyro_calibration.csv");
    py::dict gd;
    gd["bias_rps"] = py::make_tuple(g.bias_rps.x(), g.bias_rps.y(), g.bias_rps.z());
    gd["bias_sigma_rps"] = g.bias_sigma_rps;
    d["gyro_calibration"] = gd;
  }
  warn_cut(ix.warning());
  return d;
}

// ------------------------------------------------------------------ the estimator, frame by frame

// A 1-D float64 view of a scalar or an array (copied only when the dtype or layout needs it).
py::array_t<double, py::array::c_style | py::array::forcecast> as1(const py::object& o, const char* what) {
  auto a = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(o);
  if (!a) throw py::value_error(std::string(what) + ": expected a number or a 1-D array of numbers");
  if (a.ndim() == 0) a = a.reshape({py::ssize_t(1)});
  if (a.ndim() != 1)
    throw py::value_error(std::string(what) + ": expected a number or a 1-D array, got " + std::to_string(a.ndim()) +
                          " dimensions");
  return a;
}

std::vector<py::array_t<double, py::array::c_style | py::array::forcecast>> columns_of_args(
    std::initializer_list<std::pair<const py::object*, const char*>> args) {
  std::vector<py::array_t<double, py::array::c_style | py::array::forcecast>> cols;
  for (const auto& [o, name] : args) cols.push_back(as1(*o, name));
  for (const auto& c : cols)
    if (c.shape(0) != cols[0].shape(0))
      throw py::value_error("samples: arrays of different lengths (" + std::to_string(cols[0].shape(0)) + " and " +
                            std::to_string(c.shape(0)) + ")");
  return cols;
}

py::dict estimate_dict(const EgoMotionEstimate& e) {
  py::dict d;
  d["t_s"] = e.t_s;
  d["dt_s"] = e.dt_s;
  d["status"] = to_string(e.status);
  d["valid"] = e.valid;
  d["flags"] = e.flags;
  d["vx_mps"] = e.velocity_mps.x();
  d["vy_mps"] = e.velocity_mps.y();
  d["vz_mps"] = e.vz_mps;
  d["yaw_rate_rps"] = e.yaw_rate_rps;
  d["vision_yaw_rate_rps"] = e.vision_yaw_rate_rps;
  d["gyro_yaw_rate_rps"] = e.gyro_yaw_rate_rps;
  d["velocity_cov"] = matrix_array(e.velocity_cov);
  d["height_m"] = e.height_m;
  d["quality"] = e.quality;
  d["vectors"] = e.vectors;
  d["inliers"] = e.inliers;
  d["residual_rms_px"] = e.residual_rms_px;
  d["x_m"] = e.x_m;
  d["y_m"] = e.y_m;
  d["yaw_rad"] = e.yaw_rad;
  d["roll_rad"] = e.roll_rad;
  d["pitch_rad"] = e.pitch_rad;
  d["gyro_bias_rps"] = py::make_tuple(e.gyro_bias_rps.x(), e.gyro_bias_rps.y(), e.gyro_bias_rps.z());
  d["gyro_delta_rad"] = py::make_tuple(e.gyro_delta_rad.x(), e.gyro_delta_rad.y(), e.gyro_delta_rad.z());
  d["ground_tilt_rad"] = py::make_tuple(e.ground_tilt_rad.x(), e.ground_tilt_rad.y());
  d["encoder_sigma_px"] = e.encoder_sigma_px;
  d["outlier_share"] = e.outlier_share;
  d["yaw_sigma_rad"] = e.yaw_sigma_rad;
  return d;
}

Status parse_status(const std::string& s) {
  for (int i = 0; i <= int(Status::bad_frame); ++i)
    if (s == to_string(Status(i))) return Status(i);
  throw py::value_error("reason '" + s + "': not a status name (e.g. no_consensus, intra_frame, dropped_frame)");
}

// The raspivid -x layout as a NumPy dtype: {int8 x; int8 y; uint16 sad} per macroblock.
py::dtype raspivid_dtype() {
  py::list fields;
  fields.append(py::make_tuple("x", "i1"));
  fields.append(py::make_tuple("y", "i1"));
  fields.append(py::make_tuple("sad", "<u2"));
  return py::dtype::from_args(fields);
}

/// EgoMotionEstimator<float|double> behind one Python class; the sensors in time order, a field per frame.
class PyEstimator {
 public:
  /// The options (the table's: options_from()) with this camera.
  PyEstimator(const CameraModel<double>& cam, const runtime::ReplayOptions& options)
      : cam_(cam), layout_(InlineVectorLayout::h264(cam.width_px, cam.height_px)) {
    if (!cam.valid()) throw py::value_error("camera: not a valid camera model (size and focal lengths must be positive)");
    EgoMotionOptions o = options.estimator;
    o.camera = cam;
    const bool single_precision = options.single_precision;
    o.max_vectors = std::max(o.max_vectors, layout_.max_partition_vectors());
    if (single_precision)
      f_ = std::make_unique<EgoMotionEstimator<float>>(o);
    else
      d_ = std::make_unique<EgoMotionEstimator<double>>(o);
    // Partitions go to the estimator in its own precision: one buffer, of that type.
    if (single_precision)
      vectors_f_.resize(o.max_vectors);
    else
      vectors_.resize(o.max_vectors);
  }

  std::size_t add_gyro(const py::object& t, const py::object& wx, const py::object& wy, const py::object& wz) {
    const auto c = columns_of_args({{&t, "t_s"}, {&wx, "wx_rps"}, {&wy, "wy_rps"}, {&wz, "wz_rps"}});
    std::size_t taken = 0;
    for (py::ssize_t i = 0; i < c[0].shape(0); ++i) {
      GyroSample s;
      s.t_s = c[0].at(i);
      s.rate_rps = {c[1].at(i), c[2].at(i), c[3].at(i)};
      taken += f_ ? f_->add_gyro(s) : d_->add_gyro(s);
    }
    return taken;
  }
  std::size_t add_range(const py::object& t, const py::object& r) {
    const auto c = columns_of_args({{&t, "t_s"}, {&r, "range_m"}});
    std::size_t taken = 0;
    for (py::ssize_t i = 0; i < c[0].shape(0); ++i) {
      const RangeSample s{c[0].at(i), c[1].at(i), RangeStatus::good};
      taken += f_ ? f_->add_range(s) : d_->add_range(s);
    }
    return taken;
  }
  std::size_t add_attitude(const py::object& t, const py::object& roll, const py::object& pitch) {
    const auto c = columns_of_args({{&t, "t_s"}, {&roll, "roll_rad"}, {&pitch, "pitch_rad"}});
    std::size_t taken = 0;
    for (py::ssize_t i = 0; i < c[0].shape(0); ++i) {
      const AttitudeSample s{c[0].at(i), c[1].at(i), c[2].at(i)};
      taken += f_ ? f_->add_attitude(s) : d_->add_attitude(s);
    }
    return taken;
  }

  /// field: None (no measurement: `reason`), a raspivid frame ((rows, cols+1) of raspivid_dtype, or
  /// its bytes as uint8), nothing else; partitions go through update_vectors().
  py::dict update(double t_s, const py::object& field, const std::string& reason) {
    if (field.is_none())
      return estimate_dict(f_ ? f_->update_without_field(t_s, parse_status(reason))
                              : d_->update_without_field(t_s, parse_status(reason)));
    // C order as it is, or a copy when the array is strided (NumPy converts only when it must).
    const py::array a = py::array::ensure(field, py::array::c_style);
    if (!a) throw py::value_error("field: expected a NumPy array in the raspivid layout, or None");
    const std::size_t rows = std::size_t(layout_.mb_rows()), cols = std::size_t(layout_.mb_cols()) + 1;
    const std::size_t need = layout_.bytes_per_frame();
    const bool structured = a.dtype().equal(record_dtype_);
    if (structured) {
      if (std::size_t(a.size()) != rows * cols ||
          (a.ndim() == 2 && (std::size_t(a.shape(0)) != rows || std::size_t(a.shape(1)) != cols)))
        throw py::value_error("field: expected (" + std::to_string(rows) + ", " + std::to_string(cols) +
                              ") raspivid records for a " + std::to_string(cam_.width_px) + "x" + std::to_string(cam_.height_px) +
                              " camera, got " + std::to_string(a.size()) + " records");
    } else if (a.dtype().kind() == 'u' && a.itemsize() == 1) {
      if (std::size_t(a.size()) != need)
        throw py::value_error("field: expected " + std::to_string(need) + " bytes (a raspivid frame for a " +
                              std::to_string(cam_.width_px) + "x" + std::to_string(cam_.height_px) + " camera), got " +
                              std::to_string(a.size()));
    } else {
      throw py::value_error(
          "field: expected dtype egoflow.raspivid_dtype ({x: int8, y: int8, sad: uint16}) or uint8 bytes, got " +
          std::string(py::str(a.dtype())));
    }
    const auto* bytes = static_cast<const std::uint8_t*>(a.data());
    return estimate_dict(f_ ? f_->update(InlineVectorFieldView<float>(bytes, layout_, t_s))
                            : d_->update(InlineVectorFieldView<double>(bytes, layout_, t_s)));
  }

  /// Sub-pixel partitions (an H.264 decoder's, a block matcher's): centres and displacements
  /// (current → previous) as (N, 2) arrays, optional weights and sizes.
  py::dict update_vectors(double t_s, const py::object& centre_xy, const py::object& displacement_xy, const py::object& weights,
                          const py::object& size_px) {
    const auto c = as_n2(centre_xy, "centre_xy"), dsp = as_n2(displacement_xy, "displacement_xy");
    const std::size_t n = std::size_t(c.shape(0));
    if (std::size_t(dsp.shape(0)) != n) throw py::value_error("centre_xy and displacement_xy: different numbers of vectors");
    const std::size_t capacity = f_ ? vectors_f_.size() : vectors_.size();
    if (n > capacity)
      throw py::value_error("field: " + std::to_string(n) + " vectors, more than the estimator's " + std::to_string(capacity));
    py::array_t<double, py::array::forcecast> w, sz;
    const bool have_w = !weights.is_none(), have_sz = !size_px.is_none();
    if (have_w) {
      w = py::array_t<double, py::array::forcecast>::ensure(weights);
      if (!w || w.ndim() != 1 || std::size_t(w.shape(0)) != n) throw py::value_error("weights: expected N numbers");
    }
    if (have_sz) {
      sz = py::array_t<double, py::array::forcecast>::ensure(size_px);
      if (!sz || sz.ndim() != 2 || std::size_t(sz.shape(0)) != n || sz.shape(1) != 2)
        throw py::value_error("size_px: expected an (N, 2) array of block widths and heights");
    }
    for (std::size_t i = 0; i < n; ++i) {
      const auto k = py::ssize_t(i);
      MotionVector<double> v;
      v.centre_px = {c.at(k, 0), c.at(k, 1)};
      v.displacement_px = {dsp.at(k, 0), dsp.at(k, 1)};
      if (have_w) v.weight = w.at(k);
      if (have_sz) {
        v.width_px = std::uint16_t(sz.at(k, 0));
        v.height_px = std::uint16_t(sz.at(k, 1));
      }
      if (f_)
        vectors_f_[i] = v.cast<float>();
      else
        vectors_[i] = v;
    }
    return estimate_dict(f_ ? f_->update(MotionFieldView<float>(vectors_f_.data(), n, t_s))
                            : d_->update(MotionFieldView<double>(vectors_.data(), n, t_s)));
  }

  void reset() {
    if (f_) f_->reset();
    if (d_) d_->reset();
  }
  bool single_precision() const { return bool(f_); }
  const CameraModel<double>& camera() const { return cam_; }

 private:
  CameraModel<double> cam_;
  InlineVectorLayout layout_;
  std::unique_ptr<EgoMotionEstimator<float>> f_;
  std::unique_ptr<EgoMotionEstimator<double>> d_;
  std::vector<MotionVector<double>> vectors_;
  std::vector<MotionVector<float>> vectors_f_;
  py::dtype record_dtype_ = raspivid_dtype();
};

#ifdef EGOFLOW_PY_HAVE_OPENCV
// Two grey images (2-D uint8; any layout: a strided one is read through its stride) → the field.
struct PyMatcher {
  opencv::BlockMatcher bm;
  int width_px = 0, height_px = 0;       // the size it is configured for
  std::vector<MotionVector<float>> out;  // sized with the configuration, reused by every match
  std::vector<opencv::BlockStatus> status;
};

py::dict match_blocks(PyMatcher& pm, const py::array& prev, const py::array& curr) {
  opencv::BlockMatcher& bm = pm.bm;
  auto grey = [](const py::array& a, const char* what) {
    if (a.ndim() != 2 || a.dtype().kind() != 'u' || a.itemsize() != 1)
      throw py::value_error(std::string(what) + ": expected a 2-D uint8 grey image, got " + std::to_string(a.ndim()) + "-D " +
                            std::string(py::str(a.dtype())));
    if (a.strides(1) != 1)
      throw py::value_error(std::string(what) + ": its columns must be adjacent in memory (np.ascontiguousarray)");
    opencv::GreyImage g;
    g.data = static_cast<const std::uint8_t*>(a.data());
    g.height_px = int(a.shape(0));
    g.width_px = int(a.shape(1));
    g.stride_bytes = a.strides(0);
    return g;
  };
  const opencv::GreyImage p = grey(prev, "prev"), c = grey(curr, "curr");
  if (p.width_px != c.width_px || p.height_px != c.height_px) throw py::value_error("prev and curr: different sizes");
  Status st;
  std::vector<MotionVector<float>>& out = pm.out;
  std::vector<opencv::BlockStatus>& bs = pm.status;
  {
    py::gil_scoped_release nogil;
    st = Status::ok;
    if (pm.width_px != c.width_px || pm.height_px != c.height_px) {
      st = bm.configure(c.width_px, c.height_px);
      pm.width_px = st == Status::ok ? c.width_px : 0;
      pm.height_px = st == Status::ok ? c.height_px : 0;
    }
    out.resize(bm.blocks());
    bs.resize(bm.blocks());
    if (st == Status::ok)
      st = bm.match(p, c, Span<MotionVector<float>>(out.data(), out.size()), Span<opencv::BlockStatus>(bs.data(), bs.size()));
  }
  if (st != Status::ok)
    throw py::value_error(std::string("block matcher: ") + to_string(st) + " (" + std::to_string(c.width_px) + "x" +
                          std::to_string(c.height_px) + " frames, " + std::to_string(bm.options().block_px) + "-px blocks)");
  const auto n = py::ssize_t(out.size());
  py::array_t<double> centre({n, py::ssize_t(2)}), disp({n, py::ssize_t(2)});
  py::array_t<bool> valid(n);
  py::array_t<std::uint32_t> sad(n);
  py::list status;
  auto cm = centre.mutable_unchecked<2>();
  auto dm = disp.mutable_unchecked<2>();
  auto vm = valid.mutable_unchecked<1>();
  auto sm = sad.mutable_unchecked<1>();
  for (py::ssize_t i = 0; i < n; ++i) {
    const auto& v = out[std::size_t(i)];
    cm(i, 0) = v.centre_px.x();
    cm(i, 1) = v.centre_px.y();
    dm(i, 0) = v.displacement_px.x();
    dm(i, 1) = v.displacement_px.y();
    vm(i) = v.valid;
    sm(i) = v.sad;
    status.append(opencv::to_string(bs[std::size_t(i)]));
  }
  py::dict d;
  d["centre_xy"] = centre;
  d["displacement_xy"] = disp;
  d["valid"] = valid;
  d["sad"] = sad;
  d["status"] = py::array(status);
  d["rows"] = bm.rows();
  d["cols"] = bm.cols();
  d["noise_sigma"] = bm.stats().noise_sigma;
  return d;
}
#endif

}  // namespace

PYBIND11_MODULE(egoflow, m) {
  m.doc() = "egoflow: camera ego-motion from macroblock motion vectors (replay, score, robust fits, recordings)";
  m.attr("__version__") = std::to_string(EGOFLOW_VERSION_MAJOR) + "." + std::to_string(EGOFLOW_VERSION_MINOR) + "." +
                          std::to_string(EGOFLOW_VERSION_PATCH);
  py::register_exception<recorded::FormatError>(m, "FormatError", PyExc_ValueError);
  py::register_exception<runtime::SourceError>(m, "SourceError", PyExc_ValueError);
  g_cut_warning = PyErr_NewExceptionWithDoc("egoflow.RecordingCutWarning",
                                            "A recording cut at its end (a power loss while recording) was read as far "
                                            "as its files agree.",
                                            PyExc_UserWarning, nullptr);
  if (!g_cut_warning) throw py::error_already_set();
  m.attr("RecordingCutWarning") = py::handle(g_cut_warning);
  m.def("replay", &replay, py::arg("path"), py::arg("source") = "vectors",
        ("Runs the pipeline over a recording directory; returns the estimate CSV's columns as 1-D arrays\n"
         "(the same names and, to the last bit, the same values as `egoflow replay --output` with the same\n"
         "options). source: 'vectors' (vectors.bin), 'h264' (video.h264's vectors), 'frames' (block\n"
         "matching), or any of them with a file ('h264:other.h264'). Options, by keyword (estimator_options()):" +
         options_doc(false))
            .c_str());
  m.def(
      "estimator_options",
      [] {
        const runtime::ReplayOptions defaults;
        py::list out;
        for (const auto& o : runtime::estimator_options()) {
          const runtime::OptionValue v = o.get(defaults);
          py::object def;
          switch (o.kind) {
            case runtime::OptionKind::number:
              def = py::float_(v.numbers[0]);
              break;
            case runtime::OptionKind::boolean:
              def = py::bool_(v.boolean);
              break;
            case runtime::OptionKind::choice:
              def = py::str(v.text);
              break;
            case runtime::OptionKind::numbers:
              def = py::cast(v.numbers);
              break;
          }
          py::dict d;
          d["name"] = o.name;
          d["unit"] = o.unit;
          d["help"] = o.help;
          d["default"] = def;
          d["replay_only"] = o.replay_only;
          out.append(d);
        }
        return out;
      },
      "The estimator's options, one dict each (name, unit, help, default, replay_only): the keywords of\n"
      "replay() and EgoMotionEstimator, the same table as egoflow replay's flags and egoflow.yaml's keys.");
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
  m.attr("raspivid_dtype") = raspivid_dtype();
  m.attr("GYRO_LEAD_S") = runtime::kGyroLead_s;  // replay reads the gyro this far past each frame

  py::class_<CameraModel<double>>(m, "Camera", "A pinhole camera with OpenCV's distortion model (camera.yaml).")
      .def(py::init([](int w, int h, double fx, double fy, double cx, double cy, double fps) {
             CameraModel<double> c;
             c.width_px = w;
             c.height_px = h;
             c.fx = fx;
             c.fy = fy;
             c.cx = cx;
             c.cy = cy;
             c.fps = fps;
             if (!c.valid()) throw py::value_error("Camera: size and focal lengths must be positive and finite");
             return c;
           }),
           py::arg("width_px"), py::arg("height_px"), py::arg("fx"), py::arg("fy"), py::arg("cx"), py::arg("cy"),
           py::arg("fps") = 0.0)
      .def_static("from_yaml", &recorded::read_camera_yaml, py::arg("path"),
                  "Reads an OpenCV-style camera.yaml (image_width/height, camera_matrix, distortion_coefficients, fps);\n"
                  "raises FormatError naming the file and line.")
      .def_readwrite("width_px", &CameraModel<double>::width_px)
      .def_readwrite("height_px", &CameraModel<double>::height_px)
      .def_readwrite("fx", &CameraModel<double>::fx)
      .def_readwrite("fy", &CameraModel<double>::fy)
      .def_readwrite("cx", &CameraModel<double>::cx)
      .def_readwrite("cy", &CameraModel<double>::cy)
      .def_readwrite("k1", &CameraModel<double>::k1)
      .def_readwrite("k2", &CameraModel<double>::k2)
      .def_readwrite("p1", &CameraModel<double>::p1)
      .def_readwrite("p2", &CameraModel<double>::p2)
      .def_readwrite("k3", &CameraModel<double>::k3)
      .def_readwrite("fps", &CameraModel<double>::fps)
      .def("__repr__", [](const CameraModel<double>& c) {
        return "Camera(" + std::to_string(c.width_px) + "x" + std::to_string(c.height_px) + ", fx=" + std::to_string(c.fx) +
               ", fy=" + std::to_string(c.fy) + ", cx=" + std::to_string(c.cx) + ", cy=" + std::to_string(c.cy) +
               ", fps=" + std::to_string(c.fps) + ")";
      });

  py::class_<PyEstimator>(m, "EgoMotionEstimator",
                          "The estimator frame by frame: sensors in time order (add_gyro, add_range, add_attitude:\n"
                          "numbers or 1-D arrays), then update() per frame with its field. The same code as replay().")
      .def(py::init([](const CameraModel<double>& cam, const py::kwargs& options) {
             return std::make_unique<PyEstimator>(cam, options_from(options, true, "EgoMotionEstimator"));
           }),
           py::arg("camera"), ("Options, by keyword (estimator_options()):" + options_doc(true)).c_str())
      .def("add_gyro", &PyEstimator::add_gyro, py::arg("t_s"), py::arg("wx_rps"), py::arg("wy_rps"), py::arg("wz_rps"),
           "Gyro samples (rad/s, the gyro's axes); returns how many were taken (a full buffer or a time\n"
           "going backwards refuses one).")
      .def("add_range", &PyEstimator::add_range, py::arg("t_s"), py::arg("range_m"), "Range readings along the optical axis (m).")
      .def("add_attitude", &PyEstimator::add_attitude, py::arg("t_s"), py::arg("roll_rad"), py::arg("pitch_rad"),
           "Roll and pitch of the camera (an autopilot's attitude).")
      .def("update", &PyEstimator::update, py::arg("t_s"), py::arg("field") = py::none(), py::arg("reason") = "no_consensus",
           "One frame: field = its raspivid records ((rows, cols+1) of egoflow.raspivid_dtype, or the frame's\n"
           "bytes as uint8; a non-contiguous array is copied), or None for a frame without vectors (the\n"
           "first, an intra frame: `reason` names the status). Returns the estimate as a dict.")
      .def("update_vectors", &PyEstimator::update_vectors, py::arg("t_s"), py::arg("centre_xy"), py::arg("displacement_xy"),
           py::arg("weights") = py::none(), py::arg("size_px") = py::none(),
           "One frame from sub-pixel vectors: (N, 2) centres and displacements (current -> previous frame, px).")
      .def("reset", &PyEstimator::reset, "Forgets the flight: pose, filters, learnt biases and noise.")
      .def_property_readonly("single_precision", &PyEstimator::single_precision)
      .def_property_readonly("camera", &PyEstimator::camera);

#ifdef EGOFLOW_PY_HAVE_OPENCV
  py::class_<PyMatcher>(m, "BlockMatcher", "SAD block matching on grey frames (the frames source's matcher, OpenCV backend).")
      .def(py::init([](int block_px, int search_range_px, double max_vector_sigma_px, int refine_iterations) {
             opencv::BlockMatcherOptions o;
             o.block_px = block_px;
             o.search_range_px = search_range_px;
             o.max_vector_sigma_px = max_vector_sigma_px;
             o.refine_iterations = refine_iterations;
             PyMatcher pm{opencv::BlockMatcher(o), 0, 0, {}, {}};
             return pm;
           }),
           py::arg("block_px") = 16, py::arg("search_range_px") = 64,
           py::arg("max_vector_sigma_px") = opencv::BlockMatcherOptions{}.max_vector_sigma_px,
           py::arg("refine_iterations") = opencv::BlockMatcherOptions{}.refine_iterations)
      .def("match", &match_blocks, py::arg("prev"), py::arg("curr"),
           "Matches two 2-D uint8 images (rows may be strided); returns centre_xy, displacement_xy\n"
           "(current -> previous, px), valid, sad, status per block, rows, cols. The GIL is released.")
      .def("reset", [](PyMatcher& pm) { pm.bm.reset(); });
#endif

  m.def("read_recording", &read_recording, py::arg("path"),
        "A recording directory as arrays: camera, frame_t_s, gyro, range, attitude, truth, gyro_calibration\n"
        "(None when absent). A recording cut at its end is read as far as its files agree, with a\n"
        "RecordingCutWarning.");
}
