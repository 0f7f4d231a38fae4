#pragma once
// The manifold of a pose block (pose_block.h): SO(3) as Eigen's quaternion, times R^3. Includes
// Ceres: only the optimiser's .cpp and its tests include this.
#include <ceres/manifold.h>
#include <ceres/product_manifold.h>

namespace trocar {

using PoseManifold =
    ceres::ProductManifold<ceres::EigenQuaternionManifold, ceres::EuclideanManifold<3>>;

}  // namespace trocar
