// Gravity in the world frame W (z up), as DESIGN.md and IMU.md fix it.
#pragma once

#include <Eigen/Core>

namespace tunnelsam {

inline constexpr double kGravity = 9.81;  // [m/s^2]
inline Eigen::Vector3d GravityW() { return Eigen::Vector3d(0, 0, -kGravity); }

}  // namespace tunnelsam
