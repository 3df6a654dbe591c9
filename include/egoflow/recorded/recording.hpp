#pragma once
// The recording format (docs/recording-format.md): readers and writers for a recording directory.
// This is the recorded-file backend: every live source has a twin here, so the whole pipeline
// runs in CI. Errors are exceptions (a file boundary), each naming the file, the line or byte
// offset, and what was expected.
#include <cstdint>
#include <cstdio>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "egoflow/field/motion_field.hpp"
#include "egoflow/pipeline/camera.hpp"

namespace egoflow::recorded {

/// A malformed or unreadable input file.
class FormatError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// `camera.yaml` (OpenCV FileStorage YAML as OpenCV's calibration sample writes it).
CameraModel<double> read_camera_yaml(const std::string& path);
void write_camera_yaml(const std::string& path, const CameraModel<double>& cam);

/// `frames.pts` (raspivid -pts, "# timecode format v2", one time in ms per line) → seconds.
std::vector<double> read_frames_pts(const std::string& path);
void write_frames_pts(const std::string& path, const std::vector<double>& t_s);

/// Streaming CSV reader with a fixed header of numeric columns. Every row must have exactly the
/// header's fields, each a finite number; the first column is a time that must not go backwards.
class CsvReader {
 public:
  CsvReader(const std::string& path, const std::vector<std::string>& header);
  ~CsvReader();
  CsvReader(const CsvReader&) = delete;
  CsvReader& operator=(const CsvReader&) = delete;
  /// Next row into `values` (size = columns); false at the end of the file.
  bool next(std::vector<double>& values);
  std::size_t line() const noexcept { return line_; }
  const std::string& path() const noexcept { return path_; }

 private:
  std::string path_;
  std::FILE* f_ = nullptr;
  std::size_t columns_ = 0, line_ = 0;
  double last_t_ = -1e300;
  std::string buf_;
};

/// `vectors.bin` (raspivid -x inline motion vectors), read one frame at a time.
class InlineVectorReader {
 public:
  InlineVectorReader(const std::string& path, InlineVectorLayout layout);
  ~InlineVectorReader();
  InlineVectorReader(const InlineVectorReader&) = delete;
  InlineVectorReader& operator=(const InlineVectorReader&) = delete;
  std::size_t frames() const noexcept { return frames_; }
  /// The next frame's records (layout.bytes_per_frame() bytes), or nullptr at the end.
  const std::uint8_t* next();

 private:
  std::string path_;
  std::FILE* f_ = nullptr;
  InlineVectorLayout layout_;
  std::size_t frames_ = 0, index_ = 0;
  std::vector<std::uint8_t> buf_;
};

/// Sensor file names and headers of the format.
inline const std::vector<std::string>& gyro_header() {
  static const std::vector<std::string> h{"t_s", "wx_rps", "wy_rps", "wz_rps"};
  return h;
}
inline const std::vector<std::string>& range_header() {
  static const std::vector<std::string> h{"t_s", "range_m"};
  return h;
}
inline const std::vector<std::string>& attitude_header() {
  static const std::vector<std::string> h{"t_s", "roll_rad", "pitch_rad"};
  return h;
}
inline const std::vector<std::string>& truth_header() {
  static const std::vector<std::string> h{"t_s", "x_m", "y_m", "height_m", "roll_rad", "pitch_rad", "yaw_rad"};
  return h;
}

struct TruthRow {
  double t_s, x_m, y_m, height_m, roll_rad, pitch_rad, yaw_rad;
};
std::vector<TruthRow> read_truth(const std::string& path);

/// A whole numeric CSV read by column name: every `required` column must be in the header, an
/// `optional` one may be, others are ignored. Values are finite numbers; errors name file:line.
struct NamedCsv {
  std::vector<bool> optional_present;     ///< per optional column
  std::vector<std::vector<double>> rows;  ///< required columns, then optional ones (NaN if absent)
  std::vector<std::size_t> lines;         ///< the file line of each row
};
NamedCsv read_csv_by_name(const std::string& path, const std::vector<std::string>& required,
                          const std::vector<std::string>& optional = {});

bool file_exists(const std::string& path);

/// Writes a recording while it happens (egoflow live/record): camera.yaml at once, then frames,
/// vectors and sensor rows as they come, in the formats the readers take, flushed twice a second
/// and completely on close(). Each stream may be written from its own thread.
class RecordingWriter {
 public:
  /// Creates `dir` (and parents) and camera.yaml; throws FormatError naming what cannot be written.
  RecordingWriter(const std::string& dir, const CameraModel<double>& cam);
  ~RecordingWriter();
  RecordingWriter(const RecordingWriter&) = delete;
  RecordingWriter& operator=(const RecordingWriter&) = delete;
  /// One camera frame: its time and, for every frame but the first, its raspivid-layout records.
  void frame(double t_s, const std::uint8_t* records);
  void gyro(double t_s, double wx, double wy, double wz);
  void range(double t_s, double range_m);
  void attitude(double t_s, double roll_rad, double pitch_rad);
  /// Flushes and closes every file (also done by the destructor). Throws FormatError if a write failed.
  void close();
  const std::string& dir() const noexcept { return dir_; }
  std::size_t frames() const noexcept;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  std::string dir_;
};

/// Reads one line of f (without the newline; a trailing '\r' removed); false at the end.
bool read_line(std::FILE* f, std::string& out);

}  // namespace egoflow::recorded
