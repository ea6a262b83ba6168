#include <cmath>

#include <gtest/gtest.h>

#include "facecast/capture/procedural_head.h"
#include "facecast/capture/reconstruction.h"
#include "facecast/capture/rig.h"

namespace facecast {
namespace {

TEST(EllipsoidalMapping, SphereAroundTheCentreMapsToItsRadius) {
  const TriangleMesh sphere = MakeSphere(Eigen::Vector3d(5, -3, 2), 90, 120);
  const Ellipsoid e = Ellipsoid::AxisAligned(Eigen::Vector3d(5, -3, 2), 100, 1.5);
  MapGeometry geometry;
  geometry.width = geometry.height = 64;
  const ViewMap view = MapMeshToEllipsoid(sphere, e, geometry);
  int64_t valid = 0;
  for (size_t k = 0; k < view.map.mask.size(); ++k)
    if (view.map.mask[k]) {
      ++valid;
      EXPECT_NEAR(view.map.distance_mm[k], 90.0, 0.2);
    }
  EXPECT_GT(valid, 64 * 64 * 9 / 10);
  // Closest intersection kept where a ray meets two surfaces.
  TriangleMesh two = MakeSphere(Eigen::Vector3d(5, -3, 2), 60, 60);
  const size_t offset = two.vertices.size();
  for (const auto& v : sphere.vertices) two.vertices.push_back(v);
  for (auto f : sphere.faces) two.faces.push_back({f[0] + uint32_t(offset), f[1] + uint32_t(offset), f[2] + uint32_t(offset)});
  const ViewMap both = MapMeshToEllipsoid(two, e, geometry);
  EXPECT_GT(both.non_injective, 0);
  // Away from the poles, where the coarse inner sphere's triangles span too wide a theta.
  for (int j = 0; j < geometry.height; ++j)
    for (int i = 0; i < geometry.width; ++i) {
      const size_t k = both.map.Index(i, j);
      if (both.map.mask[k] && std::abs(geometry.Phi(j)) < 1.2) {
        EXPECT_LT(both.map.distance_mm[k], 61.0);
      }
    }
}

TEST(EllipsoidFromPoints, CentreIsMeanXYAndMinZ) {
  const Ellipsoid e = EllipsoidFromPoints({{0, 0, 10}, {2, 4, -6}, {4, 2, 30}}, 1.5);
  EXPECT_NEAR(e.centre.x(), 2, 1e-9);
  EXPECT_NEAR(e.centre.y(), 2, 1e-9);
  EXPECT_NEAR(e.centre.z(), -6, 1e-9);
  EXPECT_NEAR(e.axis3.norm() / e.axis1.norm(), 1.5, 1e-12);
}

TEST(Fusion, WeightsByCorrelation) {
  ViewMap a, b;
  a.map = DisplacementMap(2, 1);
  b.map = DisplacementMap(2, 1);
  a.weight = {0.9f, 0.5f};
  b.weight = {0.3f, 0.5f};
  a.map.mask = {1, 1};
  b.map.mask = {1, 0};
  a.map.distance_mm = {100, 80};
  b.map.distance_mm = {104, 0};
  const DisplacementMap fused = FuseViews({a, b});
  EXPECT_NEAR(fused.distance_mm[0], (0.9 * 100 + 0.3 * 104) / 1.2, 1e-5);
  EXPECT_NEAR(fused.distance_mm[1], 80, 1e-9);
}

TEST(HoleFilling, MovingLeastSquaresRestoresAQuadratic) {
  DisplacementMap map(40, 40);
  auto f = [](int i, int j) { return 100 + 0.3 * i - 0.2 * j + 0.01 * i * i + 0.005 * i * j; };
  for (int j = 0; j < 40; ++j)
    for (int i = 0; i < 40; ++i) {
      map.distance_mm[map.Index(i, j)] = f(i, j);
      map.mask[map.Index(i, j)] = 1;
    }
  for (int j = 18; j < 21; ++j)
    for (int i = 17; i < 21; ++i) map.mask[map.Index(i, j)] = 0;
  HoleFillingOptions options;
  EXPECT_EQ(FillHoles(&map, options), 12);
  for (int j = 18; j < 21; ++j)
    for (int i = 17; i < 21; ++i) {
      ASSERT_TRUE(map.mask[map.Index(i, j)]);
      EXPECT_NEAR(map.distance_mm[map.Index(i, j)], f(i, j), 0.05);
    }
}

TEST(Reconstructor, ProceduralHeadAtHalfResolution) {
  RigOptions rig_options;
  rig_options.scale = 0.5;
  auto rig = RigSimulator::Create(rig_options);
  ASSERT_TRUE(rig.ok());
  std::vector<StereoCalibration> pairs;
  std::vector<CameraModel> colour;
  for (const RigUnit& unit : (*rig)->units()) {
    pairs.push_back(CalibrationFromRig(unit));
    colour.push_back(unit.colour);
  }
  ReconstructionOptions options;
  options.map.width = options.map.height = 64;
  options.texture.width = options.texture.height = 64;
  options.stereo.guided_radius = 6;
  auto reconstructor = Reconstructor::Create(pairs, colour, options);
  ASSERT_TRUE(reconstructor.ok()) << reconstructor.status().message();
  ProceduralHeadOptions head_options;
  head_options.map = options.map;
  ProceduralHead head(head_options);
  auto images = (*rig)->Render(MakeHeadMesh(head, 0, 200));
  ASSERT_TRUE(images.ok());
  const Ellipsoid e = head.FrameEllipsoid(0);
  auto rec = (*reconstructor)->Reconstruct(*images, &e, 0, 0);
  ASSERT_TRUE(rec.ok()) << rec.status().message();
  const DisplacementMap truth = head.GroundTruth(0);
  double se = 0;
  int64_t n = 0, face = 0;
  for (int j = 0; j < 64; ++j)
    for (int i = 0; i < 64; ++i) {
      const size_t k = truth.Index(i, j);
      if (!truth.mask[k] || std::abs(options.map.Theta(i)) > 1.0 || std::abs(options.map.Phi(j)) > 1.0) continue;
      ++face;
      if (!rec->fused.mask[k]) continue;
      se += std::pow(rec->fused.distance_mm[k] - truth.distance_mm[k], 2);
      ++n;
    }
  EXPECT_GT(n, face * 6 / 10);
  EXPECT_LT(std::sqrt(se / n), 3.0);
  EXPECT_EQ(rec->frame.displacement.width, 64);
  EXPECT_EQ(rec->frame.texture.width, 64);
  // Bad input: wrong unit count, wrong image size.
  RigFrame wrong = *images;
  wrong.units.pop_back();
  EXPECT_FALSE((*reconstructor)->Reconstruct(wrong, &e, 0, 0).ok());
  wrong = *images;
  wrong.units[0].left = GrayImage(10, 10);
  EXPECT_FALSE((*reconstructor)->Reconstruct(wrong, &e, 0, 0).ok());
}

}  // namespace
}  // namespace facecast
