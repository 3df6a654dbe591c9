#pragma once
// egoflow::i2c — the paper's gyroscope, an ST L3GD20H (or L3GD20) on a Linux I²C bus through
// i2c-dev. The FIFO runs in stream mode, so no sample is lost between reads as long as the reader
// comes at least every 32 samples (160 ms at 200 Hz); each read takes everything the FIFO holds in
// one burst. Samples are timestamped on CLOCK_MONOTONIC from the FIFO level and the read times
// of the last reads, which also give the part's real output rate (a few % off nominal).
//
// All system calls go through the small `Device` interface, so the driver is tested against an
// emulated register map at the i2c-dev boundary (tests/i2c); no gyro exists on the build machines.
#include <Eigen/Core>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace egoflow::i2c {

/// The operating-system boundary: the calls the driver makes, with the kernel's semantics (−1 and
/// errno on failure). ioctl carries I2C_FUNCS and I2C_RDWR.
class Device {
 public:
  virtual ~Device() = default;
  virtual int open(const char* path, int flags) = 0;
  virtual int close(int fd) = 0;
  virtual int ioctl(int fd, unsigned long request, void* arg) = 0;
  virtual double monotonic_s() = 0;  ///< CLOCK_MONOTONIC
  virtual void sleep_s(double seconds) = 0;
};
std::shared_ptr<Device> system_device();

enum class GyroStatus : std::uint8_t {
  ok = 0,
  no_data,      ///< nothing new in the FIFO yet
  overrun,      ///< the FIFO overflowed since the last read: samples were lost (readings still delivered)
  nack,         ///< the device did not acknowledge (wrong address, not powered, wiring)
  timeout,      ///< the bus timed out (clock stretching, a stuck bus)
  bus_error,    ///< another i2c-dev error (the message says which)
  wrong_id,     ///< WHO_AM_I is neither 0xD7 (L3GD20H) nor 0xD4 (L3GD20)
  stuck,        ///< the output has not changed for stuck_samples samples (a dead sensor reads noise)
  device_lost,  ///< the bus device went away; the driver reopens it on later polls
};
const char* to_string(GyroStatus s) noexcept;

struct GyroReading {
  double t_s = 0;                                      ///< CLOCK_MONOTONIC − clock_origin_s
  Eigen::Vector3d rate_rps = Eigen::Vector3d::Zero();  ///< bias-corrected, sensor axes
};

struct L3gd20hOptions {
  std::string bus = "/dev/i2c-1";
  int address = 0;                 ///< 0: probe 0x6B, then 0x6A (SDO high / low)
  double odr_hz = 200;             ///< 100, 200, 400 or 800
  double bandwidth_hz = 70;        ///< low-pass cut-off: the nearest the chosen rate offers
  int full_scale_dps = 245;        ///< 245, 500 or 2000
  double clock_origin_s = 0;       ///< subtracted from CLOCK_MONOTONIC (the recording clock)
  int stuck_samples = 200;         ///< identical raw outputs in a row that count as a stuck sensor
  double reopen_interval_s = 0.5;  ///< how often a lost device is looked for again
};

/// Configuration the part actually runs (after rounding the request to what it offers).
struct L3gd20hConfig {
  int address = 0;
  std::uint8_t who_am_i = 0;
  double odr_hz = 0, bandwidth_hz = 0;
  int full_scale_dps = 0;
  double sensitivity_dps_per_lsb = 0;  ///< 8.75, 17.5 or 70 mdps/LSB
  std::uint8_t ctrl1 = 0, ctrl4 = 0, ctrl5 = 0, fifo_ctrl = 0;
};

/// The register values for a request (pure: no bus access). Throws std::invalid_argument for an
/// unsupported rate or full scale.
L3gd20hConfig l3gd20h_config(const L3gd20hOptions& opt);

class L3gd20h {
 public:
  explicit L3gd20h(const L3gd20hOptions& opt, std::shared_ptr<Device> dev = system_device());
  ~L3gd20h();
  L3gd20h(const L3gd20h&) = delete;
  L3gd20h& operator=(const L3gd20h&) = delete;

  /// Opens the bus, probes the address and WHO_AM_I, configures rate, bandwidth, full scale, block
  /// data update and the FIFO in stream mode. ok or the failure (message() says more).
  GyroStatus open();
  /// Appends every sample the FIFO holds to `out` (no allocation once `out` has capacity for 32).
  /// After a failure the next polls reopen and reconfigure the device on their own.
  GyroStatus poll(std::vector<GyroReading>& out);
  /// Die temperature, °C: the part gives −1 LSB/°C with an uncalibrated offset; egoflow reports
  /// 25 − OUT_TEMP, good for following drift, not as a thermometer. NaN if the read fails.
  double temperature_c();
  /// Averages `seconds` of samples while the vehicle stands still and keeps the mean as the bias.
  /// Fails (returns false, message() says why) if the rate varies more than the part's noise
  /// allows (it moved) or the bus fails. Readings from poll() are corrected from then on.
  bool calibrate_bias(double seconds, double max_noise_dps = 0.5);
  void set_bias_rps(const Eigen::Vector3d& b) noexcept { bias_rps_ = b; }
  const Eigen::Vector3d& bias_rps() const noexcept { return bias_rps_; }
  /// The last calibration's standard error of the mean per axis (rad/s; 0 before one): what the
  /// bias is known to, the prior the estimator's bias filters start from.
  const Eigen::Vector3d& bias_sigma_rps() const noexcept { return bias_sigma_rps_; }

  const L3gd20hConfig& config() const noexcept { return cfg_; }
  /// The output rate the sample clock has measured (Hz).
  double measured_odr_hz() const noexcept { return period_s_ > 0 ? 1.0 / period_s_ : 0; }
  const std::string& message() const noexcept { return message_; }
  std::size_t samples() const noexcept { return samples_; }
  std::size_t overruns() const noexcept { return overruns_; }
  std::size_t recoveries() const noexcept { return recoveries_; }

 private:
  GyroStatus read_regs(std::uint8_t reg, std::uint8_t* out, std::size_t n);
  GyroStatus write_reg(std::uint8_t reg, std::uint8_t value);
  GyroStatus fail(GyroStatus s, const std::string& what);
  GyroStatus configure();
  void close_bus();
  void timestamp(std::size_t first, std::size_t n, double t_read, bool overrun, std::vector<GyroReading>& out);

  L3gd20hOptions opt_;
  std::shared_ptr<Device> dev_;
  L3gd20hConfig cfg_;
  int fd_ = -1;
  bool configured_ = false;
  double last_open_attempt_s_ = -1e300;
  std::string message_;
  Eigen::Vector3d bias_rps_ = Eigen::Vector3d::Zero();
  Eigen::Vector3d bias_sigma_rps_ = Eigen::Vector3d::Zero();
  // Sample clock: the last reads' (sample index, read time) and the measured period.
  static constexpr std::size_t kClockReads = 128;
  std::int64_t clock_index_[kClockReads] = {};
  double clock_time_[kClockReads] = {};
  std::size_t clock_head_ = 0, clock_reads_ = 0;
  double period_s_ = 0;
  std::int16_t last_raw_[3] = {0, 0, 0};
  int same_raw_ = 0;
  std::size_t samples_ = 0, overruns_ = 0, recoveries_ = 0;
  std::uint8_t burst_[32 * 6];
};

}  // namespace egoflow::i2c
