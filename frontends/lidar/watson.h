// The Watson distribution on S^2 (thesis §7.3): density exp(k (mu.x)^2) / (4 pi M(k)) with
// M(k) = M(1/2, 3/2, k) = int_0^1 exp(k t^2) dt (Kummer), girdle for k < 0 (tunnel-wall
// normals: perpendicular to the axis mu), bipolar for k > 0. Maximum-likelihood fit from the
// scatter matrix (Mardia & Jupp §10.3), concentration from the exact inverse of
// D(k) = E[(mu.x)^2] (eq. 7.17), the likelihood of a direction being the mode (eq. 7.14-7.15,
// in closed form with a Bessel function instead of the thesis' lookup tables), and the
// hypothesis search on a subdivided icosphere with priors (eq. 7.20-7.22).
#pragma once

#include <Eigen/Core>
#include <vector>

namespace tunnelsam::watson {

double Kummer(double k);  // M(1/2, 3/2, k)
double Density(const Eigen::Vector3d& x, const Eigen::Vector3d& mu, double k);
double LogDensity(const Eigen::Vector3d& x, const Eigen::Vector3d& mu, double k);
double D(double k);  // E[(mu.x)^2] under W(mu, k); increasing in k
// k with D(k) = d, d in (0, 1); |D(k) - d| < 1e-12 (bisection-safeguarded Newton).
double InverseD(double d);
// Likelihood that x is the mode: W itself for k >= 0; for a girdle (k < 0) the density
// integrated over the great circle perpendicular to x (eq. 7.15):
// exp(c/2) I0(c/2) / (2 M(k)) with c = k (1 - (mu.x)^2).
double ModeLikelihood(const Eigen::Vector3d& x, const Eigen::Vector3d& mu, double k);

enum class Shape { kGirdle, kBipolar, kUniform };

struct Fit {
  Eigen::Vector3d mode = Eigen::Vector3d::UnitX();  // unit; sign arbitrary (axial)
  double kappa = 0;
  Shape shape = Shape::kUniform;
  Eigen::Vector3d eigenvalues = Eigen::Vector3d::Zero();  // of the scatter, ascending
  double log_likelihood = 0;                              // per sample
};

// Maximum likelihood over both shapes: girdle (mode = smallest-eigenvalue eigenvector) or
// bipolar (largest), whichever explains the data better; `uniform` when |kappa| < 1.
// Weights optional (same size as x, >= 0).
Fit FitMaximumLikelihood(const std::vector<Eigen::Vector3d>& x,
                         const std::vector<double>* weights = nullptr);

// Vertices of an icosphere subdivided `level` times (12, 42, 162, 642, 2562, ...), unit.
std::vector<Eigen::Vector3d> Icosphere(int level);

struct Prior {
  Fit fit;
  double gamma = 1;  // weight, decreasing with the distance to the knot of concern
};

struct ModeSearch {
  Eigen::Vector3d mode = Eigen::Vector3d::UnitX();
  double kappa = 0;  // from the weighted effective eigenvalue
  double score = 0;
  std::vector<double> weights;  // eq. 7.22, per normal
};

// Scores every hypothesis h (eq. 7.20): -sum(kappa_i^2 + (h.n_i)^2) + sum gamma_j log W_m,j(h),
// takes the best, the point weights of eq. 7.22 and the concentration from the weighted mean
// of (n_i.mu)^2 (eq. 7.21 writes |n_i.mu|; D needs the square, as in eq. 7.17).
ModeSearch SearchGirdleMode(const std::vector<Eigen::Vector3d>& normals,
                            const std::vector<double>& curvatures, const std::vector<Prior>& priors,
                            const std::vector<Eigen::Vector3d>& hypotheses);

}  // namespace tunnelsam::watson
