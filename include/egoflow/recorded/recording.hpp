#pragma once
// The recording format (docs/recording-format.md): readers and writers for a recording directory.
// This is the recorded-file backend: every live source has a twin here, so the whole pipeline
// runs in CI. Errors are exceptions (a file boundary), each naming the file, the line or byte
// offset, and what was expected.
#include <cstdint>
#include <cstdio>
#include <functional>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "egoflow/core/field/motion_field.hpp"
#include "egoflow/core/geometry/camera.hpp"

namespace egoflow::recorded {

/// A malformed or unreadable input file.
class FormatError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// `camera.yaml` (OpenCV FileStorage YAML as OpenCV's calibration sample writes it).
CameraModel<double> read_camera_yaml(const std::string& path);
void write_camera_yaml(const std::string& path, const CameraModel<double>& cam);

/// What was cut off the end of a recording's files (a power loss, a SIGKILL while recording): one
/// sentence per file, each naming it. A reader given a Cut takes the whole records before the cut
/// and notes what it dropped; without one, it throws as for any other damage.
using Cut = std::vector<std::string>;

/// `frames.pts` (raspivid -pts, "# timecode format v2", one time in ms per line) → seconds.
/// With `cut`: an unterminated last line that does not parse (or trailing NUL bytes, what a file
/// system leaves of unwritten blocks) is dropped and noted; a file cut before its first frame has
/// none. Damage before the last line is still an error.
std::vector<double> read_frames_pts(const std::string& path, Cut* cut = nullptr);
void write_frames_pts(const std::string& path, const std::vector<double>& t_s);

/// Streaming CSV reader with a fixed header of numeric columns. Every row must have exactly the
/// header's fields, each a finite number; the first column is a time that must not go backwards.
class CsvReader {
 public:
  /// With `cut`: an unterminated last line that is not a whole row (and trailing NUL bytes) is not
  /// read, and noted there; an empty file or one cut inside its header has no rows.
  CsvReader(const std::string& path, const std::vector<std::string>& header, Cut* cut = nullptr);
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
  std::size_t offset_ = 0, end_ = std::size_t(-1);  // bytes read; where the rows end (a cut)
  double last_t_ = -1e300;
  std::string buf_;
};

/// `vectors.bin` (raspivid -x inline motion vectors), read one frame at a time.
class InlineVectorReader {
 public:
  /// With `cut`: a partial last frame is not read, and noted there (else it is an error).
  InlineVectorReader(const std::string& path, InlineVectorLayout layout, Cut* cut = nullptr);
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

/// `gyro_calibration.csv`: what the gyro reads at rest and how well that is known, the bias
/// filters' prior (a live run's start calibration or its configured one).
inline const std::vector<std::string>& gyro_calibration_header() {
  static const std::vector<std::string> h{"bias_x_rps", "bias_y_rps", "bias_z_rps", "bias_sigma_rps"};
  return h;
}
struct RecordedGyroCalibration {
  Eigen::Vector3d bias_rps = Eigen::Vector3d::Zero();
  double bias_sigma_rps = 0;
};
/// One row; a σ that is not positive, or more or fewer rows, is an error naming the file.
RecordedGyroCalibration read_gyro_calibration(const std::string& path);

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

/// A recording's frames as far as its files agree (docs/recording-format.md, "A cut recording").
/// A recording cut at its end (every file a whole prefix, or ending mid-record, frames.pts and
/// vectors.bin disagreeing by at most max(10, 2 s of frames)) yields the longest consistent prefix
/// and what was cut; damage anywhere else throws FormatError as before.
struct RecordingIndex {
  std::string dir;
  CameraModel<double> camera;
  std::vector<double> frame_times_s;  ///< the frames to replay
  Cut cut;                            ///< what was cut off the end; empty for a whole recording
  /// "recording cut: DIR: ..." naming the last whole frame and every cut, or "" for a whole recording.
  std::string warning() const;
};
/// `with_vectors`: vectors.bin is the motion source and must agree with frames.pts.
RecordingIndex index_recording(const std::string& dir, bool with_vectors);

struct RecordingWriterOptions {
  /// Pending records reach the files this often (a background thread writes and syncs them), so a
  /// cut loses at most this much and the frame path makes no system call.
  double flush_interval_s = 0.25;
  bool sync = true;              ///< fdatasync after each flush: what a power loss keeps
  bool refuse_existing = false;  ///< a directory that holds a recording (frames.pts) is refused
  /// Called once, from the writer's thread, when a write fails (ENOSPC...): the recording stops
  /// there, whole records before it stay readable, and frame()/gyro()/... go on returning at once.
  std::function<void(const std::string&)> on_failure;
  /// The write(2) to use (tests fake a full disk with it); null: ::write.
  long (*write_fn)(int fd, const void* buf, std::size_t n) = nullptr;
};

/// Writes a recording while it happens (egoflow live/record): camera.yaml and every file's header
/// at once (synced, with the directory), then frames, vectors and sensor rows as they come, in the
/// formats the readers take. Records are appended to memory; a thread writes them as whole records
/// every flush interval, the data files before frames.pts, and fdatasyncs them, so after a cut at
/// any moment the files hold whole records up to a flush ago (recorded::index_recording reads
/// that). Each stream may be written from its own thread.
class RecordingWriter {
 public:
  /// Creates `dir` (and parents), camera.yaml and the files; throws FormatError naming what cannot
  /// be written (or, with refuse_existing, the recording already there).
  RecordingWriter(const std::string& dir, const CameraModel<double>& cam, const RecordingWriterOptions& opt = {});
  ~RecordingWriter();
  RecordingWriter(const RecordingWriter&) = delete;
  RecordingWriter& operator=(const RecordingWriter&) = delete;
  /// One camera frame: its time and, for every frame but the first, its raspivid-layout records.
  void frame(double t_s, const std::uint8_t* records);
  void gyro(double t_s, double wx, double wy, double wz);
  void range(double t_s, double range_m);
  void attitude(double t_s, double roll_rad, double pitch_rad);
  /// The gyro calibration the run uses (gyro_calibration.csv), written and synced at once.
  void gyro_calibration(const Eigen::Vector3d& bias_rps, double bias_sigma_rps);
  /// Writes what is pending, syncs and closes every file (also done by the destructor). Throws
  /// FormatError naming the file and the error if a write failed.
  void close();
  const std::string& dir() const noexcept { return dir_; }
  std::size_t frames() const noexcept;
  /// Empty while every write succeeded; else what failed (the file, the error): the recording
  /// stopped there.
  std::string failure() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  std::string dir_;
};

/// Reads one line of f (without the newline; a trailing '\r' removed); false at the end.
/// `consumed` (optional) gets the bytes read including the newline, `terminated` whether it had one.
bool read_line(std::FILE* f, std::string& out, std::size_t* consumed = nullptr, bool* terminated = nullptr);

}  // namespace egoflow::recorded
