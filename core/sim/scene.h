#pragma once
// The inside of an insufflated abdomen, in the world (trocar) frame: an ellipsoidal cavity
// whose top touches the trocar, organs as spheres on its floor, rigid instruments through
// other ports, and time-varying disturbances (breathing, smoke, a fogged lens).
// Surfaces carry procedural tissue textures (mottling, vessels, fine detail) as cube maps.
#include <Eigen/Core>
#include <cstdint>
#include <vector>

#include "core/geometry/se3.h"
#include "core/sim/board.h"
#include "core/sim/scenario.h"

namespace trocar {

/// A cube map of grey albedo over the directions of a unit sphere (6 faces of n×n texels).
struct CubeTexture {
  int n = 0;
  std::vector<uint8_t> texels;  ///< face-major: face*n*n + row*n + col
};

struct Sphere {
  Eigen::Vector3d c_w;
  double r = 0;
  int texture = 0;
  double breathing_phase = 0;
};

/// A straight instrument shaft from its port `entry_w` along `axis_w`, `length` long.
struct Instrument {
  Eigen::Vector3d entry_w;
  Eigen::Vector3d axis_w;
  double length = 0;
  double r = 0.0027;
};

/// Everything that changes with time, evaluated once per rendered frame.
struct SceneState {
  Eigen::Vector3d cavity_c_w;
  Eigen::Vector3d cavity_axes;
  std::vector<Sphere> organs;
  std::vector<Instrument> instruments;
  double smoke = 0;   ///< 0 … 1
  double fog = 0;     ///< 0 … 1: fogged / wiped lens (full occlusion at 1)
  double t_s = 0;
  bool board = false;  ///< a calibration board in the scene (scenario's scene.board)
  SE3d T_w_b;
};

class AbdomenScene {
 public:
  AbdomenScene(const SceneOptions& scene, const DisturbanceOptions& disturbances, uint64_t seed);

  SceneState state(double t_s) const;
  const CalibrationBoard& board() const { return board_; }
  const std::vector<CubeTexture>& textures() const { return textures_; }  ///< 0: cavity wall
  const std::vector<uint8_t>& detail() const { return detail_; }          ///< tileable
  int detailSize() const { return detail_n_; }
  const std::vector<uint8_t>& smokeTexture() const { return smoke_; }     ///< tileable
  int smokeSize() const { return smoke_n_; }

 private:
  SceneOptions opt_;
  DisturbanceOptions dist_;
  CalibrationBoard board_;
  std::vector<Sphere> organs_;
  std::vector<Eigen::Vector3d> ports_;
  std::vector<double> port_phase_;
  std::vector<CubeTexture> textures_;
  std::vector<uint8_t> detail_, smoke_;
  int detail_n_ = 0, smoke_n_ = 0;
};

}  // namespace trocar
