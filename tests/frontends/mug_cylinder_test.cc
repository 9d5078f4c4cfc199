// Real-data smoke test of the knot fitter on PCL's stereo cloud of a table with a mug
// (../shared/data/pcl_mug_cylinder, EXPECTED.md: radius ~0.0396 m, axis ~ table normal).
// A generic scene, not a tunnel: the table plane is removed with PCL's RANSAC and the rest
// split into Euclidean clusters (both as in PCL's cylinder tutorial); every cluster is
// fitted with the root knot at its centroid and the best-fitting cluster is the mug.
#include <gtest/gtest.h>
#include <pcl/ModelCoefficients.h>
#include <pcl/point_types.h>
#include <pcl/search/kdtree.h>
#include <pcl/segmentation/extract_clusters.h>
#include <pcl/segmentation/sac_segmentation.h>

#include <cmath>

#include "core/io/point_cloud.h"
#include "frontends/lidar/knot_fitter.h"
#include "tests/test_util.h"

namespace tunnelsam {
namespace {

TEST(MugCylinder, RadiusNearFourCentimetres) {
  const std::string path =
      test::SharedDataDir() + "/pcl_mug_cylinder/table_scene_mug_stereo_textured.pcd";
  LidarScan scan;
  PcdReadReport rep;
  ASSERT_TRUE(ReadLidarPcd(path, &scan, &rep).ok());  // binary_compressed, organised, NaNs
  EXPECT_EQ(rep.total, 307200u);
  LidarCalibration stereo;  // a rough stereo noise model: 3 mm along the ray at ~1 m
  stereo.range_noise_sigma = 0.003;
  stereo.angular_noise_sigmas = Eigen::Vector2d(0.001, 0.001);
  LidarPreprocessConfig pc;
  pc.max_range = 1.5;  // the tutorial's pass-through z <= 1.5 m
  pc.voxel = 0.004;
  pc.feature_voxel = 0.008;
  pc.normal_k = 50;  // the tutorial's k
  ProcessedScan p;
  ASSERT_TRUE(PreprocessScan(scan, stereo, pc, nullptr, &p).ok());
  ASSERT_GT(p.points.size(), 1000u);

  pcl::PointCloud<pcl::PointXYZ>::Ptr cloud(new pcl::PointCloud<pcl::PointXYZ>);
  for (const ProcessedPoint& q : p.points) cloud->push_back({q.p.x(), q.p.y(), q.p.z()});
  pcl::SACSegmentation<pcl::PointXYZ> sac;
  sac.setModelType(pcl::SACMODEL_PLANE);
  sac.setMethodType(pcl::SAC_RANSAC);
  sac.setDistanceThreshold(0.015);
  sac.setMaxIterations(200);
  sac.setInputCloud(cloud);
  pcl::PointIndices plane;
  pcl::ModelCoefficients coef;
  sac.segment(plane, coef);
  ASSERT_GT(plane.indices.size(), p.points.size() / 3);  // the table dominates
  const Eigen::Vector3d table_normal =
      Eigen::Vector3d(coef.values[0], coef.values[1], coef.values[2]).normalized();
  std::vector<bool> on_plane(p.points.size(), false);
  for (int i : plane.indices) on_plane[i] = true;
  pcl::PointCloud<pcl::PointXYZ>::Ptr rest(new pcl::PointCloud<pcl::PointXYZ>);
  std::vector<int> rest_index;
  for (size_t i = 0; i < p.points.size(); ++i) {
    if (!on_plane[i]) {
      rest->push_back(cloud->points[i]);
      rest_index.push_back(static_cast<int>(i));
    }
  }
  pcl::search::KdTree<pcl::PointXYZ>::Ptr tree(new pcl::search::KdTree<pcl::PointXYZ>);
  pcl::EuclideanClusterExtraction<pcl::PointXYZ> ec;
  ec.setClusterTolerance(0.02);
  ec.setMinClusterSize(100);
  ec.setSearchMethod(tree);
  ec.setInputCloud(rest);
  std::vector<pcl::PointIndices> clusters;
  ec.extract(clusters);
  ASSERT_FALSE(clusters.empty());

  KnotFitConfig kc;
  kc.chord = 0.03;
  kc.root_at_sensor = false;
  kc.max_knots_per_side = 3;
  kc.outlier_distance = 0.01;
  double best_rms = 1e9;
  FittedKnot best;
  for (const pcl::PointIndices& cl : clusters) {
    ProcessedScan part;
    for (int i : cl.indices) part.points.push_back(p.points[rest_index[i]]);
    KnotFitResult r;
    ASSERT_TRUE(FitTunnelKnots(part, kc, nullptr, &r).ok());
    if (r.root() < 0) continue;
    const FittedKnot& k = r.knots[r.root()];
    std::printf("cluster of %zu points: radius %.4f m, rms %.4f m, inliers %.2f\n",
                cl.indices.size(), k.knot.rho, k.rms, k.inlier_fraction);
    // the tutorial's radius limits [0, 0.1] m; the best cylinder is the lowest rms
    if (k.knot.rho < 0.1 && k.inlier_fraction > 0.7 && k.rms < best_rms) {
      best_rms = k.rms;
      best = k;
    }
  }
  ASSERT_LT(best_rms, 1e9) << "no cylinder found";
  const double dot = std::abs(best.knot.t.normalized().dot(table_normal));
  std::printf("mug: radius %.4f m (PCL tutorial 0.0396), axis . table normal %.3f (0.97)\n",
              best.knot.rho, dot);
  EXPECT_NEAR(best.knot.rho, 0.040, 0.004);
  EXPECT_GT(dot, 0.9);
}

}  // namespace
}  // namespace tunnelsam
