#include <ceres/ceres.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>

#include "core/camera/camera_model.h"
#include "core/geometry/manifolds.h"
#include "tests/test_util.h"

namespace tunnelsam {
namespace {

CameraModel Fisheye() {
  CameraModel c;
  // test_14's penstock camera (TagSLAM cameras.yaml, cam0).
  EXPECT_TRUE(CameraModel::Create(DistortionModel::kEquidistant,
                                  Eigen::Vector4d(470.338, 470.521, 639.698, 524.42),
                                  {-0.013211, -0.00988947, 0.0121051, -0.00452971}, 1280, 1024, &c)
                  .ok());
  return c;
}
CameraModel Radtan() {
  CameraModel c;
  // The thesis robot's Chameleon3 (penstock_robot_calib inspot_top_left_cam.yaml, plumb_bob).
  EXPECT_TRUE(CameraModel::Create(DistortionModel::kRadtan,
                                  Eigen::Vector4d(470.823, 472.182, 633.153, 504.877),
                                  {-0.256027775694515, 0.056957312569129, 0.000528877547869,
                                   0.000327399954241, -0.005107629045846},
                                  1280, 1024, &c)
                  .ok());
  return c;
}

void ExpectRoundTripOverImage(const CameraModel& c, double max_pixel_err, double max_ray_err,
                              int* valid) {
  *valid = 0;
  double worst_px = 0, worst_ray = 0;
  for (int y = 0; y < c.height(); y += 8) {
    for (int x = 0; x < c.width(); x += 8) {
      const Eigen::Vector2d uv(x, y);
      Eigen::Vector3d ray;
      if (!c.Unproject(uv, &ray)) continue;
      ++*valid;
      EXPECT_NEAR(ray.norm(), 1, 1e-14);
      Eigen::Vector2d back;
      ASSERT_TRUE(c.Project(ray, &back)) << uv.transpose();
      worst_px = std::max(worst_px, (back - uv).norm());
      // Unproject(Project(ray)) == ray, as an angle.
      Eigen::Vector3d ray2;
      ASSERT_TRUE(c.Unproject(back, &ray2));
      worst_ray = std::max(worst_ray, std::atan2(ray.cross(ray2).norm(), ray.dot(ray2)));
      // and starting from a 3D point at some depth
      Eigen::Vector2d uv3;
      ASSERT_TRUE(c.Project(3.7 * ray, &uv3));
      EXPECT_LT((uv3 - uv).norm(), max_pixel_err);
    }
  }
  EXPECT_LT(worst_px, max_pixel_err);
  EXPECT_LT(worst_ray, max_ray_err);
}

TEST(CameraModel, EquidistantRoundTripWholeImage) {
  int valid;
  ExpectRoundTripOverImage(Fisheye(), 1e-9, 1e-9, &valid);
  // theta_d(theta) of this lens folds at 94.5°: the far image corners lie beyond it.
  EXPECT_GT(valid, 0.9 * 160 * 128);
  Eigen::Vector3d ray;
  EXPECT_FALSE(Fisheye().Unproject(Eigen::Vector2d(0, 0), &ray));
}

TEST(CameraModel, RadtanRoundTripValidRegion) {
  const CameraModel c = Radtan();
  int valid;
  ExpectRoundTripOverImage(c, 1e-9, 1e-9, &valid);
  EXPECT_GT(valid, 1000);
  // This strongly barrel-distorted lens folds back at large radii: those pixels are invalid.
  EXPECT_LT(c.max_angle(), M_PI / 2);
}

TEST(CameraModel, ProjectJacobiansAgainstCentralDifferences) {
  for (const CameraModel& c : {Fisheye(), Radtan()}) {
    std::mt19937_64 rng(13);
    std::uniform_real_distribution<double> u(-1, 1);
    for (int i = 0; i < 30; ++i) {
      Eigen::Vector3d p(u(rng), u(rng), 1.0 + 0.5 * u(rng));
      if (c.model() == DistortionModel::kRadtan) p.head<2>() *= 0.4;
      Eigen::Vector2d uv;
      Eigen::Matrix<double, 2, 3> J;
      CameraModel::ParamJacobian Jp;
      ASSERT_TRUE(c.Project(p, &uv, &J, &Jp));
      auto f = [&](const Eigen::VectorXd& x) -> Eigen::VectorXd {
        Eigen::Vector2d o;
        c.Project(Eigen::Vector3d(x), &o);
        return o;
      };
      EXPECT_LT((test::NumericJacobian(f, p, 1e-6) - J).norm(), 1e-5 * J.norm());
      // Parameter Jacobian: perturb the parameters through a fresh model.
      auto fp = [&](const Eigen::VectorXd& k) -> Eigen::VectorXd {
        CameraModel m;
        std::vector<double> d(k.data() + 4, k.data() + 4 + c.DistortionCoefficients().size());
        EXPECT_TRUE(CameraModel::Create(c.model(), k.head<4>(), d, c.width(), c.height(), &m).ok());
        Eigen::Vector2d o;
        ProjectPoint(m.model(), m.intrinsics(), m.distortion(), p.data(), o.data());
        return o;
      };
      Eigen::VectorXd k(4 + c.DistortionCoefficients().size());
      for (int j = 0; j < 4; ++j) k[j] = c.intrinsics()[j];
      for (size_t j = 0; j < c.DistortionCoefficients().size(); ++j) k[4 + j] = c.distortion()[j];
      const Eigen::MatrixXd Jn = test::NumericJacobian(fp, k, 1e-7);
      EXPECT_LT((Jn - Jp.leftCols(k.size())).norm(), 1e-5 * Jp.norm());
    }
  }
}

TEST(CameraModel, AnalyticPointJacobianMatchesTheJets) {
  // Project with only d uv / d p takes the hand-written chain rule; with the parameter
  // Jacobian too, the 12-wide Jet. Same pixels (bit for bit: the residuals must not move),
  // the same Jacobian to rounding, for every model, also far off-axis and near the axis.
  CameraModel pinhole;
  ASSERT_TRUE(CameraModel::Create(DistortionModel::kNone, Eigen::Vector4d(400, 410, 320, 240), {},
                                  640, 480, &pinhole)
                  .ok());
  for (const CameraModel& c : {Fisheye(), Radtan(), pinhole}) {
    std::mt19937_64 rng(5);
    std::uniform_real_distribution<double> u(-1, 1);
    int checked = 0;
    for (int i = 0; i < 200; ++i) {
      Eigen::Vector3d p(u(rng), u(rng), 1.0 + 0.5 * u(rng));
      if (i % 4 == 0) p.head<2>() *= 1e-6;
      if (c.model() == DistortionModel::kEquidistant && i % 4 == 1) p.z() = -0.2;  // > 90°
      Eigen::Vector2d uv, uv_jet, uv_plain;
      Eigen::Matrix<double, 2, 3> J, J_jet;
      CameraModel::ParamJacobian Jp;
      const bool ok = c.Project(p, &uv, &J);
      ASSERT_EQ(ok, c.Project(p, &uv_jet, &J_jet, &Jp)) << p.transpose();
      ASSERT_EQ(ok, c.Project(p, &uv_plain)) << p.transpose();
      if (!ok) continue;
      ++checked;
      EXPECT_EQ(uv.x(), uv_plain.x());
      EXPECT_EQ(uv.y(), uv_plain.y());
      EXPECT_LT((J - J_jet).norm(), 1e-12 * J_jet.norm())
          << DistortionModelName(c.model()) << " " << p.transpose();
    }
    EXPECT_GT(checked, 100) << DistortionModelName(c.model());
  }
}

TEST(CameraModel, UnprojectJacobian) {
  for (const CameraModel& c : {Fisheye(), Radtan()}) {
    for (const Eigen::Vector2d& uv :
         {Eigen::Vector2d(640, 512), Eigen::Vector2d(300, 200), Eigen::Vector2d(900, 700)}) {
      Eigen::Vector3d ray;
      Eigen::Matrix<double, 3, 2> J;
      ASSERT_TRUE(c.Unproject(uv, &ray, &J));
      auto f = [&](const Eigen::VectorXd& x) -> Eigen::VectorXd {
        Eigen::Vector3d r;
        c.Unproject(Eigen::Vector2d(x), &r);
        return r;
      };
      EXPECT_LT((test::NumericJacobian(f, uv, 1e-4) - J).norm(), 1e-6 * (1 + J.norm()));
    }
  }
}

TEST(CameraModel, ValidityAndMask) {
  CameraModel c = Fisheye();
  Eigen::Vector2d uv;
  EXPECT_FALSE(c.Project(Eigen::Vector3d(0, 0, -1), &uv));   // behind, beyond max angle
  EXPECT_TRUE(c.Project(Eigen::Vector3d(1, 0, 0.05), &uv));  // 87° off axis: fisheye sees it
  EXPECT_FALSE(c.Project(Eigen::Vector3d(std::nan(""), 0, 1), &uv));
  EXPECT_TRUE(c.IsUsable(Eigen::Vector2d(640, 512)));
  EXPECT_FALSE(c.IsUsable(Eigen::Vector2d(-3, 512)));
  std::vector<uint8_t> mask(1280 * 1024, 255);
  mask[512 * 1280 + 640] = 0;
  EXPECT_FALSE(c.SetMask(640, 512, mask).ok());  // wrong size
  ASSERT_TRUE(c.SetMask(1280, 1024, mask).ok());
  EXPECT_FALSE(c.IsUsable(Eigen::Vector2d(640.2, 511.8)));
  EXPECT_TRUE(c.IsUsable(Eigen::Vector2d(642, 512)));
  CameraModel radtan;
  EXPECT_FALSE(c.Project(Eigen::Vector3d(0, 0, 0), &uv));
  EXPECT_FALSE(Radtan().Project(Eigen::Vector3d(1, 0, -0.1), &uv));
  // Bad parameters.
  EXPECT_FALSE(CameraModel::Create(DistortionModel::kEquidistant, Eigen::Vector4d(-1, 1, 0, 0),
                                   {0, 0, 0, 0}, 10, 10, &radtan)
                   .ok());
  EXPECT_FALSE(CameraModel::Create(DistortionModel::kEquidistant, Eigen::Vector4d(1, 1, 0, 0),
                                   {0, 0, 0}, 10, 10, &radtan)
                   .ok());
  EXPECT_FALSE(CameraModel::Create(DistortionModel::kRadtan, Eigen::Vector4d(1, 1, 0, 0),
                                   {0, 0, std::nan(""), 0}, 10, 10, &radtan)
                   .ok());
  DistortionModel m;
  EXPECT_FALSE(ParseDistortionModel("omni", &m).ok());
  EXPECT_TRUE(ParseDistortionModel("fisheye", &m).ok());
  EXPECT_EQ(m, DistortionModel::kEquidistant);
}

// ---- Golden test: OpenCV's fisheye calibration data, calibrated with Ceres and our model.

struct CornerResidual {
  CornerResidual(const Eigen::Vector3d& X, const Eigen::Vector2d& uv) : X_(X), uv_(uv) {}
  template <typename T>
  bool operator()(const T* intr, const T* dist, const T* q, const T* t, T* r) const {
    Eigen::Map<const Eigen::Quaternion<T>> R(q);
    Eigen::Map<const Eigen::Matrix<T, 3, 1>> tr(t);
    const Eigen::Matrix<T, 3, 1> p = R * X_.cast<T>() + tr;
    const T d5[5] = {dist[0], dist[1], dist[2], dist[3], T(0)};
    T uv[2];
    if (!ProjectPoint(DistortionModel::kEquidistant, intr, d5, p.data(), uv)) return false;
    r[0] = uv[0] - uv_.x();
    r[1] = uv[1] - uv_.y();
    return true;
  }
  Eigen::Vector3d X_;
  Eigen::Vector2d uv_;
};

TEST(CameraCalibration, OpenCvFisheyeGolden) {
  const std::string dir = test::SharedDataDir();
  if (dir.empty() || !std::filesystem::exists(dir + "/opencv_fisheye_calib/left.xml")) {
    GTEST_SKIP() << "../shared/data/opencv_fisheye_calib not found";
  }
  cv::FileStorage fl(dir + "/opencv_fisheye_calib/left.xml", cv::FileStorage::READ);
  cv::FileStorage fo(dir + "/opencv_fisheye_calib/object.xml", cv::FileStorage::READ);
  ASSERT_TRUE(fl.isOpened() && fo.isOpened());
  constexpr int kViews = 34;
  std::vector<std::vector<cv::Point2d>> image(kViews);
  std::vector<std::vector<cv::Point3d>> object(kViews);
  for (int i = 0; i < kViews; ++i) {
    fl[cv::format("image_%d", i)] >> image[i];
    fo[cv::format("image_%d", i)] >> object[i];
    ASSERT_EQ(image[i].size(), 48u);
    ASSERT_EQ(object[i].size(), 48u);
  }
  // Initialisation: centre of the image, f from an equidistant guess, board poses by PnP on
  // rays unprojected with that guess (OpenCV is used only here, not for the answer).
  double intr[4] = {500, 500, 640, 400};
  double dist[4] = {0, 0, 0, 0};
  std::vector<std::array<double, 4>> q(kViews);
  std::vector<std::array<double, 3>> t(kViews);
  CameraModel guess;
  ASSERT_TRUE(CameraModel::Create(DistortionModel::kEquidistant, Eigen::Vector4d(intr),
                                  {0, 0, 0, 0}, 1280, 800, &guess)
                  .ok());
  for (int i = 0; i < kViews; ++i) {
    std::vector<cv::Point2d> norm;
    for (const auto& p : image[i]) {
      Eigen::Vector3d ray;
      ASSERT_TRUE(guess.Unproject(Eigen::Vector2d(p.x, p.y), &ray));
      norm.emplace_back(ray.x() / ray.z(), ray.y() / ray.z());
    }
    cv::Mat rvec, tvec;
    ASSERT_TRUE(cv::solvePnP(object[i], norm, cv::Mat::eye(3, 3, CV_64F), cv::Mat(), rvec, tvec));
    const Eigen::Vector3d rv(rvec.at<double>(0), rvec.at<double>(1), rvec.at<double>(2));
    const Eigen::Quaterniond qq(Eigen::AngleAxisd(rv.norm(), rv.normalized()));
    q[i] = {qq.x(), qq.y(), qq.z(), qq.w()};
    t[i] = {tvec.at<double>(0), tvec.at<double>(1), tvec.at<double>(2)};
  }
  ceres::Problem problem;
  size_t n_points = 0;
  for (int i = 0; i < kViews; ++i) {
    for (size_t j = 0; j < 48; ++j) {
      const auto& X = object[i][j];
      const auto& u = image[i][j];
      problem.AddResidualBlock(
          new ceres::AutoDiffCostFunction<CornerResidual, 2, 4, 4, 4, 3>(
              new CornerResidual(Eigen::Vector3d(X.x, X.y, X.z), Eigen::Vector2d(u.x, u.y))),
          nullptr, intr, dist, q[i].data(), t[i].data());
      ++n_points;
    }
    problem.SetManifold(q[i].data(), new RotationManifold);
  }
  ceres::Solver::Options opt;
  opt.linear_solver_type = ceres::SPARSE_SCHUR;
  opt.max_num_iterations = 200;
  opt.function_tolerance = 1e-16;
  opt.gradient_tolerance = 1e-16;
  opt.parameter_tolerance = 1e-16;
  ceres::Solver::Summary summary;
  ceres::Solve(opt, &problem, &summary);
  ASSERT_TRUE(summary.IsSolutionUsable()) << summary.FullReport();
  const double rms = std::sqrt(2 * summary.final_cost / n_points);  // per corner, as OpenCV
  // OpenCV's published results (EXPECTED.md, test_fisheye.cpp).
  const double K_cv[4] = {558.478087865323, 560.506767351568, 620.458515360843, 381.939424848348};
  const double D_cv[4] = {-0.0014613319981768, -0.00329861110580401, 0.00605760088590183,
                          -0.00374209380722371};
  std::printf("tunnelsam: rms %.12f px (OpenCV 0.263782587134) after %d iterations\n", rms,
              static_cast<int>(summary.iterations.size()));
  for (int i = 0; i < 4; ++i) {
    std::printf("  K[%d] %.9f vs %.9f  rel %.2e\n", i, intr[i], K_cv[i],
                std::abs(intr[i] / K_cv[i] - 1));
  }
  for (int i = 0; i < 4; ++i) {
    std::printf("  D[%d] %.12f vs %.12f  rel %.2e\n", i, dist[i], D_cv[i],
                std::abs(dist[i] / D_cv[i] - 1));
  }
  EXPECT_LE(rms, 0.263782587133546 + 1e-9);
  for (int i = 0; i < 4; ++i) EXPECT_LT(std::abs(intr[i] / K_cv[i] - 1), 1e-3) << "K " << i;
  for (int i = 0; i < 4; ++i) EXPECT_LT(std::abs(dist[i] / D_cv[i] - 1), 1e-3) << "D " << i;
}

}  // namespace
}  // namespace tunnelsam
