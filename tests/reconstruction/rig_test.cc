#include <cmath>
#include <filesystem>
#include <set>

#include <gtest/gtest.h>

#include "facecast/capture/reconstruction/calibration.h"
#include "facecast/capture/reconstruction/rig.h"

namespace facecast {
namespace {

TEST(RandomDotSlide, MinimalStandardGeneratorMatchesParkMiller) {
  uint32_t state = 1;
  for (int k = 0; k < 10000; ++k) state = MinimalStandardNext(state);
  EXPECT_EQ(state, 1043618065u);  // Park & Miller (1988) check value
  EXPECT_EQ(MinimalStandardNext(1), 16807u);
}

TEST(RandomDotSlide, TenUniformGreyLevelsOnePixelDots) {
  SlideOptions options;
  const std::vector<float> slide = MakeRandomDotSlide(options);
  ASSERT_EQ(slide.size(), 675u * 450u);
  std::vector<int> histogram(10, 0);
  for (float v : slide) {
    const int level = static_cast<int>(std::lround(v * 9));
    ASSERT_NEAR(v * 9, level, 1e-5);
    histogram[level]++;
  }
  for (int count : histogram) EXPECT_NEAR(count, 675 * 450 / 10, 675 * 450 / 50);
  options.dot_size = 5;
  options.grey_levels = 2;
  const std::vector<float> coarse = MakeRandomDotSlide(options);
  EXPECT_EQ(coarse[0], coarse[4]);
  EXPECT_EQ(coarse[0], coarse[4 * 675]);
  options.grey_levels = 1;
  EXPECT_FALSE(options.Validate().ok());
}

TEST(Rig, GeometryFollowsThesis) {
  auto rig = RigSimulator::Create(RigOptions());
  ASSERT_TRUE(rig.ok());
  const auto& units = (*rig)->units();
  ASSERT_EQ(units.size(), 3u);
  for (const RigUnit& unit : units) {
    EXPECT_NEAR((unit.left.Centre() - unit.right.Centre()).norm(), 200.0, 1e-9);
    EXPECT_NEAR((0.5 * (unit.left.Centre() + unit.right.Centre())).norm(), 700.0, 1e-9);
    EXPECT_NEAR(unit.left.K(0, 0), 9.0 / 6.4 * 768, 1e-9);
    EXPECT_EQ(unit.left.width, 768);
    EXPECT_EQ(unit.left.height, 576);
  }
  const Eigen::Vector3d a = units[0].left.Centre() + units[0].right.Centre();
  const Eigen::Vector3d b = units[1].left.Centre() + units[1].right.Centre();
  EXPECT_NEAR(std::acos(a.normalized().dot(b.normalized())) * 180 / 3.14159265358979, 50.0, 1e-6);
}

TEST(Rig, RendersPlaneWithPatternShadowsAndDepth) {
  RigOptions options;
  options.scale = 0.25;
  auto rig = RigSimulator::Create(options);
  ASSERT_TRUE(rig.ok());
  // A plane facing the middle unit, 100 mm in front of the head centre, and a small occluder.
  TriangleMesh mesh = MakePlane(Eigen::Vector3d(0, 0, 100), Eigen::Vector3d::UnitZ(), 300, 20);
  auto frame = (*rig)->Render(mesh);
  ASSERT_TRUE(frame.ok()) << frame.status().message();
  const RigUnitImages& unit = frame->units[1];
  ASSERT_EQ(unit.left.width, 192);
  // Ground-truth depth at the image centre: distance along the optical axis to z = 100.
  const CameraModel& cam = (*rig)->units()[1].left;
  const Eigen::Vector3d axis = cam.R.row(2).transpose();
  const double expected =
      (Eigen::Vector3d(0, 0, 100) - cam.Centre()).dot(Eigen::Vector3d::UnitZ()) /
      axis.dot(Eigen::Vector3d::UnitZ());
  const double centre_depth = unit.left_depth.At(96, 72);
  EXPECT_NEAR(centre_depth, std::abs(expected), 2.0);
  // Textured where the plane is: grey-level spread from the dots.
  double sum = 0, sq = 0;
  int n = 0;
  for (int y = 60; y < 84; ++y)
    for (int x = 84; x < 108; ++x) {
      sum += unit.left.At(x, y);
      sq += unit.left.At(x, y) * unit.left.At(x, y);
      ++n;
    }
  const double mean = sum / n, sd = std::sqrt(sq / n - mean * mean);
  EXPECT_GT(mean, 40);
  EXPECT_GT(sd, 10);
  // Colour image: the plane's colours, gain 1 for the middle unit.
  EXPECT_GT(unit.colour.At(96, 72)[0], 50);
  TriangleMesh empty;
  EXPECT_FALSE((*rig)->Render(empty).ok());
}

TEST(Calibration, SimulatedChartsReprojectBelowThreeTenthsPixel) {
  RigOptions options;
  options.scale = 0.5;
  auto rig = RigSimulator::Create(options);
  ASSERT_TRUE(rig.ok());
  const RigUnit& unit = (*rig)->units()[1];
  std::vector<GrayImage> left, right;
  for (const auto& pose : CalibrationBoardPoses(unit, 8, 9, 6, 25.0, 25.0, 3)) {
    left.push_back((*rig)->RenderChessboard(unit.left, 9, 6, 25.0, pose));
    right.push_back((*rig)->RenderChessboard(unit.right, 9, 6, 25.0, pose));
  }
  ChessboardOptions board;
  auto calibration = CalibrateStereoPair(left, right, board);
  ASSERT_TRUE(calibration.ok()) << calibration.status().message();
  EXPECT_LT(calibration->stereo_rms, 0.3);
  EXPECT_NEAR(calibration->right.t.norm(), 200.0, 2.0);
  EXPECT_NEAR(calibration->left.K(0, 0), unit.left.K(0, 0), unit.left.K(0, 0) * 0.02);
  // Save and load.
  const std::string path =
      (std::filesystem::temp_directory_path() / "facecast_calibration_test.txt").string();
  ASSERT_TRUE(SaveCalibration(path, {*calibration}).ok());
  auto loaded = LoadCalibration(path);
  ASSERT_TRUE(loaded.ok());
  ASSERT_EQ(loaded->size(), 1u);
  EXPECT_NEAR((*loaded)[0].right.t.x(), calibration->right.t.x(), 1e-9);
  EXPECT_NEAR((*loaded)[0].stereo_rms, calibration->stereo_rms, 1e-12);
  std::filesystem::remove(path);
  // A blank image has no board: a clear error naming the image.
  left[2] = GrayImage(left[2].width, left[2].height);
  auto failed = CalibrateStereoPair(left, right, board);
  ASSERT_FALSE(failed.ok());
  EXPECT_NE(failed.status().message().find("not found in left image 2"), std::string::npos);
  right.pop_back();
  EXPECT_FALSE(CalibrateStereoPair(left, right, board).ok());
}

TEST(Mesh, LoadsSharedFacesWhenPresent) {
  const std::string path = std::string(FACECAST_SHARED_DATA) + "/faces/f18.ply";
  if (!std::filesystem::exists(path)) GTEST_SKIP() << "shared data not found at " << path;
  auto mesh = LoadPly(path);
  ASSERT_TRUE(mesh.ok()) << mesh.status().message();
  EXPECT_EQ(mesh->vertices.size(), 30204u);
  EXPECT_EQ(mesh->faces.size(), 59697u);
  EXPECT_FALSE(LoadPly("/nonexistent.ply").ok());
}

}  // namespace
}  // namespace facecast

namespace facecast {
namespace {

TEST(Slide, LineAndSpaghettiPatternsOfTable33) {
  SlideOptions options;
  for (SlidePattern pattern : {SlidePattern::kLines, SlidePattern::kSpaghetti}) {
    options.pattern = pattern;
    const std::vector<float> slide = MakeSlide(options);
    ASSERT_EQ(slide.size(), 675u * 450u);
    double lit = 0;
    for (float v : slide) {
      ASSERT_TRUE(v == 0.0f || v == 1.0f);
      lit += v;
    }
    // Lines cover part of the slide, not all of it.
    EXPECT_GT(lit / slide.size(), 0.03);
    EXPECT_LT(lit / slide.size(), 0.5);
  }
  options.pattern = SlidePattern::kLines;
  EXPECT_EQ(MakeSlide(options)[0], 1.0f);  // every corner is a fan origin
  EXPECT_EQ(MakeSlide(options)[675 * 450 - 1], 1.0f);
}

TEST(Calibration, PlaceInWorldRestoresTheMountedPair) {
  auto rig = RigSimulator::Create(RigOptions());
  ASSERT_TRUE(rig.ok());
  const RigUnit& unit = (*rig)->units()[0];
  // The exact pair expressed in its left camera's frame, as CalibrateStereoPair returns it.
  StereoCalibration own = CalibrationFromRig(unit);
  const Eigen::Matrix3d r_lr = unit.right.R * unit.left.R.transpose();
  own.right.R = r_lr;
  own.right.t = unit.right.t - r_lr * unit.left.t;
  own.left.R = Eigen::Matrix3d::Identity();
  own.left.t = Eigen::Vector3d::Zero();
  const StereoCalibration placed = PlaceInWorld(own, unit.left);
  EXPECT_LT((placed.right.R - unit.right.R).norm(), 1e-12);
  EXPECT_LT((placed.right.t - unit.right.t).norm(), 1e-9);
  EXPECT_LT((placed.left.Centre() - unit.left.Centre()).norm(), 1e-9);
}

TEST(Rig, RendersOneUnitOnly) {
  RigOptions options;
  options.scale = 0.2;
  auto rig = RigSimulator::Create(options);
  ASSERT_TRUE(rig.ok());
  const TriangleMesh sphere = MakeSphere(Eigen::Vector3d::Zero(), 100, 40);
  auto one = (*rig)->Render(sphere, 1);
  auto all = (*rig)->Render(sphere);
  ASSERT_TRUE(one.ok() && all.ok());
  EXPECT_TRUE(one->units[0].left.empty());
  EXPECT_EQ(one->units[1].left.pixels, all->units[1].left.pixels);  // same noise seeds
  EXPECT_FALSE((*rig)->Render(sphere, 3).ok());
}

}  // namespace
}  // namespace facecast
