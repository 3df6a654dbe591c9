// Readers and writers of the recording format. camera.yaml is read with yaml-cpp (OpenCV's
// FileStorage would read it too, but the recorded backend must not depend on OpenCV, and its errors
// name neither the line nor what was expected). The CSVs are hand-written readers on purpose: a
// fixed numeric subset that std::from_chars parses exactly and fast, with file:line errors.
#include "egoflow/recorded/recording.hpp"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>
#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <charconv>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstring>
#include <limits>
#include <map>
#include <memory>
#include <mutex>
#include <sstream>
#include <thread>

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
bool read_line(std::FILE* f, std::string& out, std::size_t* consumed, bool* terminated) {
  out.clear();
  int c;
  bool any = false, nl = false;
  std::size_t n = 0;
  while ((c = std::fgetc(f)) != EOF) {
    any = true;
    ++n;
    if (c == '\n') {
      nl = true;
      break;
    }
    out.push_back(static_cast<char>(c));
  }
  if (!out.empty() && out.back() == '\r') out.pop_back();
  if (consumed) *consumed = n;
  if (terminated) *terminated = nl;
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

// Without its trailing NUL bytes.
std::string strip_nul(std::string s) {
  while (!s.empty() && s.back() == '\0') s.pop_back();
  return s;
}

// Parses a CSV row of exactly `columns` finite numbers into `values`; on failure `error` says what.
bool parse_row(const std::string& line, std::size_t columns, std::vector<double>& values, std::string& error) {
  values.resize(columns);
  const char* p = line.data();
  const char* end = p + line.size();
  std::size_t col = 0;
  while (true) {
    const char* comma = static_cast<const char*>(std::memchr(p, ',', std::size_t(end - p)));
    const char* fe = comma ? comma : end;
    if (col >= columns) {
      error = "expected " + std::to_string(columns) + " fields, found more";
      return false;
    }
    if (!parse_double(p, fe, values[col])) {
      error = "field " + std::to_string(col + 1) + " (" + (col == 0 ? std::string("time") : std::string("value")) +
              "): expected a finite number, found " + quoted(std::string(p, fe));
      return false;
    }
    ++col;
    if (!comma) break;
    p = comma + 1;
  }
  if (col != columns) {
    error = "expected " + std::to_string(columns) + " fields, found " + std::to_string(col);
    return false;
  }
  return true;
}

}  // namespace

bool file_exists(const std::string& path) {
  struct stat st {};
  return ::stat(path.c_str(), &st) == 0 && S_ISREG(st.st_mode);
}

// ------------------------------------------------------------------------------ the index

RecordingIndex index_recording(const std::string& dir, bool with_vectors) {
  RecordingIndex ix;
  ix.dir = dir;
  ix.camera = read_camera_yaml(dir + "/camera.yaml");  // written (and synced) first: never cut
  ix.frame_times_s = read_frames_pts(dir + "/frames.pts", &ix.cut);
  if (!with_vectors) return ix;
  const std::string vpath = dir + "/vectors.bin";
  const InlineVectorReader vectors(vpath, InlineVectorLayout::h264(ix.camera.width_px, ix.camera.height_px), &ix.cut);
  // Block k belongs to frame k+1: a whole recording has one block fewer than frames. The files of
  // a cut one end a flush apart; more than a few seconds is a different or damaged recording.
  const std::size_t v = vectors.frames(), p = ix.frame_times_s.size();
  const std::size_t fps = std::size_t(std::lround(ix.camera.fps > 0 ? ix.camera.fps : 30.0));
  const std::size_t tolerance = std::max<std::size_t>(10, 2 * fps);
  if (v + 1 == p || (v == 0 && p == 0)) return ix;
  const std::size_t diff = v + 1 > p ? v + 1 - p : p - (v + 1);
  if (diff > tolerance)
    throw FormatError(vpath + ": holds " + std::to_string(v) + " frames of vectors but frames.pts lists " + std::to_string(p) +
                      " frames: expected one block fewer than frames (" + std::to_string(p ? p - 1 : 0) +
                      "); a recording cut at its end differs by at most " + std::to_string(tolerance));
  if (v + 1 < p) {
    ix.cut.push_back(dir + "/frames.pts: lists " + std::to_string(diff) + " frame" + (diff > 1 ? "s" : "") +
                     " more than vectors.bin holds: dropped");
    ix.frame_times_s.resize(v + 1);
  } else {
    ix.cut.push_back(vpath + ": holds " + std::to_string(diff) + " frame" + (diff > 1 ? "s" : "") +
                     " more than frames.pts lists: not replayed");
  }
  return ix;
}

std::string RecordingIndex::warning() const {
  if (cut.empty()) return {};
  std::string w = "recording cut: " + dir + ": ";
  char b[96];
  if (frame_times_s.empty()) {
    w += "no whole frame";
  } else {
    std::snprintf(b, sizeof b, "replaying %zu frames, the last whole one at %.3f s", frame_times_s.size(), frame_times_s.back());
    w += b;
  }
  for (const auto& c : cut) w += "; " + c;
  return w;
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

std::vector<double> read_frames_pts(const std::string& path, Cut* cut) {
  std::FILE* f = open_or_throw(path, "rb");
  std::unique_ptr<std::FILE, int (*)(std::FILE*)> guard(f, &std::fclose);
  static const std::string header = "# timecode format v2";
  std::string line;
  std::size_t n = 0;
  bool terminated = true;
  std::vector<double> t;
  if (!read_line(f, line, nullptr, &terminated)) {
    if (!cut) throw FormatError(path + ": empty file, expected '# timecode format v2'");
    cut->push_back(path + ": empty (cut before its first line)");
    return t;
  }
  ++n;
  if (trim(line) != header) {
    if (cut && !terminated && header.compare(0, strip_nul(line).size(), strip_nul(line)) == 0) {
      cut->push_back(path + ": cut inside its first line");
      return t;
    }
    throw FormatError(where(path, 1) + "expected '# timecode format v2', found " + quoted(line));
  }
  while (read_line(f, line, nullptr, &terminated)) {
    ++n;
    std::string s = trim(line);
    // The last line of a file cut while it was written: no newline, maybe NUL bytes (blocks the
    // file system had allocated but not written), maybe half a number.
    const bool last_cut = cut && !terminated;
    if (last_cut) s = trim(strip_nul(s));
    if (s.empty() || s[0] == '#') continue;
    double ms;
    const bool parsed = parse_double(s.data(), s.data() + s.size(), ms);
    if (last_cut && (!parsed || (!t.empty() && !(ms * 1e-3 > t.back())))) {
      cut->push_back(where(path, n) + "the last line is cut (" + quoted(s) + "): dropped");
      break;
    }
    if (!parsed) throw FormatError(where(path, n) + "expected a frame time in milliseconds, found " + quoted(s));
    const double ts = ms * 1e-3;
    if (!t.empty() && !(ts > t.back()))
      throw FormatError(where(path, n) + "frame time " + s + " ms does not increase (previous " + std::to_string(t.back() * 1e3) +
                        " ms)");
    t.push_back(ts);
  }
  if (t.empty()) {
    if (!cut) throw FormatError(path + ": no frame times");
    cut->push_back(path + ": no frame time (cut before the first frame)");
  }
  return t;
}

void write_frames_pts(const std::string& path, const std::vector<double>& t_s) {
  std::FILE* f = open_or_throw(path, "wb");
  std::fprintf(f, "# timecode format v2\n");
  for (double t : t_s) std::fprintf(f, "%.3f\n", t * 1e3);
  if (std::fclose(f) != 0) throw FormatError(path + ": write failed");
}

// ---------------------------------------------------------------------------------- CSV

CsvReader::CsvReader(const std::string& path, const std::vector<std::string>& header, Cut* cut)
    : path_(path), columns_(header.size()) {
  f_ = open_or_throw(path, "rb");
  std::string expected;
  for (std::size_t i = 0; i < header.size(); ++i) expected += (i ? "," : "") + header[i];
  auto fail = [&](const std::string& what) {
    std::fclose(f_);
    f_ = nullptr;
    throw FormatError(what);
  };
  bool terminated = true;
  if (!read_line(f_, buf_, &offset_, &terminated)) {
    if (!cut) fail(path + ": empty file, expected the header '" + expected + "'");
    cut->push_back(path + ": empty (cut before its header)");
    end_ = 0;
    return;
  }
  line_ = 1;
  if (trim(buf_) != expected) {
    const std::string got = strip_nul(buf_);
    if (cut && !terminated && expected.compare(0, got.size(), got) == 0) {
      cut->push_back(path + ": cut inside its header");
      end_ = 0;
      return;
    }
    fail(where(path, 1) + "expected the header '" + expected + "', found " + quoted(buf_));
  }
  if (!cut || !terminated) return;
  // A cut shows at the end: find the last newline in the file's last 64 KiB (a row is far shorter).
  struct stat st {};
  if (::fstat(::fileno(f_), &st) != 0) return;
  const std::size_t size = std::size_t(st.st_size);
  if (size <= offset_) return;
  const std::size_t from = size > offset_ + 65536 ? size - 65536 : offset_;
  std::string tail(size - from, '\0');
  if (std::fseek(f_, long(from), SEEK_SET) != 0 || std::fread(tail.data(), 1, tail.size(), f_) != tail.size()) {
    std::clearerr(f_);
    std::fseek(f_, long(offset_), SEEK_SET);
    return;
  }
  std::fseek(f_, long(offset_), SEEK_SET);
  if (tail.back() == '\n') return;
  const std::size_t nl = tail.rfind('\n');
  const std::size_t start = nl == std::string::npos ? (from == offset_ ? 0 : std::string::npos) : nl + 1;
  if (start == std::string::npos) return;  // no row boundary in 64 KiB: damage, reported as it is read
  std::string last = tail.substr(start);
  const bool nul = strip_nul(last).size() != last.size();
  last = strip_nul(last);
  if (!last.empty() && last.back() == '\r') last.pop_back();
  std::vector<double> v;
  std::string error;
  if (!nul && parse_row(last, columns_, v, error)) return;  // a whole row, only its newline missing
  end_ = from + start;
  cut->push_back(path + ": byte offset " + std::to_string(end_) + ": the last line is cut (" +
                 (last.empty() ? std::string("NUL bytes") : quoted(last)) + "): dropped");
}

CsvReader::~CsvReader() {
  if (f_) std::fclose(f_);
}

bool CsvReader::next(std::vector<double>& values) {
  values.resize(columns_);
  std::size_t consumed = 0;
  while (offset_ < end_ && read_line(f_, buf_, &consumed)) {
    offset_ += consumed;
    ++line_;
    if (trim(buf_).empty()) continue;
    std::string error;
    if (!parse_row(buf_, columns_, values, error)) throw FormatError(where(path_, line_) + error);
    if (values[0] < last_t_)
      throw FormatError(where(path_, line_) + "time " + std::to_string(values[0]) + " s goes backwards (previous " +
                        std::to_string(last_t_) + " s)");
    last_t_ = values[0];
    return true;
  }
  return false;
}

RecordedGyroCalibration read_gyro_calibration(const std::string& path) {
  // Not a time series: the first column is a bias, which may be negative (CsvReader checks times).
  const NamedCsv c = read_csv_by_name(path, gyro_calibration_header());
  if (c.rows.size() != 1)
    throw FormatError(path + ": expected one row of " + std::to_string(gyro_calibration_header().size()) + " numbers, found " +
                      std::to_string(c.rows.size()) + " rows");
  const auto& v = c.rows[0];
  if (!(v[3] > 0)) throw FormatError(path + ":" + std::to_string(c.lines[0]) + ": bias_sigma_rps: expected a positive number");
  return {Eigen::Vector3d(v[0], v[1], v[2]), v[3]};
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

namespace {

long posix_write(int fd, const void* buf, std::size_t n) { return long(::write(fd, buf, n)); }

// What a power loss keeps of a file created now: its data and its name (the directory's entry).
void sync_path(const std::string& path, bool directory) {
  const int fd = ::open(path.c_str(), (directory ? O_DIRECTORY : 0) | O_RDONLY | O_CLOEXEC);
  if (fd < 0) return;
  ::fsync(fd);
  ::close(fd);
}

}  // namespace

struct RecordingWriter::Impl {
  struct Stream {
    std::mutex m;         // guards pending
    std::string pending;  // whole records not yet handed to the file
    std::string writing;  // the writer thread's (swapped with pending, so both keep their capacity)
    int fd = -1;
    std::string path;
    bool dirty = false;  // written since the last fdatasync
    ~Stream() {
      if (fd >= 0) ::close(fd);
    }
  };
  RecordingWriterOptions opt;
  long (*write_fn)(int, const void*, std::size_t) = posix_write;
  std::string dir;
  // The camera's two files share one lock, so a flush takes the same frames of both.
  Stream vectors, pts, gyro, range, attitude;
  std::size_t bytes_per_frame = 0;
  std::atomic<std::size_t> frames{0};
  std::atomic<bool> failed{false};
  mutable std::mutex failure_m;
  std::string failure;
  std::mutex wake_m;
  std::condition_variable wake;
  bool stopping = false;
  std::thread writer;
  bool closed = false;

  void fail(const Stream& s, int err) {
    if (failed.exchange(true)) return;
    const std::string what = s.path + ": " + std::strerror(err) + ": the recording stops after frame " +
                             std::to_string(frames.load()) + " (what is on disk stays readable)";
    {
      std::lock_guard<std::mutex> l(failure_m);
      failure = what;
    }
    if (opt.on_failure) opt.on_failure(what);
  }
  bool write_all(Stream& s, const std::string& bytes) {
    std::size_t done = 0;
    while (done < bytes.size()) {
      const long w = write_fn(s.fd, bytes.data() + done, bytes.size() - done);
      if (w < 0 && errno == EINTR) continue;
      if (w <= 0) {
        fail(s, w < 0 ? errno : ENOSPC);
        return false;
      }
      done += std::size_t(w);
    }
    s.dirty = true;
    return true;
  }
  void create(Stream& s, const std::string& name, const char* header) {
    s.path = dir + "/" + name;
    s.fd = ::open(s.path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
    if (s.fd < 0) throw FormatError(s.path + ": cannot create: " + std::strerror(errno));
    // A disk full from the start: said (on_failure) like one that fills later, not thrown.
    if (header && !failed) write_all(s, header);
    if (opt.sync) ::fdatasync(s.fd);
    s.dirty = false;
  }
  // Takes what is pending (the camera's files together), writes the data files before frames.pts,
  // then syncs them in the same order: frames.pts never gets ahead of what it lists.
  void flush() {
    {
      std::lock_guard<std::mutex> l(vectors.m);
      std::swap(vectors.pending, vectors.writing);
      std::swap(pts.pending, pts.writing);
    }
    for (Stream* s : {&gyro, &range, &attitude}) {
      std::lock_guard<std::mutex> l(s->m);
      std::swap(s->pending, s->writing);
    }
    for (Stream* s : {&vectors, &gyro, &range, &attitude, &pts}) {
      if (!s->writing.empty() && s->fd >= 0 && !failed) write_all(*s, s->writing);
      s->writing.clear();
    }
    if (!opt.sync) return;
    for (Stream* s : {&vectors, &gyro, &range, &attitude, &pts})
      if (s->dirty && s->fd >= 0 && !failed) {
        if (::fdatasync(s->fd) != 0 && errno != EINVAL) fail(*s, errno);  // EINVAL: a pipe or device
        s->dirty = false;
      }
  }
  void run() {
    std::unique_lock<std::mutex> l(wake_m);
    while (!stopping) {
      wake.wait_for(l, std::chrono::duration<double>(opt.flush_interval_s));
      l.unlock();
      flush();
      l.lock();
    }
  }
};

RecordingWriter::RecordingWriter(const std::string& dir, const CameraModel<double>& cam, const RecordingWriterOptions& opt)
    : impl_(std::make_unique<Impl>()), dir_(dir) {
  Impl& w = *impl_;
  w.opt = opt;
  if (opt.write_fn) w.write_fn = opt.write_fn;
  w.dir = dir;
  std::string partial;
  for (std::size_t i = 0; i <= dir.size(); ++i)
    if (i == dir.size() || (dir[i] == '/' && i > 0)) {
      partial = dir.substr(0, i);
      if (::mkdir(partial.c_str(), 0755) != 0 && errno != EEXIST)
        throw FormatError(partial + ": cannot create the directory: " + std::strerror(errno));
    }
  if (opt.refuse_existing && file_exists(dir + "/frames.pts")) {
    std::string what;
    try {
      Cut cut;
      const std::size_t n = read_frames_pts(dir + "/frames.pts", &cut).size();  // before cut is read
      what = std::to_string(n) + " frames" + (cut.empty() ? "" : ", cut at its end");
    } catch (const FormatError& e) {
      what = std::string("damaged: ") + e.what();
    }
    throw FormatError(dir + ": holds a recording already (" + what +
                      "): record into a new directory, or move this one away first");
  }
  write_camera_yaml(dir + "/camera.yaml", cam);
  if (opt.sync) sync_path(dir + "/camera.yaml", false);
  w.bytes_per_frame = InlineVectorLayout::h264(cam.width_px, cam.height_px).bytes_per_frame();
  w.create(w.pts, "frames.pts", "# timecode format v2\n");
  w.create(w.vectors, "vectors.bin", nullptr);
  w.create(w.gyro, "gyro.csv", "t_s,wx_rps,wy_rps,wz_rps\n");
  w.create(w.range, "range.csv", "t_s,range_m\n");
  if (opt.sync) sync_path(dir, true);
  w.writer = std::thread([&w] { w.run(); });
}

RecordingWriter::~RecordingWriter() {
  try {
    close();
  } catch (const FormatError&) {
    // close() reports; a destructor cannot.
  }
}

void RecordingWriter::frame(double t, const std::uint8_t* records) {
  Impl& w = *impl_;
  if (w.failed) return;
  char line[32];
  const int n = std::snprintf(line, sizeof line, "%.3f\n", t * 1e3);
  std::lock_guard<std::mutex> l(w.vectors.m);
  w.pts.pending.append(line, std::size_t(n));
  if (records) w.vectors.pending.append(reinterpret_cast<const char*>(records), w.bytes_per_frame);
  ++w.frames;
}

namespace {
template <class... A>
void append_row(std::string& to, const char* fmt, A... a) {
  char line[128];
  const int n = std::snprintf(line, sizeof line, fmt, a...);
  if (n > 0) to.append(line, std::size_t(std::min(n, int(sizeof line) - 1)));
}
}  // namespace

void RecordingWriter::gyro(double t, double wx, double wy, double wz) {
  if (impl_->failed) return;
  std::lock_guard<std::mutex> l(impl_->gyro.m);
  append_row(impl_->gyro.pending, "%.6f,%.7f,%.7f,%.7f\n", t, wx, wy, wz);
}

void RecordingWriter::range(double t, double r) {
  if (impl_->failed) return;
  std::lock_guard<std::mutex> l(impl_->range.m);
  append_row(impl_->range.pending, "%.6f,%.4f\n", t, r);
}

void RecordingWriter::attitude(double t, double roll, double pitch) {
  Impl& w = *impl_;
  if (w.failed) return;
  std::lock_guard<std::mutex> l(w.attitude.m);
  if (w.attitude.fd < 0) {  // only a run with an attitude source has the file
    try {
      w.create(w.attitude, "attitude.csv", "t_s,roll_rad,pitch_rad\n");
    } catch (const FormatError&) {
      w.fail(w.attitude, errno ? errno : EIO);  // a sensor's thread: a status, never an exception
      return;
    }
    if (w.opt.sync) sync_path(w.dir, true);
  }
  append_row(w.attitude.pending, "%.6f,%.7f,%.7f\n", t, roll, pitch);
}

void RecordingWriter::gyro_calibration(const Eigen::Vector3d& b, double sigma) {
  const std::string path = dir_ + "/gyro_calibration.csv";
  Impl::Stream named;  // for the failure's message
  named.path = path;
  std::FILE* f = std::fopen(path.c_str(), "wb");
  if (!f) return impl_->fail(named, errno);
  std::fprintf(f, "bias_x_rps,bias_y_rps,bias_z_rps,bias_sigma_rps\n%.9g,%.9g,%.9g,%.9g\n", b.x(), b.y(), b.z(), sigma);
  if (std::fclose(f) != 0) return impl_->fail(named, errno ? errno : EIO);
  if (impl_->opt.sync) {
    sync_path(path, false);
    sync_path(dir_, true);
  }
}

std::size_t RecordingWriter::frames() const noexcept { return impl_->frames; }

std::string RecordingWriter::failure() const {
  std::lock_guard<std::mutex> l(impl_->failure_m);
  return impl_->failure;
}

void RecordingWriter::close() {
  Impl& w = *impl_;
  if (w.closed) return;
  w.closed = true;
  {
    std::lock_guard<std::mutex> l(w.wake_m);
    w.stopping = true;
  }
  w.wake.notify_all();
  if (w.writer.joinable()) w.writer.join();
  w.flush();
  for (Impl::Stream* s : {&w.vectors, &w.gyro, &w.range, &w.attitude, &w.pts})
    if (s->fd >= 0) {
      if (::close(s->fd) != 0 && !w.failed) w.fail(*s, errno);
      s->fd = -1;
    }
  const std::string f = failure();
  if (!f.empty()) throw FormatError(f);
}

// ------------------------------------------------------------------------------ vectors.bin

InlineVectorReader::InlineVectorReader(const std::string& path, InlineVectorLayout layout, Cut* cut)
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
  frames_ = std::size_t(size) / fb;
  if (std::size_t(size) % fb != 0) {
    const std::string what = path + ": byte offset " + std::to_string(frames_ * fb) +
                             ": truncated frame: " + std::to_string(std::size_t(size) - frames_ * fb) +
                             " bytes left, expected a whole frame of " + std::to_string(fb) + " bytes ((" +
                             std::to_string(layout.mb_cols()) + "+1) x " + std::to_string(layout.mb_rows()) +
                             " records of 4 bytes)";
    if (!cut) {
      std::fclose(f_);
      throw FormatError(what);
    }
    cut->push_back(what + ": dropped");
  }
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
