// Tests of the displacement-map ICP (thesis Algorithm 2/3), the surface mappings used to build
// registration inputs, the k-d tree baseline and the bad-input failures.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>

#include "facecast/capture/kdtree_icp.h"
#include "facecast/capture/mesh_mapping.h"
#include "facecast/capture/procedural_head.h"
#include "facecast/capture/registration.h"

namespace facecast {
namespace {

constexpr double kDeg = 3.14159265358979323846 / 180;

MapGeometry Geometry(int size) {
  MapGeometry g;
  g.width = g.height = size;
  return g;
}

Ellipsoid World(const MapGeometry& g) {
  return Ellipsoid::AxisAligned(Eigen::Vector3d::Zero(), 100.0, g.alpha);
}

Eigen::Isometry3d Motion(double degrees, const Eigen::Vector3d& axis, const Eigen::Vector3d& shift) {
  Eigen::Isometry3d m = Eigen::Isometry3d::Identity();
  m.linear() = Eigen::AngleAxisd(degrees * kDeg, axis.normalized()).toRotationMatrix();
  m.translation() = shift;
  return m;
}

class Head : public ::testing::Test {
 protected:
  static constexpr int kSize = 96;
  Head() : geometry_(Geometry(kSize)), head_(Options()), world_(World(geometry_)) {}
  ProceduralHeadOptions Options() const {
    ProceduralHeadOptions o;
    o.map = geometry_;
    return o;
  }
  DisplacementMap Map(const Eigen::Isometry3d& m, double opening = 0) const {
    Result<DisplacementMap> map = MapProceduralHead(head_, opening, m, world_, geometry_);
    EXPECT_TRUE(map.ok()) << map.status().message();
    return map.ok() ? *map : DisplacementMap();
  }
  MapGeometry geometry_;
  ProceduralHead head_;
  Ellipsoid world_;
};

TEST_F(Head, MappingOnTheHeadsOwnEllipsoidIsTheGroundTruth) {
  const DisplacementMap mapped = Map(Eigen::Isometry3d::Identity());
  const DisplacementMap truth = head_.GroundTruth(0);
  ASSERT_EQ(mapped.ValidCount(), truth.ValidCount());
  double worst = 0;
  for (size_t k = 0; k < truth.mask.size(); ++k)
    if (truth.mask[k]) worst = std::max(worst, std::abs(truth.distance_mm[k] - mapped.distance_mm[k]));
  EXPECT_LT(worst, 1e-5);
}

TEST_F(Head, MovedHeadMapsOntoMovedEllipsoidUnchanged) {
  // Fig. 5.1: moving the geometry by T equals moving the ellipsoid by T^-1.
  const Eigen::Isometry3d m = Motion(4, {1, 2, 0.5}, {6, -3, 9});
  const DisplacementMap moved = Map(m);
  Result<DisplacementMap> back = MapProceduralHead(head_, 0, Eigen::Isometry3d::Identity(),
                                                   world_.Transformed(m.inverse()), geometry_);
  ASSERT_TRUE(back.ok());
  size_t compared = 0;
  for (size_t k = 0; k < moved.mask.size(); ++k)
    if (moved.mask[k] && back->mask[k]) {
      EXPECT_NEAR(moved.distance_mm[k], back->distance_mm[k], 1e-5);
      ++compared;
    }
  EXPECT_GT(compared, moved.ValidCount() * 9 / 10);
}

TEST_F(Head, RecoversKnownRotationAndTranslation) {
  const DisplacementMap p = Map(Eigen::Isometry3d::Identity());
  MapRegistrar registrar(geometry_, RegistrationOptions{});
  const Eigen::Isometry3d motions[] = {Motion(5, {0.3, 1, 0.1}, {0, 0, 0}),
                                       Motion(0, {1, 0, 0}, {20, -10, 15}),
                                       Motion(4, {1, -0.5, 0.2}, {-8, 6, 10})};
  for (const Eigen::Isometry3d& m : motions) {
    const DisplacementMap q = Map(m);
    Result<Registration> r = registrar.Register(p, world_, q, world_);
    ASSERT_TRUE(r.ok()) << r.status().message();
    EXPECT_TRUE(r->converged);
    const Eigen::Isometry3d truth = m.inverse();
    // 96x96 maps sample the face at ~2.5 mm; the eval's 200x200 ones meet 0.05 deg.
    EXPECT_LT(RotationError(r->transform, truth) / kDeg, 0.15);
    EXPECT_LT(TranslationError(r->transform, truth, m * Eigen::Vector3d::Zero()), 0.1);
    EXPECT_LT(r->rms_mm, 0.5);
    EXPECT_GT(r->correspondences, 1000u);
  }
}

TEST_F(Head, PlainAlgorithm2ConvergesToTheSamePose) {
  const DisplacementMap p = Map(Eigen::Isometry3d::Identity());
  const Eigen::Isometry3d m = Motion(3, {0, 1, 0.2}, {3, 2, -4});
  const DisplacementMap q = Map(m);
  RegistrationOptions plain;
  plain.accelerate = false;
  plain.coarse_levels = 0;
  plain.coarse_point_to_plane = false;
  plain.max_iterations = 3000;
  plain.stall_fraction = 0;  // only stop when the energy stops falling at all
  plain.stall_iterations = 10;
  Result<Registration> a = RegisterMaps(p, world_, q, world_, geometry_, plain);
  Result<Registration> b = RegisterMaps(p, world_, q, world_, geometry_);
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_LT(RotationError(a->transform, m.inverse()) / kDeg, 0.15);
  EXPECT_LT(RotationError(b->transform, m.inverse()) / kDeg, 0.15);
  EXPECT_GT(a->iterations, b->iterations);  // acceleration pays
}

TEST_F(Head, MouthMotionDoesNotDisturbTheRigidPart) {
  // Only the upper half is used, so an open mouth in q leaves the pose exact.
  const DisplacementMap p = Map(Eigen::Isometry3d::Identity(), 0.0);
  const Eigen::Isometry3d m = Motion(2, {1, 1, 0}, {4, 0, 2});
  const DisplacementMap q = Map(m, 1.0);
  Result<Registration> r = RegisterMaps(p, world_, q, world_, geometry_);
  ASSERT_TRUE(r.ok());
  EXPECT_LT(RotationError(r->transform, m.inverse()) / kDeg, 0.15);
}

TEST_F(Head, RecursiveRegistrationFollowsTheHead) {
  std::vector<DisplacementMap> maps;
  std::vector<Ellipsoid> ellipsoids;
  std::vector<Eigen::Isometry3d> poses;
  for (uint32_t t = 0; t < 6; ++t) {
    poses.push_back(head_.HeadPose(t * 4).ToIsometry());
    maps.push_back(Map(poses.back(), head_.MouthOpening(t * 4)));
    ellipsoids.push_back(world_);
  }
  Result<SequenceRegistration> r = RegisterSequence(maps, ellipsoids, geometry_);
  ASSERT_TRUE(r.ok()) << r.status().message();
  ASSERT_EQ(r->to_first.size(), maps.size());
  for (size_t t = 1; t < maps.size(); ++t) {
    EXPECT_LT(RotationError(r->to_first[t], poses[t].inverse()) / kDeg, 0.15) << t;
    // The registered ellipsoid follows the head: its centre is the head centre.
    EXPECT_LT((r->ellipsoids[t].centre - poses[t] * Eigen::Vector3d::Zero()).norm(), 0.1) << t;
    // Remapped onto it, frame t lines up with frame 0 in the rigid part.
    Result<DisplacementMap> registered =
        RemapDisplacementMap(maps[t], world_, r->ellipsoids[t], geometry_);
    ASSERT_TRUE(registered.ok());
    Result<double> after = MapRmsDistance(*registered, r->ellipsoids[t], maps[0], world_,
                                          geometry_, kSize / 2);
    Result<double> before = MapRmsDistance(maps[t], world_, maps[0], world_, geometry_, kSize / 2);
    ASSERT_TRUE(after.ok() && before.ok());
    EXPECT_LT(*after, 0.3) << t;
    EXPECT_LT(*after, *before) << t;
  }
}

TEST_F(Head, RemapOntoTheSameEllipsoidIsIdentity) {
  const DisplacementMap p = Map(Eigen::Isometry3d::Identity());
  Result<DisplacementMap> same = RemapDisplacementMap(p, world_, world_, geometry_);
  ASSERT_TRUE(same.ok());
  for (size_t k = 0; k < p.mask.size(); ++k)
    if (same->mask[k]) {
      EXPECT_NEAR(same->distance_mm[k], p.distance_mm[k], 1e-5);
    }
  EXPECT_GT(same->ValidCount(), p.ValidCount() * 9 / 10);
}

TEST_F(Head, KdTreeBaselineRunsAndIsLessAccurate) {
  const DisplacementMap p = Map(Eigen::Isometry3d::Identity());
  // Same map: the vertex-to-vertex ICP stays at identity.
  Result<Registration> same = RegisterKdTreeIcp(p, world_, p, world_, geometry_);
  ASSERT_TRUE(same.ok()) << same.status().message();
  EXPECT_LT(RotationError(same->transform, Eigen::Isometry3d::Identity()), 1e-9);
  EXPECT_NEAR(same->rms_mm, 0, 1e-4);
  // A real motion: nearest vertices sit on both sampling grids, the bias §5.1.1 describes;
  // the sub-pixel fan closest points of Algorithm 2 avoid it.
  const Eigen::Isometry3d m = Motion(2, {0, 1, 0}, {3, 0, 0});
  const DisplacementMap q = Map(m);
  Result<Registration> kd = RegisterKdTreeIcp(p, world_, q, world_, geometry_);
  Result<Registration> maps = RegisterMaps(p, world_, q, world_, geometry_);
  ASSERT_TRUE(kd.ok() && maps.ok());
  EXPECT_LT(RotationError(maps->transform, m.inverse()),
            RotationError(kd->transform, m.inverse()));
  EXPECT_FALSE(RegisterKdTreeIcp(p, world_, DisplacementMap(kSize, kSize), world_, geometry_).ok());
}

TEST_F(Head, BadInputFailsClearly) {
  const DisplacementMap p = Map(Eigen::Isometry3d::Identity());
  MapRegistrar registrar(geometry_, RegistrationOptions{});
  // All holes.
  DisplacementMap empty(kSize, kSize);
  Result<Registration> r = registrar.Register(p, world_, empty, world_);
  EXPECT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("too few"), std::string::npos);
  EXPECT_FALSE(registrar.Register(empty, world_, p, world_).ok());
  // Wrong size, no map at all.
  EXPECT_FALSE(registrar.Register(p, world_, DisplacementMap(10, 10), world_).ok());
  EXPECT_FALSE(registrar.Register(p, world_, DisplacementMap(), world_).ok());
  // A sphere about the ellipsoid centre: rotations are unobservable.
  DisplacementMap sphere(kSize, kSize);
  for (size_t k = 0; k < sphere.mask.size(); ++k) {
    sphere.distance_mm[k] = 90;
    sphere.mask[k] = 1;
  }
  r = registrar.Register(sphere, world_, sphere, world_);
  EXPECT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("does not determine"), std::string::npos);
  // A plane z = 80 seen through the ellipsoid rays.
  DisplacementMap plane(kSize, kSize);
  for (int j = 0; j < kSize; ++j)
    for (int i = 0; i < kSize; ++i) {
      const Eigen::Vector3d ray = world_.Ray(geometry_.Theta(i), geometry_.Phi(j));
      if (ray.z() < 0.3) continue;
      plane.distance_mm[plane.Index(i, j)] = 80 / ray.z();
      plane.mask[plane.Index(i, j)] = 1;
    }
  EXPECT_FALSE(registrar.Register(plane, world_, plane, world_).ok());
  // Bad options, bad ellipsoid, a one-frame sequence.
  RegistrationOptions bad;
  bad.rigid_fraction = 0;
  EXPECT_FALSE(RegisterMaps(p, world_, p, world_, geometry_, bad).ok());
  Ellipsoid flat = world_;
  flat.axis1 = Eigen::Vector3d::Zero();
  EXPECT_FALSE(registrar.Register(p, flat, p, world_).ok());
  EXPECT_FALSE(RegisterSequence({p}, {world_}, geometry_).ok());
  EXPECT_FALSE(RegisterSequence({p, p}, {world_}, geometry_).ok());
}

TEST(AnalysisMeshMapping, PlyRoundTripAndMapping) {
  const std::string path =
      (std::filesystem::temp_directory_path() / "facecast_analysis_test.ply").string();
  {
    // A binary little-endian tetrahedron-ish cap: 4 vertices, 3 faces (one a quad fan).
    std::ofstream f(path, std::ios::binary);
    f << "ply\nformat binary_little_endian 1.0\nelement vertex 4\nproperty float x\n"
         "property float y\nproperty float z\nelement face 1\n"
         "property list uchar int vertex_indices\nend_header\n";
    const float v[12] = {-15, -15, 60, 15, -15, 60, 15, 15, 60, -15, 15, 60};
    f.write(reinterpret_cast<const char*>(v), sizeof(v));
    const unsigned char n = 4;
    const int idx[4] = {0, 1, 2, 3};
    f.write(reinterpret_cast<const char*>(&n), 1);
    f.write(reinterpret_cast<const char*>(idx), sizeof(idx));
  }
  Result<TriangleMesh> mesh = ReadPly(path);
  ASSERT_TRUE(mesh.ok()) << mesh.status().message();
  EXPECT_EQ(mesh->vertices.size(), 4u);
  EXPECT_EQ(mesh->triangles.size(), 2u);  // the quad is fanned
  const MapGeometry g = Geometry(64);
  const Ellipsoid e = Ellipsoid::AxisAligned(Eigen::Vector3d::Zero(), 50, g.alpha);
  Result<DisplacementMap> map = MapMesh(*mesh, Eigen::Isometry3d::Identity(), e, g);
  ASSERT_TRUE(map.ok());
  ASSERT_GT(map->ValidCount(), 20u);
  for (int j = 0; j < 64; ++j)
    for (int i = 0; i < 64; ++i)
      if (map->mask[map->Index(i, j)]) {
        const Eigen::Vector3d x = e.Ray(g.Theta(i), g.Phi(j)) * map->distance_mm[map->Index(i, j)];
        EXPECT_NEAR(x.z(), 60, 1e-4);
      }
  // Truncated and garbage files fail.
  {
    std::ofstream f(path, std::ios::binary | std::ios::trunc);
    f << "ply\nformat binary_little_endian 1.0\nelement vertex 4\nproperty float x\n"
         "property float y\nproperty float z\nend_header\n1234";
  }
  EXPECT_FALSE(ReadPly(path).ok());
  {
    std::ofstream f(path, std::ios::trunc);
    f << "not a ply";
  }
  EXPECT_FALSE(ReadPly(path).ok());
  EXPECT_FALSE(ReadPly(path + ".missing").ok());
  std::filesystem::remove(path);
}

TEST(AnalysisMeshMapping, SharedFaceRegistersBack) {
  const std::string path = std::string(FACECAST_SHARED_DATA) + "/faces/m26.ply";
  if (!std::filesystem::exists(path)) GTEST_SKIP() << "no shared face data at " << path;
  Result<TriangleMesh> mesh = ReadPly(path);
  ASSERT_TRUE(mesh.ok()) << mesh.status().message();
  EXPECT_EQ(mesh->vertices.size(), 30204u);
  const MapGeometry g = Geometry(128);
  const Ellipsoid e = FaceEllipsoid(*mesh, g.alpha);
  Result<DisplacementMap> p = MapMesh(*mesh, Eigen::Isometry3d::Identity(), e, g);
  ASSERT_TRUE(p.ok());
  EXPECT_GT(p->ValidCount(), 128u * 128u / 3);
  Eigen::Isometry3d m = Eigen::Isometry3d::Identity();
  m.linear() = Eigen::AngleAxisd(5 * kDeg, Eigen::Vector3d(0.2, 1, 0.1).normalized()).toRotationMatrix();
  m.translation() = e.centre - m.linear() * e.centre + Eigen::Vector3d(5, -4, 8);
  Result<DisplacementMap> q = MapMesh(*mesh, m, e, g);
  ASSERT_TRUE(q.ok());
  Result<Registration> r = RegisterMaps(*p, e, *q, e, g);
  ASSERT_TRUE(r.ok()) << r.status().message();
  EXPECT_LT(RotationError(r->transform, m.inverse()) / kDeg, 0.1);
  EXPECT_LT(TranslationError(r->transform, m.inverse(), m * e.centre), 0.2);
}

}  // namespace
}  // namespace facecast
