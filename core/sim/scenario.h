#pragma once
// A simulated laparoscopy: everything `trocar simulate` needs, as plain structs.
// Defaults live here (one place) and describe a slow survey; the files under
// config/scenarios/ override what differs. Every key is documented in
// docs/scenarios.md; loading is strict (unknown key, wrong type, impossible value →
// InputError naming file, line and key).
#include <array>
#include <cstdint>
#include <string>
#include <vector>

namespace trocar {

/// A smooth change of a degree of freedom: `delta` added over `duration_s` from `start_s`
/// (quintic smootherstep, so velocity and acceleration are continuous).
struct Ramp {
  double start_s = 0.0;
  double duration_s = 1.0;
  double delta = 0.0;
};

/// One degree of freedom over time: mean + Σ amplitude_k sin(2π freq_k t + φ_k) + ramps,
/// with the phases φ_k drawn from the seed.
struct DofMotion {
  double mean = 0.0;
  std::vector<double> amplitude;
  std::vector<double> freq_hz;
  std::vector<Ramp> ramps;
};

struct MotionOptions {
  double tilt_deg = 35.0;  ///< nominal shaft angle from the vertical (towards +x)
  DofMotion pivot_x_deg{0.0, {12.0, 4.0}, {0.045, 0.17}, {}};  ///< swing about the world x axis
  DofMotion pivot_y_deg{0.0, {14.0, 3.0}, {0.06, 0.21}, {}};   ///< swing about the shaft's y axis
  DofMotion roll_deg{0.0, {6.0}, {0.05}, {}};                  ///< about the shaft
  DofMotion insertion_m{0.085, {0.008}, {0.04}, {}};           ///< trocar → camera along the shaft
};

struct CameraOptions {
  int width = 1920;
  int height = 1080;
  double rate_hz = 60.0;
  double hfov_deg = 75.0;
  double baseline_m = 0.0045;
  std::array<double, 5> distortion{-0.28, 0.09, 0.0004, -0.0003, 0.0};  ///< k1 k2 p1 p2 k3
  double right_yaw_deg = 0.15;   ///< small toe-in/misalignment of the right lens (realism)
  double exposure_s = 0.008;     ///< used by motion blur
};

struct ScopeOptions {
  std::string type = "zero";  ///< zero | oblique30 | paper-x
  /// Shaft axis offset from c0's centre (m); default: half the baseline to the right.
  std::array<double, 3> shaft_offset_m{0.00225, 0.0, 0.0};
};

struct ImuBoardOptions {
  /// Position on the handle in the shaft frame: x, y lateral, z metres *behind* the camera.
  std::array<double, 3> position_m{0.03, 0.0, 0.30};
  std::array<double, 3> rpy_deg{90.0, 0.0, 0.0};  ///< mount rotation R_s_i (roll-pitch-yaw)
  double time_offset_s = 0.166;                   ///< stamp = true time + offset (paper §V-C)
  std::array<double, 3> gyro_bias_dps{0.05, -0.08, 0.03};
  std::array<double, 3> accel_bias{0.05, -0.03, 0.08};  ///< m/s²
  double accel_scale = 1.01;                            ///< d_a
  std::array<double, 3> mag_bias_ut{4.0, -2.5, 1.5};
  double mag_scale = 0.97;  ///< d_m
  double gyro_noise_density = 1.2e-4;
  double gyro_random_walk = 2.0e-5;
  double accel_noise_density = 1.8e-3;
  double accel_random_walk = 3.0e-4;
  double mag_noise_ut = 0.4;
};

struct ImuOptions {
  double rate_hz = 220.0;
  double mag_rate_hz = 25.0;
  /// Added to every board's gyro bias in the *calibration* written with the sequence (the
  /// data keep the true bias): how the odometry copes with an imperfect bias calibration.
  std::array<double, 3> calibration_gyro_bias_error_dps{0.0, 0.0, 0.0};
  std::vector<ImuBoardOptions> boards{ImuBoardOptions{},
                                      ImuBoardOptions{{-0.025, 0.02, 0.27},
                                                      {-90.0, 0.0, 180.0},
                                                      0.166,
                                                      {-0.04, 0.06, 0.07},
                                                      {-0.06, 0.04, -0.05},
                                                      0.99,
                                                      {-3.0, 1.5, 2.0},
                                                      1.02}};
};

struct IrOptions {
  double rate_hz = 20.0;
  double noise_m = 0.00025;
  double noise_rad = 0.0005;
  double time_offset_s = 0.100;
  /// The tracker's marker on the scope, in camera c0 (T_c_m): the tracker reports T_w_m.
  /// Zero: the marker sits on the camera and the tracker reports the camera's pose.
  std::array<double, 3> marker_position_m{0, 0, 0};
  std::array<double, 3> marker_rpy_deg{0, 0, 0};
};

/// A flat chessboard held in front of the scope (`trocar calibrate camera`): `squares` columns
/// by rows, alternating from a black one at the board's origin, in a white margin. Its frame b:
/// origin at the first square's outer corner, x along the columns, y along the rows, z out of
/// the printed face. Its centre moves about `centre_m` by the offsets (world axes), its face
/// turns about the world's x, then y, then its own normal, from facing up (+z).
struct BoardOptions {
  std::array<int, 2> squares{0, 0};  ///< columns, rows; 0: no board
  double square_m = 0.005;
  double margin_m = 0.004;
  std::array<double, 3> centre_m{0.0, 0.0, -0.15};
  DofMotion x_m{}, y_m{}, z_m{};
  DofMotion tilt_x_deg{}, tilt_y_deg{}, spin_deg{};
};

struct SceneOptions {
  std::array<double, 3> cavity_axes_m{0.15, 0.12, 0.10};  ///< abdomen ellipsoid semi-axes
  int organs = 6;                                         ///< spheres on the floor
  double field_ut = 48.6;                                 ///< Munich
  double inclination_deg = 64.0;
  std::array<double, 3> dipole_moment{0.0, 0.0, 0.0};  ///< A·m², a table-like distortion
  std::array<double, 3> dipole_position_m{0.0, 0.0, -0.45};
  int texture_size = 1024;  ///< cube-map face size of each surface
  BoardOptions board;
};

struct Interval {
  double start_s = 0.0;
  double duration_s = 1.0;
  double density = 1.0;  ///< smoke only: 0 … 1
};

struct DisturbanceOptions {
  int instruments = 0;               ///< rigid instruments through other ports
  double instrument_speed = 1.0;     ///< scale of their motion
  std::vector<Interval> occlusions;  ///< full occlusions (fogged / wiped lens)
  std::vector<Interval> smoke;
  double breathing_amplitude_m = 0.0;
  double breathing_freq_hz = 0.25;
  /// Phase of the breath at t = 0 (0: the floor at its mean height and rising). A patient
  /// breathes at any phase when tracking starts; a start at the mean favours an estimate taken
  /// from the first pose alone over one averaged over the first second.
  double breathing_phase_rad = 0.0;
};

struct RenderOptions {
  double noise_sigma = 2.0;   ///< grey levels
  double vignetting = 0.35;   ///< brightness loss at the corners
  double specular = 0.6;
  double brightness = 1.0;
  int motion_blur_samples = 1;  ///< >1: average over the exposure
};

struct Scenario {
  std::string name = "default";
  std::string description;
  double duration_s = 20.0;
  uint64_t seed = 1;
  int64_t start_time_ns = 1'000'000'000'000'000'000;
  CameraOptions camera;
  ScopeOptions scope;
  MotionOptions motion;
  ImuOptions imu;
  IrOptions ir;
  SceneOptions scene;
  DisturbanceOptions disturbances;
  RenderOptions render;
};

/// Names of the scenarios shipped in config/scenarios (built into the binary).
std::vector<std::string> builtinScenarioNames();

/// Loads a scenario by built-in name or YAML path, then applies `overrides`
/// ("key.path=value", a YAML value) in order. Throws InputError naming file, line and key.
Scenario loadScenario(const std::string& name_or_path, const std::vector<std::string>& overrides = {});

/// Parses scenario YAML text (`origin` names it in messages).
Scenario parseScenario(const std::string& yaml, const std::string& origin,
                       const std::vector<std::string>& overrides = {});

/// The fully resolved scenario as YAML (every key), for the sequence's record.
std::string scenarioToYaml(const Scenario& s);

}  // namespace trocar
