#pragma once
// `egoflow sim`: renders a flight over textured ground, encodes it with libx264 and writes a
// complete recording (docs/recording-format.md) with emulated sensors and ground truth.
//
// The vectors in vectors.bin are the encoder's own (decoded back with vector export) reduced to
// what the Pi's encoder gives: one per 16×16 macroblock, rounded to its 2-pixel resolution,
// clamped to ±64 px, with the SAD of the block against the previous frame at that vector; blocks
// the encoder coded intra carry an arbitrary vector (and their SAD), as on the Pi.
#include <cstdint>
#include <functional>
#include <string>

#include "egoflow/sim/render.hpp"
#include "egoflow/sim/trajectory.hpp"

namespace egoflow::sim {

struct SensorErrors {
  double gyro_rate_hz = 200;
  double gyro_bias_sigma_rps = 0.005;  ///< per-axis constant bias drawn with this σ (~0.3 °/s)
  double gyro_noise_rps = 0.002;       ///< white noise per sample (~0.11 °/s: the L3GD20H at 200 Hz)
  // The real world's gyro (issue 27); all zero: an ideal one.
  double gyro_bias_walk_rps_per_sqrt_s = 0;                         ///< random walk of the bias, per axis
  double gyro_bias_drift_rps_per_s = 0;                             ///< a steady drift of every axis' bias (a warming die)
  double gyro_scale_error = 0;                                      ///< the gyro reads (1 + this) × the rate, every axis
  Eigen::Vector3d gyro_misalignment_rad = Eigen::Vector3d::Zero();  ///< gyro axes turned from the camera's (rotation vector)
  /// Camera clock = gyro clock + this (EgoMotionOptions::gyro_time_offset_s): a gyro sample
  /// stamped t measured the rate at camera time t + offset.
  double gyro_time_offset_s = 0;
  double range_rate_hz = 10;
  double range_noise_m = 0.003;  ///< σ = range_noise_m + range_noise_rel · range
  double range_noise_rel = 0.005;
  double range_resolution_m = 0.001;
  double range_min_m = 0.30, range_max_m = 5.0;  ///< HRLV-EZ4: below → the minimum, beyond → the maximum
  double range_no_echo_probability = 0.01;       ///< a reading of range_max_m (no echo)
  double attitude_rate_hz = 50;
  double attitude_offset_sigma_rad = 0.005;  ///< constant per-axis offset of the autopilot's estimate
  double attitude_noise_rad = 0.002;
};

/// What the Raspberry Pi's VideoCore encoder adds to an ideal encoder's vectors, as measured on a
/// real picamera recording (640×480, 30 fps, a static camera watching a person walk through the
/// view, issue 17): x264's vectors over a still, textured scene are exact, the
/// Pi's are not.
struct PiEncoderModel {
  /// Share of vector components one 2-px step off where the scene is static (measured on the Pi: 3.3 %; the
  /// interval model with σ = 0.25 px gives that a probability of ~6·10⁻⁵).
  double off_step_share = 0.028;
  /// Blocks next to one the encoder got wrong (a moving object, an occlusion) read an unrelated
  /// vector with this probability: the long tail "on and around the person", up to ±64 px.
  double halo_share = 0.35;
  double halo_scale_px = 12;  ///< scale of the tail (Laplace), clamped to ±64
  /// picamera's default intra period: every 60th frame is an I-frame, whose vectors block holds
  /// all zeros (vectors and SADs); x264 is given the same keyint (that its stream then has IDR
  /// frames there is not checked yet: the h264 replay reads those frames as ok).
  int intra_period = 60;
  /// The camera's image noise (grey levels) and the encoder's cheap search (diamond, one
  /// sub-pel refinement) give the H.264 partitions their quarter-pel spread (measured on the Pi:
  /// 43 % of the partitions exactly zero, inlier residual RMS 0.75 px).
  double image_noise_dn = 5;
  std::string x264_search = "me=dia:subme=1:merange=16";
};

enum class EncoderModel {
  x264,  ///< x264's vectors rounded to the Pi's 2 px (an ideal encoder)
  pi,    ///< plus what the Pi's encoder does (PiEncoderModel)
};

/// What camera.yaml says against the camera the frames were rendered with (issue 27): the
/// recording's camera.yaml carries these errors, the images do not.
struct CalibrationError {
  double focal_rel = 0;                                    ///< written fx, fy = (1 + this) × the true ones
  Eigen::Vector2d principal_px = Eigen::Vector2d::Zero();  ///< written cx, cy = true + this
  double k1 = 0;                                           ///< added to the written k1
};

/// A vibration of the camera above the frame rate (motor imbalance): roll and pitch
/// oscillate at frequency_hz with this amplitude, 90° apart.
struct Vibration {
  double amplitude_rad = 0;
  double frequency_hz = 80;
};

struct SimOptions {
  std::string out_dir;
  std::string preset = "squares";                 ///< used when trajectory_path is empty
  std::string trajectory_path;                    ///< a waypoint/trajectory CSV (see load_trajectory)
  Attitude file_attitude = Attitude::multirotor;  ///< tilt for a trajectory file without attitude columns
  double seconds = 20;                            ///< preset length; a file's own length otherwise
  std::uint64_t seed = 1;
  std::string camera_path;  ///< camera.yaml; empty: 480×480, f = 530 px, no distortion
  double fps = 0;           ///< 0: camera.yaml's fps (30 without one)
  GroundOptions ground;
  RenderOptions render;
  double brightness_amplitude = 0;  ///< gain = 1 + a·sin(2πt / period) (auto-exposure, clouds)
  double brightness_period_s = 5;
  int moving_objects = 0;  ///< discs moving on the ground near the vehicle
  double object_radius_m = 0.12;
  double drop_probability = 0;  ///< each frame after the first is lost with this probability
  double jitter_s = 0;          ///< σ of the capture time around its nominal slot
  std::string x264_preset = "medium";
  int crf = 20;
  SensorErrors sensors;
  bool write_attitude = true;
  EncoderModel encoder = EncoderModel::x264;
  PiEncoderModel pi;  ///< used with EncoderModel::pi (its image noise replaces render.noise_dn)
  CalibrationError calibration_error;
  Vibration vibration;
};

struct SimSummary {
  std::size_t frames = 0, dropped = 0;
  double path_length_m = 0;
  double seconds_wall = 0;
  std::string encoder;
  /// How good the encoder's vectors were against the true flow (before the 2-px rounding):
  /// median error, and the share of blocks off by more than 4 px or coded intra.
  double median_vector_error_px = 0, outlier_share = 0;
  Eigen::Vector3d gyro_bias_rps = Eigen::Vector3d::Zero();      ///< the constant bias drawn for gyro.csv
  Eigen::Vector3d gyro_bias_end_rps = Eigen::Vector3d::Zero();  ///< the bias at the last sample (with walk and drift)
};

/// Writes the recording into opt.out_dir (created if missing). Throws std::runtime_error or
/// recorded::FormatError with a message naming the bad input.
SimSummary simulate(const SimOptions& opt, const std::function<void(std::size_t done, std::size_t total)>& progress = {});

}  // namespace egoflow::sim
