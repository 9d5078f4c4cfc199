#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "core/io/calibration.h"
#include "core/io/csv.h"
#include "core/io/dataset.h"
#include "core/io/image.h"
#include "core/io/map_io.h"
#include "core/io/point_cloud.h"
#include "tests/test_util.h"

namespace tunnelsam {
namespace {
namespace fs = std::filesystem;

class IoTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = test::TempDir(::testing::UnitTest::GetInstance()->current_test_info()->name());
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::string Write(const std::string& name, const std::string& content) {
    const std::string p = dir_ + "/" + name;
    fs::create_directories(fs::path(p).parent_path());
    std::ofstream(p) << content;
    return p;
  }
  std::string dir_;
};

// The message names the file and the line, and says what is wrong.
void ExpectError(const Status& st, const std::string& where, const std::string& what) {
  ASSERT_FALSE(st.ok());
  EXPECT_NE(st.message().find(where), std::string::npos) << st.message();
  EXPECT_NE(st.message().find(what), std::string::npos) << st.message();
}

const char* kImuHeader =
    "#timestamp [ns],w_RS_S_x [rad s^-1],w_RS_S_y [rad s^-1],w_RS_S_z [rad s^-1],"
    "a_RS_S_x [m s^-2],a_RS_S_y [m s^-2],a_RS_S_z [m s^-2]\n";

TEST_F(IoTest, ImuCsvRoundTrip) {
  std::vector<ImuSample> s(3);
  for (int i = 0; i < 3; ++i) {
    s[i].t_ns = 1000000000LL + i * 5000000LL;
    s[i].gyro = Eigen::Vector3d(0.1 * i, -0.2, 1e-9);
    s[i].acc = Eigen::Vector3d(0.0, 0.3, 9.80665 + i);
  }
  ASSERT_TRUE(WriteImuCsv(dir_ + "/imu.csv", s).ok());
  std::vector<ImuSample> r;
  ASSERT_TRUE(ReadImuCsv(dir_ + "/imu.csv", &r).ok());
  ASSERT_EQ(r.size(), 3u);
  for (int i = 0; i < 3; ++i) {
    EXPECT_EQ(r[i].t_ns, s[i].t_ns);
    EXPECT_EQ(r[i].gyro, s[i].gyro);
    EXPECT_EQ(r[i].acc, s[i].acc);
  }
}

TEST_F(IoTest, ImuCsvBadInput) {
  std::vector<ImuSample> r;
  ExpectError(ReadImuCsv(dir_ + "/nope.csv", &r), "nope.csv", "cannot open");
  const std::string ok = "1000,0,0,0,0,0,9.81\n";
  ExpectError(ReadImuCsv(Write("trunc.csv", std::string(kImuHeader) + ok + "2000,0,0,0,0"), &r),
              "trunc.csv:3", "truncated");
  ExpectError(
      ReadImuCsv(Write("order.csv", std::string(kImuHeader) + ok + "900,0,0,0,0,0,9.81\n"), &r),
      "order.csv:3", "earlier than the previous");
  ExpectError(ReadImuCsv(Write("dup.csv", std::string(kImuHeader) + ok + ok), &r), "dup.csv:3",
              "duplicate timestamp");
  ExpectError(ReadImuCsv(Write("nan.csv", std::string(kImuHeader) + "1000,0,nan,0,0,0,9.81\n"), &r),
              "nan.csv:2", "NaN");
  ExpectError(ReadImuCsv(Write("text.csv", std::string(kImuHeader) + "1000,0,x,0,0,0,9.81\n"), &r),
              "text.csv:2", "expected a number");
  ExpectError(ReadImuCsv(Write("ts.csv", std::string(kImuHeader) + "1e3,0,0,0,0,0,9.81\n"), &r),
              "ts.csv:2", "expected an integer");
  // CRLF line endings and blank lines are fine.
  ASSERT_TRUE(
      ReadImuCsv(Write("crlf.csv", "#h\r\n1000,0,0,0,0,0,9.81\r\n\r\n2000,0,0,0,0,0,9.81\r\n"), &r)
          .ok());
  EXPECT_EQ(r.size(), 2u);
}

TEST_F(IoTest, StampedFilesChecksListedFiles) {
  fs::create_directories(dir_ + "/data");
  std::ofstream(dir_ + "/data/1.png") << "x";
  std::vector<StampedFile> f;
  ASSERT_TRUE(ReadStampedFilesCsv(Write("a.csv", "#t,f\n1,1.png\n"), dir_ + "/data", &f).ok());
  ExpectError(ReadStampedFilesCsv(Write("b.csv", "#t,f\n1,1.png\n2,2.png\n"), dir_ + "/data", &f),
              "b.csv:3", "does not exist");
  ExpectError(ReadStampedFilesCsv(Write("c.csv", "1,1.png,extra\n"), "", &f), "c.csv:1",
              "expected 2 comma-separated fields");
}

TEST_F(IoTest, GroundTruthAndTumRoundTrip) {
  std::vector<GroundTruthState> g(2);
  g[0].t_ns = 5;
  g[0].T_W_B =
      Pose(Eigen::Quaterniond(Eigen::AngleAxisd(0.3, Eigen::Vector3d(1, 2, 3).normalized())),
           Eigen::Vector3d(1, 2, 3));
  g[0].v_W = Eigen::Vector3d(0.1, 0.2, 0.3);
  g[1] = g[0];
  g[1].t_ns = 10;
  ASSERT_TRUE(WriteGroundTruthCsv(dir_ + "/gt.csv", g).ok());
  std::vector<GroundTruthState> r;
  ASSERT_TRUE(ReadGroundTruthCsv(dir_ + "/gt.csv", &r).ok());
  ASSERT_EQ(r.size(), 2u);
  EXPECT_LT(r[1].T_W_B.q.angularDistance(g[1].T_W_B.q), 1e-15);
  EXPECT_EQ(r[1].v_W, g[1].v_W);
  std::vector<StampedPose> tum = {{1.5, g[0].T_W_B}, {2.25, g[1].T_W_B}};
  ASSERT_TRUE(WriteTum(dir_ + "/t.tum", tum).ok());
  std::vector<StampedPose> tr;
  ASSERT_TRUE(ReadTum(dir_ + "/t.tum", &tr).ok());
  ASSERT_EQ(tr.size(), 2u);
  EXPECT_DOUBLE_EQ(tr[1].t, 2.25);
  EXPECT_LT((tr[0].T_W_B.p - g[0].T_W_B.p).norm(), 1e-12);
  EXPECT_LT(tr[0].T_W_B.q.angularDistance(g[0].T_W_B.q), 1e-12);
  ExpectError(ReadTum(Write("bad.tum", "1 0 0 0 0 0 0 1\n2 0 0 0 0 0 2 1\n"), &tr), "bad.tum:2",
              "quaternion is not unit");
  ExpectError(ReadTum(Write("short.tum", "1 0 0 0 0 0 0\n"), &tr), "short.tum:1", "expected 8");
  ExpectError(ReadTum(Write("order.tum", "2 0 0 0 0 0 0 1\n1 0 0 0 0 0 0 1\n"), &tr), "order.tum:2",
              "increase");
  ExpectError(ReadGroundTruthCsv(Write("gq.csv", "1,0,0,0,2,0,0,0,0,0,0,0,0,0,0,0,0\n"), &r),
              "gq.csv:1", "quaternion norm");
}

TEST_F(IoTest, CameraChainRoundTripAndErrors) {
  std::vector<CameraCalibration> cams(2);
  ASSERT_TRUE(CameraModel::Create(DistortionModel::kEquidistant,
                                  Eigen::Vector4d(470, 471, 640, 512),
                                  {-0.01, -0.009, 0.012, -0.004}, 1280, 1024, &cams[0].model)
                  .ok());
  ASSERT_TRUE(CameraModel::Create(DistortionModel::kRadtan, Eigen::Vector4d(400, 401, 320, 240),
                                  {-0.2, 0.05, 0.001, -0.001}, 640, 480, &cams[1].model)
                  .ok());
  cams[0].name = "cam0";
  cams[1].name = "cam1";
  cams[0].T_cam_imu = Pose(Eigen::Quaterniond(Eigen::AngleAxisd(1.0, Eigen::Vector3d::UnitY())),
                           Eigen::Vector3d(0.1, 0.0, -0.05));
  const std::string path = dir_ + "/camchain.yaml";
  ASSERT_TRUE(WriteCameraChain(path, cams).ok());
  std::vector<CameraCalibration> r;
  std::vector<std::string> warn;
  ASSERT_TRUE(ReadCameraChain(path, &r, &warn).ok());
  ASSERT_EQ(r.size(), 2u);
  EXPECT_TRUE(warn.empty());
  EXPECT_EQ(r[1].model.model(), DistortionModel::kRadtan);
  EXPECT_EQ(r[0].model.DistortionCoefficients(), cams[0].model.DistortionCoefficients());
  ASSERT_TRUE(r[0].T_cam_imu.has_value());
  EXPECT_LT((r[0].T_cam_imu->Matrix() - cams[0].T_cam_imu->Matrix()).norm(), 1e-10);
  EXPECT_FALSE(r[1].T_cam_imu.has_value());

  const std::string base =
      "cam0:\n  camera_model: pinhole\n  intrinsics: [470, 471, 640, 512]\n"
      "  distortion_model: equidistant\n  distortion_coeffs: [0, 0, 0, 0]\n"
      "  resolution: [1280, 1024]\n";
  warn.clear();
  ASSERT_TRUE(ReadCameraChain(Write("unk.yaml", base + "  color: blue\n"), &r, &warn).ok());
  ASSERT_EQ(warn.size(), 1u);
  EXPECT_NE(warn[0].find("unk.yaml:7"), std::string::npos) << warn[0];
  EXPECT_NE(warn[0].find("color"), std::string::npos);
  std::string bad = base;
  bad.replace(bad.find("equidistant"), 11, "omni");
  ExpectError(ReadCameraChain(Write("model.yaml", bad), &r), "model.yaml:4",
              "unknown distortion_model");
  ExpectError(
      ReadCameraChain(Write("T.yaml", base + "  T_cam_imu:\n  - [1, 0, 0, 0]\n  - [0, 2, 0, 0]\n"
                                             "  - [0, 0, 1, 0]\n  - [0, 0, 0, 1]\n"),
                      &r),
      "T.yaml:8", "not orthonormal");
  ExpectError(ReadCameraChain(Write("parse.yaml", "cam0: [1, 2\n"), &r),
              "parse.yaml:", "YAML parse error");
  std::string missing = base;
  missing.erase(missing.find("  resolution"));
  ExpectError(ReadCameraChain(Write("miss.yaml", missing), &r), "miss.yaml:", "resolution");
  ExpectError(ReadCameraChain(Write("mask.yaml", base + "  mask: nomask.png\n"), &r), "mask.yaml:7",
              "does not exist");
  std::string coef = base;
  coef.replace(coef.find("[0, 0, 0, 0]"), 12, "[0, 0, 0]");
  ExpectError(ReadCameraChain(Write("coef.yaml", coef), &r), "coef.yaml:5",
              "takes 4 coefficients, got 3");
}

TEST_F(IoTest, ImuAndLidarCalibration) {
  ImuCalibration c;
  c.accelerometer_noise_density = 2e-3;
  c.accelerometer_random_walk = 3e-3;
  c.gyroscope_noise_density = 1.7e-4;
  c.gyroscope_random_walk = 2e-5;
  c.update_rate = 200;
  ASSERT_TRUE(WriteImuCalibration(dir_ + "/imu.yaml", c).ok());
  ImuCalibration r;
  ASSERT_TRUE(ReadImuCalibration(dir_ + "/imu.yaml", &r).ok());
  EXPECT_DOUBLE_EQ(r.gyroscope_noise_density, 1.7e-4);
  ExpectError(ReadImuCalibration(Write("neg.yaml",
                                       "accelerometer_noise_density: -1\n"
                                       "accelerometer_random_walk: 1\n"
                                       "gyroscope_noise_density: 1\n"
                                       "gyroscope_random_walk: 1\nupdate_rate: 200\n"),
                                 &r),
              "neg.yaml:1", "must be > 0");
  ExpectError(ReadImuCalibration(Write("nan.yaml", "accelerometer_noise_density: .nan\n"), &r),
              "nan.yaml:1", "NaN");
  LidarCalibration l;
  l.T_lidar_imu = Pose(Eigen::Quaterniond(Eigen::AngleAxisd(0.2, Eigen::Vector3d::UnitX())),
                       Eigen::Vector3d(0, 0, 0.1));
  ASSERT_TRUE(WriteLidarCalibration(dir_ + "/lidar.yaml", l).ok());
  LidarCalibration lr;
  ASSERT_TRUE(ReadLidarCalibration(dir_ + "/lidar.yaml", &lr).ok());
  EXPECT_EQ(lr.rings, 16);
  EXPECT_LT((lr.T_lidar_imu.Matrix() - l.T_lidar_imu.Matrix()).norm(), 1e-10);
  ExpectError(ReadLidarCalibration(Write("l.yaml", "lidar0:\n  model: VLP-16\n"), &lr), "l.yaml:2",
              "T_lidar_imu");
}

TEST_F(IoTest, PcdRoundTripAndBadFiles) {
  LidarScan s;
  for (int i = 0; i < 100; ++i) {
    LidarPoint p;
    p.p = Eigen::Vector3f(std::cos(i * 0.1f), std::sin(i * 0.1f), 0.01f * i);
    p.intensity = i;
    p.ring = i % 16;
    p.t = 1e-3f * i;
    s.points.push_back(p);
  }
  s.points[7].p.x() = std::nanf("");
  ASSERT_TRUE(WriteLidarPcd(dir_ + "/s.pcd", s).ok());
  LidarScan r;
  PcdReadReport rep;
  ASSERT_TRUE(ReadLidarPcd(dir_ + "/s.pcd", &r, &rep).ok());
  EXPECT_EQ(rep.total, 100u);
  EXPECT_EQ(rep.non_finite, 1u);
  EXPECT_TRUE(rep.has_ring && rep.has_time && rep.has_intensity);
  ASSERT_EQ(r.points.size(), 99u);
  EXPECT_EQ(r.points[10].ring, s.points[11].ring);
  EXPECT_FLOAT_EQ(r.points[10].t, s.points[11].t);
  EXPECT_EQ(r.points[10].p, s.points[11].p);
  // An ASCII PCD with only x y z (real clouds often lack ring and t).
  ASSERT_TRUE(ReadLidarPcd(Write("xyz.pcd",
                                 "VERSION .7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\n"
                                 "COUNT 1 1 1\nWIDTH 2\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\n"
                                 "POINTS 2\nDATA ascii\n1 2 3\n4 5 6\n"),
                           &r, &rep)
                  .ok());
  EXPECT_EQ(r.points.size(), 2u);
  EXPECT_FALSE(rep.has_ring);
  ExpectError(ReadLidarPcd(dir_ + "/none.pcd", &r), "none.pcd", "does not exist");
  // PCL 1.13 itself segfaults on these; the header check turns them into errors.
  ExpectError(ReadLidarPcd(Write("junk.pcd", "this is not a point cloud\n"), &r), "junk.pcd:1",
              "not a PCD file");
  ExpectError(ReadLidarPcd(Write("empty_file.pcd", ""), &r), "empty_file.pcd", "no DATA line");
  ASSERT_TRUE(WriteLidarPcd(dir_ + "/full.pcd", s).ok());
  {  // cut the binary data in half (PCL pads files to a page, so cut relative to DATA)
    std::ifstream in(dir_ + "/full.pcd", std::ios::binary);
    const std::string all((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    const size_t data = all.find("DATA binary\n") + 12;
    fs::resize_file(dir_ + "/full.pcd", data + 99 * 22 / 2);
  }
  ExpectError(ReadLidarPcd(dir_ + "/full.pcd", &r), "full.pcd", "truncated");
  ExpectError(ReadLidarPcd(Write("pts.pcd",
                                 "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 3\n"
                                 "HEIGHT 1\nPOINTS 2\nDATA ascii\n1 2 3\n"),
                           &r),
              "pts.pcd", "WIDTH x HEIGHT != POINTS");
  ExpectError(ReadLidarPcd(Write("noz.pcd",
                                 "VERSION .7\nFIELDS x y\nSIZE 4 4\nTYPE F F\nCOUNT 1 1\n"
                                 "WIDTH 1\nHEIGHT 1\nPOINTS 1\nDATA ascii\n1 2\n"),
                           &r),
              "noz.pcd", "x y z");
  // Empty scan: reads as empty, not an error.
  ASSERT_TRUE(WriteLidarPcd(dir_ + "/empty.pcd", LidarScan{}).ok());
  const Status est = ReadLidarPcd(dir_ + "/empty.pcd", &r);
  ASSERT_TRUE(est.ok()) << est.message();
  EXPECT_TRUE(r.points.empty());
}

TEST_F(IoTest, PngRoundTripAndBadFiles) {
  GrayImage g;
  g.width = 17;
  g.height = 9;
  for (int i = 0; i < 17 * 9; ++i) g.data.push_back(static_cast<uint8_t>(i * 7));
  ASSERT_TRUE(WriteGrayImage(dir_ + "/a.png", g).ok());
  GrayImage r;
  ASSERT_TRUE(ReadGrayImage(dir_ + "/a.png", &r).ok());
  EXPECT_EQ(r.data, g.data);
  EXPECT_EQ(r.width, 17);
  ExpectError(ReadGrayImage(dir_ + "/missing.png", &r), "missing.png", "does not exist");
  ExpectError(ReadGrayImage(Write("corrupt.png", "\x89PNG\r\n\x1a\ngarbage"), &r), "corrupt.png",
              "cannot decode");
  GrayImage bad;
  bad.width = 3;
  bad.height = 3;
  EXPECT_FALSE(WriteGrayImage(dir_ + "/b.png", bad).ok());
}

TEST_F(IoTest, MapYamlRoundTrip) {
  MapConfig cfg;
  KnotChain c(cfg);
  for (int i = 0; i < 5; ++i) {
    ASSERT_TRUE(c.PushBack({Eigen::Vector3d(0.5 * i, 0, 0.01 * i * i),
                            Eigen::Vector3d(1, 0, 0.02 * i).normalized(), 1.5 + 0.01 * i})
                    .ok());
  }
  MapFile m = MapFromChain(c);
  m.knots[2].covariance = std::vector<double>(49, 0.0);
  ASSERT_TRUE(WriteMapYaml(dir_ + "/map.yaml", m).ok());
  MapFile r;
  ASSERT_TRUE(ReadMapYaml(dir_ + "/map.yaml", &r).ok());
  ASSERT_EQ(r.knots.size(), 5u);
  EXPECT_TRUE(r.knots[2].covariance.has_value());
  KnotChain c2;
  ASSERT_TRUE(ChainFromMap(r, cfg, &c2).ok());
  EXPECT_NEAR(c2.length(), c.length(), 1e-9);
  EXPECT_NE(MapToJson(r).find("\"radius\""), std::string::npos);
  ExpectError(
      ReadMapYaml(Write("m.yaml",
                        "spacing: 0.5\nknots:\n  - position: [0, 0]\n    tangent: [1, 0, 0]\n"
                        "    radius: 1\n"),
                  &r),
      "m.yaml:3", "position and tangent need 3 values");
}

TEST_F(IoTest, DatasetWriteOpenAndMissingParts) {
  const std::string root = dir_ + "/ds";
  std::unique_ptr<DatasetWriter> w;
  ASSERT_TRUE(DatasetWriter::Create(root, "t", "test", {"imu0", "lidar0", "cam0"}, &w).ok());
  ImuCalibration ic{2e-3, 3e-3, 1.7e-4, 2e-5, 200, ""};
  ASSERT_TRUE(w->WriteImuCalibration(ic).ok());
  ASSERT_TRUE(w->WriteLidarCalibration(LidarCalibration{}).ok());
  CameraCalibration cam;
  cam.name = "cam0";
  ASSERT_TRUE(CameraModel::Create(DistortionModel::kNone, Eigen::Vector4d(100, 100, 16, 8), {}, 32,
                                  16, &cam.model)
                  .ok());
  ASSERT_TRUE(w->WriteCameraChain({cam}).ok());
  for (int i = 0; i < 400; ++i) {
    if (i == 200) continue;  // an IMU dropout
    ImuSample s;
    s.t_ns = 1'000'000'000LL + i * 5'000'000LL;
    s.acc = Eigen::Vector3d(0, 0, 9.81);
    ASSERT_TRUE(w->AddImu(s).ok());
  }
  ImuSample late;
  late.t_ns = 0;
  EXPECT_FALSE(w->AddImu(late).ok());  // out of order
  LidarScan scan;
  scan.t_ns = 1'000'000'000LL;
  scan.points.resize(3);
  ASSERT_TRUE(w->AddLidarScan(scan).ok());
  GrayImage img;
  img.width = 32;
  img.height = 16;
  img.data.assign(32 * 16, 100);
  ASSERT_TRUE(w->AddImage(0, 1'000'000'000LL, img).ok());
  ASSERT_TRUE(w->Close().ok());
  Dataset d;
  const Status st = OpenDataset(root, &d);
  ASSERT_TRUE(st.ok()) << st.message();
  EXPECT_EQ(d.imu.size(), 399u);
  EXPECT_EQ(d.lidar_scans.size(), 1u);
  ASSERT_EQ(d.cameras.size(), 1u);
  LidarScan r;
  ASSERT_TRUE(d.LoadLidarScan(0, &r).ok());
  EXPECT_EQ(r.points.size(), 3u);
  GrayImage ri;
  ASSERT_TRUE(d.LoadCameraImage(0, 0, &ri).ok());
  std::vector<int64_t> t;
  for (auto& s : d.imu) t.push_back(s.t_ns);
  const StreamStats ss = ComputeStreamStats("imu0", t);
  EXPECT_NEAR(ss.rate_hz, 200, 1e-9);
  EXPECT_EQ(ss.num_gaps, 0u);  // one missing sample is 2x the median, below the 3x gap factor
  EXPECT_NEAR(ss.max_dt_s, 0.01, 1e-12);
  EXPECT_EQ(ComputeStreamStats("imu0", t, 1.5).num_gaps, 1u);

  // A declared sensor whose data is missing; camera data without calibration; no folder.
  fs::remove_all(root + "/mav0/lidar0");
  ExpectError(OpenDataset(root, &d), "lidar0/data.csv", "declares sensor lidar0");
  fs::remove(root + "/calib/camchain.yaml");
  std::ofstream(root + "/dataset.yaml") << "name: t\nsensors: [imu0]\n";
  ExpectError(OpenDataset(root, &d), "cam0", "camera data without an entry");
  ExpectError(OpenDataset(dir_ + "/nowhere", &d), "nowhere", "does not exist");
  EXPECT_FALSE(DatasetWriter::Create(root, "t", "", {}, &w).ok());  // not empty
}

}  // namespace
}  // namespace tunnelsam
