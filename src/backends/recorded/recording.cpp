// Readers and writers of the recording format. camera.yaml is read with yaml-cpp (OpenCV's
// FileStorage would read it too, but the recorded backend must not depend on OpenCV, and its errors
// name neither the line nor what was expected). The CSVs are hand-written readers on purpose: a
// fixed numeric subset that std::from_chars parses exactly and fast, with file:line errors.
#include "egoflow/recorded/recording.hpp"

#include <sys/stat.h>
#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstring>
#include <limits>
#include <map>
#include <memory>
#include <mutex>
#include <sstream>

namespace egoflow::recorded {

namespace {

std::string where(const std::string& path, std::size_t line) { return path + ":" + std::to_string(line) + ": "; }

std::FILE* open_or_throw(const std::string& path, const char* mode) {
  std::FILE* f = std::fopen(path.c_str(), mode);
  if (!f) throw FormatError(path + ": cannot open: " + std::strerror(errno));
  return f;
}

}  // namespace

// Reads one line (without the newline, a trailing '\r' removed); false at EOF.
bool read_line(std::FILE* f, std::string& out) {
  out.clear();
  int c;
  bool any = false;
  while ((c = std::fgetc(f)) != EOF) {
    any = true;
    if (c == '\n') break;
    out.push_back(static_cast<char>(c));
  }
  if (!out.empty() && out.back() == '\r') out.pop_back();
  return any;
}

namespace {

std::string trim(const std::string& s) {
  const auto b = s.find_first_not_of(" \t");
  if (b == std::string::npos) return {};
  const auto e = s.find_last_not_of(" \t");
  return s.substr(b, e - b + 1);
}

// Parses a whole token as a finite double; false otherwise.
bool parse_double(const char* b, const char* e, double& v) {
  while (b < e && (*b == ' ' || *b == '\t')) ++b;
  while (e > b && (e[-1] == ' ' || e[-1] == '\t')) --e;
  if (b == e) return false;
  if (*b == '+') ++b;
  const auto r = std::from_chars(b, e, v);
  return r.ec == std::errc() && r.ptr == e && std::isfinite(v);
}

std::string quoted(const std::string& s) { return "'" + (s.size() > 40 ? s.substr(0, 40) + "..." : s) + "'"; }

}  // namespace

bool file_exists(const std::string& path) {
  struct stat st {};
  return ::stat(path.c_str(), &st) == 0 && S_ISREG(st.st_mode);
}

// ------------------------------------------------------------------------------ camera.yaml

CameraModel<double> read_camera_yaml(const std::string& path) {
  std::string text;
  {
    std::FILE* f = open_or_throw(path, "rb");
    std::unique_ptr<std::FILE, int (*)(std::FILE*)> guard(f, &std::fclose);
    char buf[4096];
    std::size_t got;
    while ((got = std::fread(buf, 1, sizeof buf, f)) > 0) text.append(buf, got);
  }
  // yaml-cpp parses OpenCV's FileStorage output as it is: the non-standard '%YAML:1.0' line is an
  // unknown directive to it, '!!opencv-matrix' a tag. Marks are 0-based lines.
  YAML::Node root;
  try {
    root = YAML::Load(text);
  } catch (const YAML::Exception& e) {
    throw FormatError(path + ":" + std::to_string(e.mark.line + 1) + ":" + std::to_string(e.mark.column + 1) +
                      ": expected YAML 'key: value' lines as OpenCV's FileStorage writes them (yaml-cpp: " + e.msg + ")");
  }
  if (!root.IsMap()) {
    const std::string t = trim(text.substr(0, text.find('\n')));
    throw FormatError(where(path, root.IsNull() ? 1 : std::size_t(root.Mark().line + 1)) + "expected 'key: value', found " +
                      quoted(t));
  }
  auto line_of = [](const YAML::Node& n) { return std::size_t(n.Mark().line + 1); };
  std::map<std::string, std::pair<std::string, std::size_t>> scalars;  // value, line
  struct Matrix {
    int rows = -1, cols = -1;
    std::vector<double> data;
    std::size_t line = 0;
  };
  std::map<std::string, Matrix> matrices;
  for (const auto& kv : root) {
    const std::string key = kv.first.Scalar();
    const YAML::Node& v = kv.second;
    if (v.IsScalar()) {
      scalars[key] = {v.Scalar(), line_of(kv.first)};
      continue;
    }
    if (!v.IsMap()) continue;  // other structure: not ours to read
    Matrix& m = matrices[key];
    m.line = line_of(kv.first);
    for (const auto& field : v) {
      const std::string k = field.first.Scalar();
      const std::size_t at = line_of(field.first);
      if (k == "rows" || k == "cols") {
        double d;
        const std::string t = field.second.IsScalar() ? field.second.Scalar() : std::string();
        if (!parse_double(t.data(), t.data() + t.size(), d) || d != std::floor(d) || d < 1)
          throw FormatError(where(path, at) + "expected a positive whole number for " + k + ", found " + quoted(t));
        (k == "rows" ? m.rows : m.cols) = int(d);
      } else if (k == "dt") {
        // any element type is read as double
      } else if (k == "data") {
        if (!field.second.IsSequence()) throw FormatError(where(path, at) + "expected 'data: [ ... ]' for " + key);
        for (const auto& x : field.second) {
          double d;
          const std::string t = x.IsScalar() ? x.Scalar() : std::string("(not a number)");
          if (!parse_double(t.data(), t.data() + t.size(), d))
            throw FormatError(where(path, line_of(x)) + "expected a number in " + key + " data, found " + quoted(t));
          m.data.push_back(d);
        }
      } else {
        throw FormatError(where(path, at) + "unexpected key " + quoted(k) + " in matrix " + key);
      }
    }
  }

  CameraModel<double> cam;
  auto scalar = [&](const char* key, bool required, double fallback) {
    const auto it = scalars.find(key);
    if (it == scalars.end()) {
      if (required) throw FormatError(path + ": missing key '" + key + "'");
      return fallback;
    }
    double v;
    const std::string& t = it->second.first;
    if (!parse_double(t.data(), t.data() + t.size(), v))
      throw FormatError(where(path, it->second.second) + "expected a number for '" + key + "', found " + quoted(t));
    return v;
  };
  const double w = scalar("image_width", true, 0), h = scalar("image_height", true, 0);
  if (w < 1 || h < 1 || w != std::floor(w) || h != std::floor(h))
    throw FormatError(path + ": image_width and image_height must be positive whole numbers");
  cam.width_px = int(w);
  cam.height_px = int(h);
  cam.fps = scalar("fps", false, 0.0);
  if (cam.fps < 0) throw FormatError(path + ": fps must not be negative");
  const auto K = matrices.find("camera_matrix");
  if (K == matrices.end()) throw FormatError(path + ": missing 'camera_matrix: !!opencv-matrix'");
  if (K->second.rows != 3 || K->second.cols != 3 || K->second.data.size() != 9)
    throw FormatError(where(path, K->second.line) + "camera_matrix must be 3x3 with 9 values, found " +
                      std::to_string(K->second.rows) + "x" + std::to_string(K->second.cols) + " with " +
                      std::to_string(K->second.data.size()));
  const auto& k = K->second.data;
  cam.fx = k[0], cam.cx = k[2], cam.fy = k[4], cam.cy = k[5];
  if (!(cam.fx > 0) || !(cam.fy > 0) || k[1] != 0 || k[3] != 0 || k[6] != 0 || k[7] != 0 || k[8] != 1)
    throw FormatError(where(path, K->second.line) +
                      "camera_matrix must be [fx 0 cx; 0 fy cy; 0 0 1] with fx, fy > 0 (skew is not supported)");
  const auto D = matrices.find("distortion_coefficients");
  if (D != matrices.end()) {
    const auto& d = D->second.data;
    if (d.size() != 4 && d.size() != 5 && std::size_t(D->second.rows * D->second.cols) != d.size())
      throw FormatError(where(path, D->second.line) + "distortion_coefficients: rows*cols does not match the data");
    if (d.size() != 4 && d.size() != 5)
      throw FormatError(where(path, D->second.line) + "expected 4 or 5 distortion coefficients (k1 k2 p1 p2 [k3]), found " +
                        std::to_string(d.size()));
    cam.k1 = d[0], cam.k2 = d[1], cam.p1 = d[2], cam.p2 = d[3], cam.k3 = d.size() > 4 ? d[4] : 0.0;
  }
  return cam;
}

void write_camera_yaml(const std::string& path, const CameraModel<double>& c) {
  std::FILE* f = open_or_throw(path, "wb");
  std::fprintf(f,
               "%%YAML:1.0\n---\nimage_width: %d\nimage_height: %d\ncamera_matrix: !!opencv-matrix\n"
               "   rows: 3\n   cols: 3\n   dt: d\n   data: [ %.17g, 0., %.17g, 0., %.17g, %.17g, 0., 0., 1. ]\n"
               "distortion_coefficients: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n"
               "   data: [ %.17g, %.17g, %.17g, %.17g, %.17g ]\nfps: %.17g\n",
               c.width_px, c.height_px, c.fx, c.cx, c.fy, c.cy, c.k1, c.k2, c.p1, c.p2, c.k3, c.fps);
  if (std::fclose(f) != 0) throw FormatError(path + ": write failed");
}

// ------------------------------------------------------------------------------- frames.pts

std::vector<double> read_frames_pts(const std::string& path) {
  std::FILE* f = open_or_throw(path, "rb");
  std::unique_ptr<std::FILE, int (*)(std::FILE*)> guard(f, &std::fclose);
  std::string line;
  std::size_t n = 0;
  std::vector<double> t;
  if (!read_line(f, line)) throw FormatError(path + ": empty file, expected '# timecode format v2'");
  ++n;
  if (trim(line) != "# timecode format v2")
    throw FormatError(where(path, 1) + "expected '# timecode format v2', found " + quoted(line));
  while (read_line(f, line)) {
    ++n;
    const std::string s = trim(line);
    if (s.empty() || s[0] == '#') continue;
    double ms;
    if (!parse_double(s.data(), s.data() + s.size(), ms))
      throw FormatError(where(path, n) + "expected a frame time in milliseconds, found " + quoted(s));
    const double ts = ms * 1e-3;
    if (!t.empty() && !(ts > t.back()))
      throw FormatError(where(path, n) + "frame time " + s + " ms does not increase (previous " + std::to_string(t.back() * 1e3) +
                        " ms)");
    t.push_back(ts);
  }
  if (t.empty()) throw FormatError(path + ": no frame times");
  return t;
}

void write_frames_pts(const std::string& path, const std::vector<double>& t_s) {
  std::FILE* f = open_or_throw(path, "wb");
  std::fprintf(f, "# timecode format v2\n");
  for (double t : t_s) std::fprintf(f, "%.3f\n", t * 1e3);
  if (std::fclose(f) != 0) throw FormatError(path + ": write failed");
}

// ---------------------------------------------------------------------------------- CSV

CsvReader::CsvReader(const std::string& path, const std::vector<std::string>& header) : path_(path), columns_(header.size()) {
  f_ = open_or_throw(path, "rb");
  std::string expected;
  for (std::size_t i = 0; i < header.size(); ++i) expected += (i ? "," : "") + header[i];
  if (!read_line(f_, buf_)) {
    std::fclose(f_);
    throw FormatError(path + ": empty file, expected the header '" + expected + "'");
  }
  line_ = 1;
  if (trim(buf_) != expected) {
    std::fclose(f_);
    throw FormatError(where(path, 1) + "expected the header '" + expected + "', found " + quoted(buf_));
  }
}

CsvReader::~CsvReader() {
  if (f_) std::fclose(f_);
}

bool CsvReader::next(std::vector<double>& values) {
  values.resize(columns_);
  while (read_line(f_, buf_)) {
    ++line_;
    if (trim(buf_).empty()) continue;
    const char* p = buf_.data();
    const char* end = p + buf_.size();
    std::size_t col = 0;
    while (true) {
      const char* comma = static_cast<const char*>(std::memchr(p, ',', std::size_t(end - p)));
      const char* fe = comma ? comma : end;
      if (col >= columns_)
        throw FormatError(where(path_, line_) + "expected " + std::to_string(columns_) + " fields, found more");
      if (!parse_double(p, fe, values[col])) {
        const std::string field(p, fe);
        throw FormatError(where(path_, line_) + "field " + std::to_string(col + 1) + " (" +
                          (col == 0 ? std::string("time") : std::string("value")) + "): expected a finite number, found " +
                          quoted(field.empty() ? std::string("") : field));
      }
      ++col;
      if (!comma) break;
      p = comma + 1;
    }
    if (col != columns_)
      throw FormatError(where(path_, line_) + "expected " + std::to_string(columns_) + " fields, found " + std::to_string(col));
    if (values[0] < last_t_)
      throw FormatError(where(path_, line_) + "time " + std::to_string(values[0]) + " s goes backwards (previous " +
                        std::to_string(last_t_) + " s)");
    last_t_ = values[0];
    return true;
  }
  return false;
}

std::vector<TruthRow> read_truth(const std::string& path) {
  CsvReader r(path, truth_header());
  std::vector<double> v;
  std::vector<TruthRow> rows;
  while (r.next(v)) rows.push_back({v[0], v[1], v[2], v[3], v[4], v[5], v[6]});
  return rows;
}

NamedCsv read_csv_by_name(const std::string& path, const std::vector<std::string>& required,
                          const std::vector<std::string>& optional) {
  std::FILE* f = open_or_throw(path, "rb");
  std::unique_ptr<std::FILE, int (*)(std::FILE*)> guard(f, &std::fclose);
  auto split = [](const std::string& line) {
    std::vector<std::string> out;
    std::stringstream ss(line);
    std::string c;
    while (std::getline(ss, c, ',')) out.push_back(c);
    if (!line.empty() && line.back() == ',') out.emplace_back();
    return out;
  };
  std::string line;
  if (!read_line(f, line)) throw FormatError(path + ": empty file, expected a CSV header");
  const std::vector<std::string> cols = split(line);
  std::vector<int> idx;
  std::vector<std::string> names;
  NamedCsv out;
  for (const auto& name : required) {
    const auto it = std::find(cols.begin(), cols.end(), name);
    if (it == cols.end()) throw FormatError(path + ":1: missing column '" + name + "' in the header '" + line + "'");
    idx.push_back(int(it - cols.begin()));
    names.push_back(name);
  }
  for (const auto& name : optional) {
    const auto it = std::find(cols.begin(), cols.end(), name);
    out.optional_present.push_back(it != cols.end());
    idx.push_back(it == cols.end() ? -1 : int(it - cols.begin()));
    names.push_back(name);
  }
  std::size_t n = 1;
  while (read_line(f, line)) {
    ++n;
    if (line.empty()) continue;
    const std::vector<std::string> fields = split(line);
    if (fields.size() != cols.size())
      throw FormatError(path + ":" + std::to_string(n) + ": expected " + std::to_string(cols.size()) + " fields, found " +
                        std::to_string(fields.size()));
    std::vector<double> v(idx.size(), std::numeric_limits<double>::quiet_NaN());
    for (std::size_t i = 0; i < idx.size(); ++i) {
      if (idx[i] < 0) continue;
      const std::string& s = fields[std::size_t(idx[i])];
      char* end = nullptr;
      v[i] = std::strtod(s.c_str(), &end);
      if (s.empty() || *end != '\0' || !std::isfinite(v[i]))
        throw FormatError(path + ":" + std::to_string(n) + ": column '" + names[i] + "': expected a finite number, found '" + s +
                          "'");
    }
    out.rows.push_back(std::move(v));
    out.lines.push_back(n);
  }
  return out;
}

// ------------------------------------------------------------------------------ RecordingWriter

struct RecordingWriter::Impl {
  struct Stream {
    std::mutex m;
    std::FILE* f = nullptr;
    std::string path;
    double last_flush = -1e300;
    bool failed = false;
    void open(const std::string& p, const char* header) {
      path = p;
      f = std::fopen(p.c_str(), "wb");
      if (!f) throw FormatError(p + ": cannot create: " + std::strerror(errno));
      if (header) std::fputs(header, f);
    }
    // Flushes at most twice a second of the stream's own time.
    void maybe_flush(double t) {
      if (t - last_flush >= 0.5 || t < last_flush) {
        if (std::fflush(f) != 0) failed = true;
        last_flush = t;
      }
    }
    void close() {
      if (!f) return;
      if (std::fflush(f) != 0 || std::ferror(f)) failed = true;
      if (std::fclose(f) != 0) failed = true;
      f = nullptr;
    }
  };
  Stream pts, vectors, gyro, range, attitude;
  std::size_t bytes_per_frame = 0, frames = 0;
  bool attitude_open = false;
  std::string dir;
};

RecordingWriter::RecordingWriter(const std::string& dir, const CameraModel<double>& cam)
    : impl_(std::make_unique<Impl>()), dir_(dir) {
  std::string partial;
  for (std::size_t i = 0; i <= dir.size(); ++i)
    if (i == dir.size() || (dir[i] == '/' && i > 0)) {
      partial = dir.substr(0, i);
      if (::mkdir(partial.c_str(), 0755) != 0 && errno != EEXIST)
        throw FormatError(partial + ": cannot create the directory: " + std::strerror(errno));
    }
  impl_->dir = dir;
  write_camera_yaml(dir + "/camera.yaml", cam);
  impl_->bytes_per_frame = InlineVectorLayout{cam.width_px, cam.height_px, 16}.bytes_per_frame();
  impl_->pts.open(dir + "/frames.pts", "# timecode format v2\n");
  impl_->vectors.open(dir + "/vectors.bin", nullptr);
  impl_->gyro.open(dir + "/gyro.csv", "t_s,wx_rps,wy_rps,wz_rps\n");
  impl_->range.open(dir + "/range.csv", "t_s,range_m\n");
}

RecordingWriter::~RecordingWriter() {
  try {
    close();
  } catch (const FormatError&) {
    // close() reports; a destructor cannot.
  }
}

void RecordingWriter::frame(double t, const std::uint8_t* records) {
  {
    std::lock_guard<std::mutex> l(impl_->pts.m);
    std::fprintf(impl_->pts.f, "%.3f\n", t * 1e3);
    impl_->pts.maybe_flush(t);
    ++impl_->frames;
  }
  if (!records) return;
  std::lock_guard<std::mutex> l(impl_->vectors.m);
  if (std::fwrite(records, 1, impl_->bytes_per_frame, impl_->vectors.f) != impl_->bytes_per_frame) impl_->vectors.failed = true;
  impl_->vectors.maybe_flush(t);
}

void RecordingWriter::gyro(double t, double wx, double wy, double wz) {
  std::lock_guard<std::mutex> l(impl_->gyro.m);
  std::fprintf(impl_->gyro.f, "%.6f,%.7f,%.7f,%.7f\n", t, wx, wy, wz);
  impl_->gyro.maybe_flush(t);
}

void RecordingWriter::range(double t, double r) {
  std::lock_guard<std::mutex> l(impl_->range.m);
  std::fprintf(impl_->range.f, "%.6f,%.4f\n", t, r);
  impl_->range.maybe_flush(t);
}

void RecordingWriter::attitude(double t, double roll, double pitch) {
  std::lock_guard<std::mutex> l(impl_->attitude.m);
  if (!impl_->attitude_open) {
    impl_->attitude.open(impl_->dir + "/attitude.csv", "t_s,roll_rad,pitch_rad\n");
    impl_->attitude_open = true;
  }
  std::fprintf(impl_->attitude.f, "%.6f,%.7f,%.7f\n", t, roll, pitch);
  impl_->attitude.maybe_flush(t);
}

std::size_t RecordingWriter::frames() const noexcept { return impl_->frames; }

void RecordingWriter::close() {
  std::string failed;
  for (Impl::Stream* s : {&impl_->pts, &impl_->vectors, &impl_->gyro, &impl_->range, &impl_->attitude}) {
    std::lock_guard<std::mutex> l(s->m);
    s->close();
    if (s->failed) failed += (failed.empty() ? "" : ", ") + s->path;
    s->failed = false;
  }
  if (!failed.empty()) throw FormatError(failed + ": write failed (disk full?)");
}

// ------------------------------------------------------------------------------ vectors.bin

InlineVectorReader::InlineVectorReader(const std::string& path, InlineVectorLayout layout)
    : path_(path), layout_(layout), buf_(layout.bytes_per_frame()) {
  f_ = open_or_throw(path, "rb");
  if (std::fseek(f_, 0, SEEK_END) != 0) {
    std::fclose(f_);
    throw FormatError(path + ": cannot seek (vectors.bin must be a regular file)");
  }
  const long size = std::ftell(f_);
  std::rewind(f_);
  const std::size_t fb = layout.bytes_per_frame();
  if (size < 0 || fb == 0) {
    std::fclose(f_);
    throw FormatError(path + ": cannot determine the size");
  }
  if (std::size_t(size) % fb != 0) {
    const std::size_t whole = std::size_t(size) / fb;
    std::fclose(f_);
    throw FormatError(path + ": byte offset " + std::to_string(whole * fb) +
                      ": truncated frame: " + std::to_string(std::size_t(size) - whole * fb) +
                      " bytes left, expected a whole frame of " + std::to_string(fb) + " bytes ((" +
                      std::to_string(layout.mb_cols()) + "+1) x " + std::to_string(layout.mb_rows()) + " records of 4 bytes)");
  }
  frames_ = std::size_t(size) / fb;
}

InlineVectorReader::~InlineVectorReader() {
  if (f_) std::fclose(f_);
}

const std::uint8_t* InlineVectorReader::next() {
  if (index_ >= frames_) return nullptr;
  if (std::fread(buf_.data(), 1, buf_.size(), f_) != buf_.size())
    throw FormatError(path_ + ": byte offset " + std::to_string(index_ * buf_.size()) + ": read failed");
  ++index_;
  return buf_.data();
}

}  // namespace egoflow::recorded
