#include <cmath>
#include <random>

#include <gtest/gtest.h>
#include <Eigen/Dense>

#include "facecast/capture/procedural_head.h"
#include "facecast/capture/reconstruction/reconstruction.h"
#include "facecast/capture/reconstruction/rig.h"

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
  for (auto f : sphere.faces)
    two.faces.push_back(
        {f[0] + uint32_t(offset), f[1] + uint32_t(offset), f[2] + uint32_t(offset)});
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

// The straightforward eq. 4.10-4.12 fit (every window offset, Eigen's outer products), as
// FillHoles was written before its speed-up.
int64_t ReferenceFillHoles(DisplacementMap* map, const HoleFillingOptions& options) {
  const int W = map->width, H = map->height;
  const std::vector<uint8_t>& m = map->mask;
  const std::vector<uint8_t> mc =
      Erode(Dilate(m, W, H, options.closing_size), W, H, options.closing_size);
  std::vector<uint8_t> mh(m.size());
  for (size_t k = 0; k < m.size(); ++k) mh[k] = mc[k] && !m[k];
  std::vector<uint8_t> mn = Dilate(mh, W, H, options.neighbourhood_size);
  for (size_t k = 0; k < m.size(); ++k) mn[k] = mn[k] && m[k];
  std::vector<double> value(m.size(), 0.0);
  std::vector<uint8_t> filled(m.size(), 0);
  int64_t count = 0;
  const int r = options.max_radius;
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x) {
      if (!mh[map->Index(x, y)]) continue;
      Eigen::Matrix<double, 6, 6> ata = Eigen::Matrix<double, 6, 6>::Zero();
      Eigen::Matrix<double, 6, 1> atb = Eigen::Matrix<double, 6, 1>::Zero();
      int samples = 0;
      for (int dy = -r; dy <= r; ++dy)
        for (int dx = -r; dx <= r; ++dx) {
          const int sx = x + dx, sy = y + dy;
          if (sx < 0 || sy < 0 || sx >= W || sy >= H || !mn[map->Index(sx, sy)]) continue;
          const double d2 = dx * dx + dy * dy;
          const double w = std::exp(-options.beta * d2) / d2;
          Eigen::Matrix<double, 6, 1> a;
          a << 1, dx, dy, dx * dx, dy * dy, dx * dy;
          ata += w * a * a.transpose();
          atb += w * map->distance_mm[map->Index(sx, sy)] * a;
          ++samples;
        }
      if (samples < 6) continue;
      const Eigen::Matrix<double, 6, 1> c = ata.ldlt().solve(atb);
      if (!std::isfinite(c(0)) || c(0) <= 0) continue;
      value[map->Index(x, y)] = c(0);
      filled[map->Index(x, y)] = 1;
      ++count;
    }
  for (size_t k = 0; k < m.size(); ++k)
    if (filled[k]) {
      map->distance_mm[k] = value[k];
      map->mask[k] = 1;
    }
  return count;
}

TEST(HoleFilling, FastFitIsBitIdenticalToTheStraightforwardOne) {
  std::mt19937 rng(11);
  DisplacementMap map(90, 70);
  for (int j = 0; j < 70; ++j)
    for (int i = 0; i < 90; ++i) {
      map.distance_mm[map.Index(i, j)] =
          100 + 0.2 * i + 8 * std::sin(0.1 * j) + 0.01 * (rng() % 100);
      map.mask[map.Index(i, j)] = (i - 45) * (i - 45) + (j - 35) * (j - 35) < 900 && rng() % 7 != 0;
    }
  for (int j = 30; j < 34; ++j)
    for (int i = 40; i < 47; ++i) map.mask[map.Index(i, j)] = 0;  // one larger hole
  for (int threads : {1, 2, 3}) {
    DisplacementMap fast = map, reference = map;
    HoleFillingOptions options;
    options.threads = threads;
    const int64_t filled = FillHoles(&fast, options);
    EXPECT_GT(filled, 100);
    EXPECT_EQ(filled, ReferenceFillHoles(&reference, options));
    EXPECT_EQ(fast.mask, reference.mask);
    EXPECT_EQ(fast.distance_mm, reference.distance_mm);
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
      if (!truth.mask[k] || std::abs(options.map.Theta(i)) > 1.0 ||
          std::abs(options.map.Phi(j)) > 1.0)
        continue;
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

// The brute-force definition: the first non-zero value of the window, rows then columns.
std::vector<uint8_t> ReferenceDilate(const std::vector<uint8_t>& mask, int W, int H, int size) {
  const int r = size / 2;
  std::vector<uint8_t> tmp(mask.size(), 0), out(mask.size(), 0);
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x)
      for (int k = std::max(0, x - r); k <= std::min(W - 1, x + r); ++k)
        if (mask[static_cast<size_t>(y) * W + k]) {
          tmp[static_cast<size_t>(y) * W + x] = mask[static_cast<size_t>(y) * W + k];
          break;
        }
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x)
      for (int k = std::max(0, y - r); k <= std::min(H - 1, y + r); ++k)
        if (tmp[static_cast<size_t>(k) * W + x]) {
          out[static_cast<size_t>(y) * W + x] = tmp[static_cast<size_t>(k) * W + x];
          break;
        }
  return out;
}

TEST(Morphology, DilateAndErodeMatchTheBruteForceDefinition) {
  std::mt19937 rng(7);
  const int W = 37, H = 23;
  for (int density : {2, 20, 60, 95}) {
    std::vector<uint8_t> mask(static_cast<size_t>(W) * H);
    for (auto& v : mask)
      v = static_cast<int>(rng() % 100) < density ? static_cast<uint8_t>(1 + rng() % 3) : 0;
    for (int size : {1, 3, 5, 9, 13}) {
      EXPECT_EQ(Dilate(mask, W, H, size), ReferenceDilate(mask, W, H, size))
          << density << " " << size;
      std::vector<uint8_t> inverse(mask.size());
      for (size_t k = 0; k < mask.size(); ++k) inverse[k] = !mask[k];
      std::vector<uint8_t> expected = ReferenceDilate(inverse, W, H, size);
      for (auto& v : expected) v = !v;
      EXPECT_EQ(Erode(mask, W, H, size), expected) << density << " " << size;
    }
  }
}

TEST(Triangulation, OnePassMeshEqualsRangeImageThenMesh) {
  RigOptions rig_options;
  rig_options.scale = 0.25;
  auto rig = RigSimulator::Create(rig_options);
  ASSERT_TRUE(rig.ok());
  auto rect = ComputeRectification(CalibrationFromRig((*rig)->units()[1]));
  ASSERT_TRUE(rect.ok());
  FloatImage disparity(rect->width, rect->height), score(rect->width, rect->height);
  std::mt19937 rng(3);
  const float d0 = static_cast<float>(rect->DisparityAtDepth(700));
  for (int y = 0; y < rect->height; ++y)
    for (int x = 0; x < rect->width; ++x) {
      const size_t k = static_cast<size_t>(y) * rect->width + x;
      if (rng() % 10 == 0) continue;  // holes
      // A smooth surface with a step (some faces dropped by the edge constraint).
      disparity.values[k] =
          d0 + 0.01f * x + (x > rect->width / 2 ? 3.0f : 0.0f) + 0.001f * (rng() % 100);
      score.values[k] = 0.5f + 0.001f * (rng() % 400);
    }
  const MeshingOptions options;
  auto range = TriangulateDisparity(disparity, score, *rect);
  ASSERT_TRUE(range.ok());
  const TriangleMesh expected = MeshRangeImage(*range, options);
  std::vector<int32_t> ids;
  auto mesh = TriangulateAndMesh(disparity, score, *rect, options, &ids);
  ASSERT_TRUE(mesh.ok());
  ASSERT_GT(expected.faces.size(), 1000u);
  ASSERT_EQ(mesh->vertices.size(), expected.vertices.size());
  for (size_t v = 0; v < expected.vertices.size(); ++v)
    ASSERT_EQ(mesh->vertices[v], expected.vertices[v]) << v;
  EXPECT_EQ(mesh->confidence, expected.confidence);
  EXPECT_EQ(mesh->faces, expected.faces);
  EXPECT_FALSE(TriangulateAndMesh(FloatImage(8, 8), score, *rect, options).ok());
}

TEST(Reconstructor, OutputDoesNotDependOnTheThreadCount) {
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
  ProceduralHeadOptions head_options;
  ProceduralHead head(head_options);
  auto images = (*rig)->Render(MakeHeadMesh(head, 1, 200));
  ASSERT_TRUE(images.ok());
  const Ellipsoid e = head.FrameEllipsoid(1);
  std::vector<Reconstruction> results;
  for (int threads : {1, 2, 3}) {
    ReconstructionOptions options;
    options.map.width = options.map.height = 96;
    options.texture.width = options.texture.height = 128;
    options.stereo.guided_radius = 6;
    options.threads = threads;
    auto reconstructor = Reconstructor::Create(pairs, colour, options);
    ASSERT_TRUE(reconstructor.ok()) << reconstructor.status().message();
    auto rec = (*reconstructor)->Reconstruct(*images, &e, 1, 0);
    ASSERT_TRUE(rec.ok()) << rec.status().message();
    results.push_back(std::move(rec.value()));
  }
  const Reconstruction& a = results[0];
  ASSERT_GT(a.fused.ValidCount(), 1000u);
  EXPECT_GT(a.stats.filled, 0);
  for (size_t t = 1; t < results.size(); ++t) {
    const Reconstruction& b = results[t];
    for (size_t u = 0; u < a.disparities.size(); ++u) {
      EXPECT_EQ(a.disparities[u].disparity.values, b.disparities[u].disparity.values) << u;
      EXPECT_EQ(a.meshes[u].faces, b.meshes[u].faces) << u;
      EXPECT_EQ(a.views[u].map.distance_mm, b.views[u].map.distance_mm) << u;
      EXPECT_EQ(a.views[u].weight, b.views[u].weight) << u;
    }
    EXPECT_EQ(a.fused.mask, b.fused.mask);
    EXPECT_EQ(a.fused.distance_mm, b.fused.distance_mm);
    EXPECT_EQ(a.stats.filled, b.stats.filled);
    EXPECT_EQ(a.frame.displacement.pixels, b.frame.displacement.pixels);
    EXPECT_EQ(a.frame.texture.pixels, b.frame.texture.pixels);
  }
}

}  // namespace
}  // namespace facecast
