#pragma once
// Two-view triangulation and the epipolar error, for the stereo rig's keyframe matching.
#include <Eigen/Core>

#include "core/geometry/se3.h"

namespace trocar {

/// Midpoint triangulation of two unit bearings, b0 in c0 and b1 in c1, with p_c0 = T_c0_c1 p_c1.
/// With t = t_c0_c1 and d = R_c0_c1 b1 (c1's ray in c0), the rays are l0 b0 and t + l1 d; the
/// least-squares depths minimise |l0 b0 - t - l1 d|^2:
///
///   [ 1     -b0.d ] [l0]   [ b0.t ]
///   [ -b0.d  1    ] [l1] = [ -d.t ],   det = 1 - (b0.d)^2 = sin^2(parallax),
///
/// and p_c0 is the midpoint of the two closest points. Returns false (p_c0 untouched) if the rays
/// are near-parallel (parallax < 1e-6 rad, depth undetermined) or the point lies behind either
/// camera (l0 <= 0 or l1 <= 0). parallax_rad (optional) receives the angle between the rays,
/// written whenever it can be computed. Depth accuracy scales as depth^2 / (baseline * focal):
/// callers should gate on the parallax, not only on success.
bool triangulate(const Eigen::Vector3d& bearing_c0, const Eigen::Vector3d& bearing_c1,
                 const SE3d& T_c0_c1, Eigen::Vector3d* p_c0, double* parallax_rad = nullptr);

/// |x0^T E x1| for normalized homogeneous points x0 = (x, y, 1) in c0 and x1 in c1 (zero for a
/// true correspondence with E = hat(t_c0_c1) R_c0_c1, StereoRig::essential()). It scales with
/// |t|: with E of a unit-length t and a near-rectified rig it is the distance of x0 from the
/// epipolar line of x1 in the normalized plane (~ pixels / focal length).
double epipolarError(const Eigen::Vector3d& x0, const Eigen::Vector3d& x1,
                     const Eigen::Matrix3d& E);

}  // namespace trocar
