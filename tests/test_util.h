// Shared helpers for tests: seeded random rotations and central differences.
#pragma once

#include <ceres/cost_function.h>
#include <ceres/manifold.h>
#include <unistd.h>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iterator>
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

// Tangent-space Jacobians: analytic (ambient Jacobian times PlusJacobian) against central
// differences of f(Plus(x, d)) in d; worst block error relative to the block's largest entry.
inline double TangentJacobianError(const ceres::CostFunction& f, std::vector<double*> x,
                                   const std::vector<const ceres::Manifold*>& m, double h = 1e-6) {
  const int nr = f.num_residuals();
  std::vector<Eigen::MatrixXd> amb;
  std::vector<double*> jp;
  for (size_t b = 0; b < x.size(); ++b) {
    amb.emplace_back(nr, f.parameter_block_sizes()[b]);
  }
  std::vector<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>> ja;
  for (size_t b = 0; b < x.size(); ++b) ja.emplace_back(nr, f.parameter_block_sizes()[b]);
  for (auto& j : ja) jp.push_back(j.data());
  Eigen::VectorXd r0(nr);
  if (!f.Evaluate(x.data(), r0.data(), jp.data())) return 1e300;
  double worst = 0;
  for (size_t b = 0; b < x.size(); ++b) {
    const int amb_size = f.parameter_block_sizes()[b];
    const int tan = m[b] ? m[b]->TangentSize() : amb_size;
    Eigen::MatrixXd P = Eigen::MatrixXd::Identity(amb_size, tan);
    if (m[b]) {
      Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> Pr(amb_size, tan);
      m[b]->PlusJacobian(x[b], Pr.data());
      P = Pr;
    }
    const Eigen::MatrixXd analytic = ja[b] * P;
    Eigen::MatrixXd numeric(nr, tan);
    std::vector<double> orig(x[b], x[b] + amb_size), xp(amb_size);
    for (int k = 0; k < tan; ++k) {
      Eigen::VectorXd rp(nr), rm(nr);
      for (int sgn : {1, -1}) {
        std::vector<double> d(tan, 0.0);
        d[k] = sgn * h;
        if (m[b]) {
          m[b]->Plus(orig.data(), d.data(), xp.data());
        } else {
          for (int i = 0; i < amb_size; ++i) xp[i] = orig[i] + d[i];
        }
        std::copy(xp.begin(), xp.end(), x[b]);
        if (!f.Evaluate(x.data(), (sgn > 0 ? rp : rm).data(), nullptr)) return 1e300;
      }
      std::copy(orig.begin(), orig.end(), x[b]);
      numeric.col(k) = (rp - rm) / (2 * h);
    }
    const double scale = std::max(1e-9, numeric.cwiseAbs().maxCoeff());
    worst = std::max(worst, (analytic - numeric).cwiseAbs().maxCoeff() / scale);
  }
  return worst;
}

// The whole file as bytes ("" if it cannot be read).
inline std::string ReadFileBytes(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(f), {});
}

inline std::string TempDir(const std::string& name) {
  const auto p = std::filesystem::temp_directory_path() /
                 ("tunnelsam_test_" + name + "_" + std::to_string(::getpid()));
  std::filesystem::remove_all(p);
  std::filesystem::create_directories(p);
  return p.string();
}

}  // namespace tunnelsam::test
