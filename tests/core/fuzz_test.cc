// Mutation fuzzing of every reader: truncations, byte flips and inserted garbage of valid
// files must give either a result or an error naming the file — never a crash or hang.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "core/io/calibration.h"
#include "core/io/csv.h"
#include "core/io/image.h"
#include "core/io/map_io.h"
#include "core/io/point_cloud.h"
#include "tests/test_util.h"

namespace tunnelsam {
namespace {
namespace fs = std::filesystem;

std::string ReadAll(const std::string& p) {
  std::ifstream f(p, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
}

std::string Mutate(const std::string& in, std::mt19937_64& rng) {
  std::string s = in;
  std::uniform_int_distribution<size_t> pos(0, s.empty() ? 0 : s.size() - 1);
  switch (rng() % 4) {
    case 0:  // truncate
      s.resize(pos(rng));
      break;
    case 1:  // flip a few bytes
      for (int i = 0; i < 1 + static_cast<int>(rng() % 4) && !s.empty(); ++i)
        s[pos(rng)] ^= 1 << (rng() % 8);
      break;
    case 2: {  // insert a garbage run
      std::string g;
      for (int i = 0; i < 1 + static_cast<int>(rng() % 20); ++i)
        g += static_cast<char>(rng() % 256);
      s.insert(s.empty() ? 0 : pos(rng), g);
      break;
    }
    default:  // replace a token-like character with a structural one
      if (!s.empty()) s[pos(rng)] = "-:,[]{}\n #.e"[rng() % 13];
  }
  return s;
}

template <class Reader>
void Fuzz(const std::string& dir, const std::string& name, const std::string& valid,
          const Reader& read, int rounds = 300) {
  std::mt19937_64 rng(std::hash<std::string>()(name));
  const std::string p = dir + "/" + name;
  {
    std::ofstream(p, std::ios::binary) << valid;
    const Status st = read(p);
    ASSERT_TRUE(st.ok()) << "the unmutated file must read: " << st.message();
  }
  int errors = 0;
  for (int i = 0; i < rounds; ++i) {
    std::ofstream(p, std::ios::binary | std::ios::trunc) << Mutate(valid, rng);
    const Status st = read(p);
    if (!st.ok()) {
      ++errors;
      EXPECT_NE(st.message().find(name), std::string::npos) << st.message();
    }
  }
  EXPECT_GT(errors, 0) << "mutations should be noticed at least sometimes";
}

class FuzzTest : public ::testing::Test {
 protected:
  void SetUp() override { dir_ = test::TempDir("fuzz"); }
  void TearDown() override { fs::remove_all(dir_); }
  std::string dir_;
};

TEST_F(FuzzTest, Csv) {
  std::string imu = std::string(kImuCsvHeader) + "\n";
  for (int i = 0; i < 20; ++i)
    imu += std::to_string(1000 + 5 * i) + ",0.01,-0.02,0.3,0.1,0.2,9.81\n";
  Fuzz(dir_, "imu.csv", imu, [](const std::string& p) {
    std::vector<ImuSample> s;
    return ReadImuCsv(p, &s);
  });
  Fuzz(dir_, "traj.tum", "1.0 0 0 0 0 0 0 1\n1.1 0.1 0 0 0 0 0.0499792 0.99875\n",
       [](const std::string& p) {
         std::vector<StampedPose> s;
         return ReadTum(p, &s);
       });
}

TEST_F(FuzzTest, Yaml) {
  Fuzz(dir_, "camchain.yaml",
       "cam0:\n  camera_model: pinhole\n  intrinsics: [470.3, 470.5, 639.7, 524.4]\n"
       "  distortion_model: equidistant\n  distortion_coeffs: [-0.013, -0.0099, 0.012, -0.0045]\n"
       "  resolution: [1280, 1024]\n  T_cam_imu:\n  - [1, 0, 0, 0.1]\n  - [0, 1, 0, 0]\n"
       "  - [0, 0, 1, 0]\n  - [0, 0, 0, 1]\n",
       [](const std::string& p) {
         std::vector<CameraCalibration> c;
         return ReadCameraChain(p, &c);
       });
  Fuzz(dir_, "imu.yaml",
       "accelerometer_noise_density: 0.002\naccelerometer_random_walk: 0.003\n"
       "gyroscope_noise_density: 0.00017\ngyroscope_random_walk: 2e-05\nupdate_rate: 200\n",
       [](const std::string& p) {
         ImuCalibration c;
         return ReadImuCalibration(p, &c);
       });
  Fuzz(dir_, "map.yaml",
       "frame: W\nspacing: 0.5\nknots:\n  - s: 0\n    position: [0, 0, 0]\n    tangent: [1, 0, 0]\n"
       "    radius: 1.5\n  - s: 0.5\n    position: [0.5, 0, 0]\n    tangent: [1, 0, 0]\n"
       "    radius: 1.5\n",
       [](const std::string& p) {
         MapFile m;
         TS_RETURN_IF_ERROR(ReadMapYaml(p, &m));
         KnotChain c;
         return ChainFromMap(m, MapConfig(), &c).WithContext(p);
       });
}

TEST_F(FuzzTest, PcdAndPng) {
  LidarScan scan;
  for (int i = 0; i < 50; ++i) {
    LidarPoint pt;
    pt.p = Eigen::Vector3f(i, 2 * i, 3);
    pt.ring = i % 16;
    scan.points.push_back(pt);
  }
  ASSERT_TRUE(WriteLidarPcd(dir_ + "/src.pcd", scan).ok());
  auto read_pcd = [](const std::string& p) {
    LidarScan s;
    return ReadLidarPcd(p, &s);
  };
  Fuzz(dir_, "scan.pcd", ReadAll(dir_ + "/src.pcd"), read_pcd, 800);
  Fuzz(dir_, "ascii.pcd",
       "# .PCD v0.7\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 3\n"
       "HEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 3\nDATA ascii\n1 2 3\n4 5 6\n7 8 9\n",
       read_pcd, 200);
  GrayImage img;
  img.width = 16;
  img.height = 8;
  img.data.assign(128, 77);
  ASSERT_TRUE(WriteGrayImage(dir_ + "/src.png", img).ok());
  Fuzz(
      dir_, "img.png", ReadAll(dir_ + "/src.png"),
      [](const std::string& p) {
        GrayImage g;
        return ReadGrayImage(p, &g);
      },
      200);
}

}  // namespace
}  // namespace tunnelsam
