#include "frontends/lidar/watson.h"

#include <Eigen/Eigenvalues>
#include <cmath>
#include <map>

namespace tunnelsam::watson {
namespace {

constexpr double kGlX[8] = {0.0950125098376374, 0.2816035507792589, 0.4580167776572274,
                            0.6178762444026438, 0.7554044083550030, 0.8656312023878318,
                            0.9445750230732326, 0.9894009349916499};
constexpr double kGlW[8] = {0.1894506104550685, 0.1826034150449236, 0.1691565193950025,
                            0.1495959888165767, 0.1246289712555339, 0.0951585116824928,
                            0.0622535239386479, 0.0271524594117541};

// int_0^1 t^(2p) exp(k (t^2 - 1)) dt for k >= 0 (the integral scaled by exp(-k)): 16-point
// Gauss-Legendre on panels that halve towards t = 1, where the integrand concentrates
// (width ~ 1 / (2k)); accurate to ~1e-13 relative for k up to ~700.
double PositiveMoment(double k, int p) {
  double sum = 0;
  double a = 0;
  for (int j = 1; j <= 16; ++j) {
    const double b = j < 16 ? 1 - std::ldexp(1.0, -j) : 1.0;
    const double c = 0.5 * (a + b), h = 0.5 * (b - a);
    for (int i = 0; i < 8; ++i) {
      for (double t : {c - h * kGlX[i], c + h * kGlX[i]}) {
        sum += kGlW[i] * h * std::pow(t, 2 * p) * std::exp(k * (t * t - 1));
      }
    }
    a = b;
  }
  return sum;
}

}  // namespace

double Kummer(double k) {
  if (k < -1e-8) {
    const double a = std::sqrt(-k);
    return std::sqrt(M_PI) * std::erf(a) / (2 * a);
  }
  if (k < 1e-8) return 1 + k / 3;
  return PositiveMoment(k, 0) * std::exp(k);
}

double D(double k) {
  if (k < -1e-4) {
    // int t^2 e^{-a t^2} = sqrt(pi) erf(sqrt a) / (4 a^1.5) - e^{-a} / (2a), over M.
    const double a = -k, s = std::sqrt(a);
    const double m0 = std::sqrt(M_PI) * std::erf(s) / (2 * s);
    const double m2 = std::sqrt(M_PI) * std::erf(s) / (4 * a * s) - std::exp(-a) / (2 * a);
    return m2 / m0;
  }
  if (k < 1e-4) return 1.0 / 3 + 4.0 * k / 45;  // series: 1/3 + 4k/45 + O(k^2)
  return PositiveMoment(k, 1) / PositiveMoment(k, 0);
}

double InverseD(double d) {
  if (!(d > 0 && d < 1)) return d <= 0 ? -1e9 : 1e9;
  double lo = -1e7, hi = 1e4;
  double k = (d < 1.0 / 3) ? -0.5 / d : 1.0 / (2 * (1 - d));  // asymptotes of D
  k = std::clamp(k, lo, hi);
  for (int it = 0; it < 200; ++it) {
    const double f = D(k) - d;
    if (std::abs(f) < 1e-14) break;
    (f > 0 ? hi : lo) = k;
    // dD/dk = Var(t^2) > 0; a finite-difference slope is accurate enough to step.
    const double h = 1e-6 * std::max(1.0, std::abs(k));
    const double slope = (D(k + h) - D(k - h)) / (2 * h);
    double next = slope > 0 ? k - f / slope : 0.5 * (lo + hi);
    if (!(next > lo && next < hi)) next = 0.5 * (lo + hi);
    if (std::abs(next - k) < 1e-13 * std::max(1.0, std::abs(k))) {
      k = next;
      break;
    }
    k = next;
  }
  return k;
}

double LogDensity(const Eigen::Vector3d& x, const Eigen::Vector3d& mu, double k) {
  const double c = mu.dot(x);
  return k * c * c - std::log(4 * M_PI * Kummer(k));
}

double Density(const Eigen::Vector3d& x, const Eigen::Vector3d& mu, double k) {
  return std::exp(LogDensity(x, mu, k));
}

double ModeLikelihood(const Eigen::Vector3d& x, const Eigen::Vector3d& mu, double k) {
  if (k >= 0) return Density(x, mu, k);
  const double c = mu.dot(x) / std::max(1e-300, mu.norm() * x.norm());
  const double q = 0.5 * k * std::max(0.0, 1 - c * c);  // <= 0
  // 2 int_0^pi exp(2q cos^2) dtheta / (4 pi M) = exp(q) I0(q) / (2 M); I0 is even.
  // e^-x I0(x) from its asymptotic series for large x (relative error < 1e-7 above 30).
  const double xb = -q;
  const double scaled = xb < 30 ? std::exp(q) * std::cyl_bessel_i(0.0, xb)
                                : (1 + (1.0 / 8 + (9.0 / 128 + 225.0 / 3072 / xb) / xb) / xb) /
                                      std::sqrt(2 * M_PI * xb);
  return scaled / (2 * Kummer(k));
}

Fit FitMaximumLikelihood(const std::vector<Eigen::Vector3d>& x, const std::vector<double>* w) {
  Fit f;
  if (x.empty()) return f;
  Eigen::Matrix3d S = Eigen::Matrix3d::Zero();
  double wsum = 0;
  for (size_t i = 0; i < x.size(); ++i) {
    const double wi = w ? (*w)[i] : 1.0;
    const Eigen::Vector3d u = x[i].normalized();
    S += wi * u * u.transpose();
    wsum += wi;
  }
  if (!(wsum > 0)) return f;
  S /= wsum;
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(S);
  f.eigenvalues = es.eigenvalues();
  // Per-sample log-likelihood at the MLE of each shape: k * lambda - log(4 pi M(k)).
  const double kg = InverseD(std::max(1e-9, f.eigenvalues[0]));
  const double kb = InverseD(std::min(1 - 1e-9, f.eigenvalues[2]));
  const double llg = kg * f.eigenvalues[0] - std::log(4 * M_PI * Kummer(kg));
  const double llb = kb * f.eigenvalues[2] - std::log(4 * M_PI * Kummer(kb));
  if (llg >= llb) {
    f.mode = es.eigenvectors().col(0);
    f.kappa = kg;
    f.log_likelihood = llg;
  } else {
    f.mode = es.eigenvectors().col(2);
    f.kappa = kb;
    f.log_likelihood = llb;
  }
  f.shape = std::abs(f.kappa) < 1 ? Shape::kUniform
            : f.kappa < 0         ? Shape::kGirdle
                                  : Shape::kBipolar;
  return f;
}

std::vector<Eigen::Vector3d> Icosphere(int level) {
  const double t = (1 + std::sqrt(5.0)) / 2;
  std::vector<Eigen::Vector3d> v = {{-1, t, 0}, {1, t, 0}, {-1, -t, 0}, {1, -t, 0},
                                    {0, -1, t}, {0, 1, t}, {0, -1, -t}, {0, 1, -t},
                                    {t, 0, -1}, {t, 0, 1}, {-t, 0, -1}, {-t, 0, 1}};
  for (auto& p : v) p.normalize();
  std::vector<Eigen::Vector3i> f = {{0, 11, 5}, {0, 5, 1},  {0, 1, 7},   {0, 7, 10}, {0, 10, 11},
                                    {1, 5, 9},  {5, 11, 4}, {11, 10, 2}, {10, 7, 6}, {7, 1, 8},
                                    {3, 9, 4},  {3, 4, 2},  {3, 2, 6},   {3, 6, 8},  {3, 8, 9},
                                    {4, 9, 5},  {2, 4, 11}, {6, 2, 10},  {8, 6, 7},  {9, 8, 1}};
  for (int l = 0; l < level; ++l) {
    std::map<std::pair<int, int>, int> mid;
    auto midpoint = [&](int a, int b) {
      const auto key = std::minmax(a, b);
      const auto it = mid.find(key);
      if (it != mid.end()) return it->second;
      v.push_back((v[a] + v[b]).normalized());
      return mid[key] = static_cast<int>(v.size()) - 1;
    };
    std::vector<Eigen::Vector3i> nf;
    for (const auto& tr : f) {
      const int a = midpoint(tr[0], tr[1]), b = midpoint(tr[1], tr[2]), c = midpoint(tr[2], tr[0]);
      nf.push_back({tr[0], a, c});
      nf.push_back({tr[1], b, a});
      nf.push_back({tr[2], c, b});
      nf.push_back({a, b, c});
    }
    f = std::move(nf);
  }
  return v;
}

ModeSearch SearchGirdleMode(const std::vector<Eigen::Vector3d>& n, const std::vector<double>& curv,
                            const std::vector<Prior>& priors,
                            const std::vector<Eigen::Vector3d>& hyp) {
  ModeSearch out;
  if (n.empty() || hyp.empty()) return out;
  double curv2 = 0;
  for (double k : curv) curv2 += k * k;
  // sum_i (h.n_i)^2 = h^T S h: one scatter matrix makes every hypothesis O(1).
  Eigen::Matrix3d S = Eigen::Matrix3d::Zero();
  for (const Eigen::Vector3d& x : n) S += x * x.transpose();
  double best = -1e300;
  for (const Eigen::Vector3d& h : hyp) {
    double score = -(curv2 + h.dot(S * h));
    for (const Prior& p : priors) {
      score += p.gamma * std::log(std::max(1e-300, ModeLikelihood(h, p.fit.mode, p.fit.kappa)));
    }
    if (score > best) {
      best = score;
      out.mode = h;
    }
  }
  out.score = best;
  double wsum = 0, d = 0, lmax = -1e300;
  out.weights.resize(n.size());
  for (size_t i = 0; i < n.size(); ++i) {
    const double c = n[i].dot(out.mode);
    double lw = -(i < curv.size() ? curv[i] * curv[i] : 0.0) - c * c;
    for (const Prior& p : priors) lw += p.gamma * LogDensity(n[i], p.fit.mode, p.fit.kappa);
    out.weights[i] = lw;
    lmax = std::max(lmax, lw);
  }
  for (size_t i = 0; i < n.size(); ++i) {
    const double c = n[i].dot(out.mode);
    out.weights[i] = std::exp(out.weights[i] - lmax);  // scaled: only ratios matter
    wsum += out.weights[i];
    d += out.weights[i] * c * c;
  }
  out.kappa = wsum > 0 ? InverseD(std::clamp(d / wsum, 1e-9, 1 - 1e-9)) : 0;
  return out;
}

}  // namespace tunnelsam::watson
