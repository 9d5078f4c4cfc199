// The unit sphere S^2: tangent basis, Exp/Log, rotation between unit vectors.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace tunnelsam::s2 {

// Orthonormal 3x2 basis of the tangent plane at unit x. Deterministic function of x
// (Householder reflection of the axis with the largest |x_i|, as in Ceres' sphere manifold),
// so the same x always gives the same chart.
Eigen::Matrix<double, 3, 2> TangentBasis(const Eigen::Vector3d& x);

// Exp_x(v): follow the great circle from unit x in the direction of the tangent vector
// v (3-vector, v . x = 0) for |v| radians.
Eigen::Vector3d Exp(const Eigen::Vector3d& x, const Eigen::Vector3d& v);

// Log_x(y): the tangent vector at x pointing to y, with length the angle between them.
// y need not be unit. Undefined at y = -x (returns zero there).
Eigen::Vector3d Log(const Eigen::Vector3d& x, const Eigen::Vector3d& y);

// Angle between two (not necessarily unit) vectors, stable for small and near-pi angles.
double Angle(const Eigen::Vector3d& a, const Eigen::Vector3d& b);

// Smallest rotation taking direction a to direction b (any axis perpendicular to a when
// they are antipodal).
Eigen::Quaterniond RotationBetween(const Eigen::Vector3d& a, const Eigen::Vector3d& b);

}  // namespace tunnelsam::s2
