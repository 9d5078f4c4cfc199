// Shared helpers for tests: seeded random rotations and central differences.
#pragma once

#include <unistd.h>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdlib>
#include <filesystem>
#include <functional>
#include <random>
#include <string>

namespace tunnelsam::test {

inline Eigen::Quaterniond RandomQuaternion(std::mt19937_64& rng) {
  std::normal_distribution<double> n(0, 1);
  Eigen::Quaterniond q(n(rng), n(rng), n(rng), n(rng));
  return q.normalized();
}

inline Eigen::Vector3d RandomUnit(std::mt19937_64& rng) {
  std::normal_distribution<double> n(0, 1);
  return Eigen::Vector3d(n(rng), n(rng), n(rng)).normalized();
}

// Central-difference Jacobian of f: R^n -> R^m at x.
inline Eigen::MatrixXd NumericJacobian(
    const std::function<Eigen::VectorXd(const Eigen::VectorXd&)>& f, const Eigen::VectorXd& x,
    double h = 1e-6) {
  const Eigen::VectorXd f0 = f(x);
  Eigen::MatrixXd J(f0.size(), x.size());
  for (int i = 0; i < x.size(); ++i) {
    Eigen::VectorXd xp = x, xm = x;
    xp[i] += h;
    xm[i] -= h;
    J.col(i) = (f(xp) - f(xm)) / (2 * h);
  }
  return J;
}

// ../shared/data relative to the source tree (CI lays it beside the clone), or
// $TUNNELSAM_SHARED_DATA. Empty if absent.
inline std::string SharedDataDir() {
  if (const char* env = std::getenv("TUNNELSAM_SHARED_DATA")) return env;
  const std::filesystem::path p =
      std::filesystem::path(TUNNELSAM_SOURCE_DIR) / ".." / "shared" / "data";
  return std::filesystem::exists(p) ? p.lexically_normal().string() : std::string();
}

inline std::string TempDir(const std::string& name) {
  const auto p = std::filesystem::temp_directory_path() /
                 ("tunnelsam_test_" + name + "_" + std::to_string(::getpid()));
  std::filesystem::remove_all(p);
  std::filesystem::create_directories(p);
  return p.string();
}

}  // namespace tunnelsam::test
