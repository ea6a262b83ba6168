// Tests of the displacement-map ICP (thesis Algorithm 2/3), the surface mappings used to build
// registration inputs (PLY and OBJ readers, textured mapping), the animated faces of the
// rate-distortion benchmark, the k-d tree baseline and the bad-input failures.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>

#include "facecast/capture/analysis/kdtree_icp.h"
#include "facecast/capture/analysis/mesh_mapping.h"
#include "facecast/capture/analysis/registration.h"
#include "facecast/capture/procedural_head.h"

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

Eigen::Isometry3d Motion(double degrees, const Eigen::Vector3d& axis,
                         const Eigen::Vector3d& shift) {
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
    if (truth.mask[k])
      worst = std::max(worst, std::abs(truth.distance_mm[k] - mapped.distance_mm[k]));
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

// Trimming (RegistrationOptions::trim_standard_deviations): a patch of q that p never saw
// (here a 4 mm bulge over part of the forehead, like hair or a reconstruction artefact) still
// finds closest points, and with every pair in the fit they pull the pose; trimmed, the pose
// is that of the clean maps.
TEST_F(Head, TrimmingLeavesOutlyingPairsOutOfTheFit) {
  const DisplacementMap p = Map(Eigen::Isometry3d::Identity());
  const Eigen::Isometry3d m = Motion(3, {0.2, 1, 0.1}, {2, -3, 4});
  DisplacementMap q = Map(m);
  size_t bulged = 0, rigid_valid = 0;
  for (int j = 0; j < kSize / 2; ++j)
    for (int i = 0; i < kSize; ++i) {
      const size_t k = static_cast<size_t>(j) * kSize + i;
      if (!q.mask[k]) continue;
      ++rigid_valid;
      if (j >= kSize / 8 && j < kSize / 4 && i >= kSize * 3 / 8 && i < kSize * 5 / 8) {
        q.distance_mm[k] += 4;
        ++bulged;
      }
    }
  ASSERT_GT(bulged, rigid_valid / 40);
  RegistrationOptions every_pair;
  every_pair.trim_standard_deviations = 0;
  Result<Registration> untrimmed = RegisterMaps(p, world_, q, world_, geometry_, every_pair);
  Result<Registration> trimmed = RegisterMaps(p, world_, q, world_, geometry_);
  ASSERT_TRUE(untrimmed.ok() && trimmed.ok());
  const Eigen::Isometry3d truth = m.inverse();
  const Eigen::Vector3d centre = m * Eigen::Vector3d::Zero();
  const double untrimmed_mm = TranslationError(untrimmed->transform, truth, centre);
  const double trimmed_mm = TranslationError(trimmed->transform, truth, centre);
  EXPECT_LT(trimmed_mm, 0.1) << "untrimmed " << untrimmed_mm << " mm";
  EXPECT_LT(RotationError(trimmed->transform, truth) / kDeg, 0.15);
  EXPECT_GT(untrimmed_mm, 3 * trimmed_mm);
  // The bulge's pairs are left out of the fit but still count in the reported RMS.
  EXPECT_LT(trimmed->correspondences, untrimmed->correspondences - bulged / 2);
  EXPECT_GT(trimmed->rms_mm, 0.5);
  RegistrationOptions bad;
  bad.trim_standard_deviations = 0.5;
  EXPECT_FALSE(bad.Validate().ok());
}

// The noise stop (RegistrationOptions::stop_standard_errors) ends each level once its step is
// within the pose's standard error: fewer iterations, a pose as close to the truth as running
// every level until the stall rule ends it.
TEST_F(Head, StopWithinStandardErrorsSavesIterationsNotAccuracy) {
  const DisplacementMap p = Map(Eigen::Isometry3d::Identity());
  const Eigen::Isometry3d motions[] = {Motion(4, {0.2, 1, 0.1}, {2, -3, 5}),
                                       Motion(1, {1, 0, 0.3}, {0.5, 0.2, -0.4})};
  RegistrationOptions until_stall;
  until_stall.stop_standard_errors = 0;
  int iterations_stop = 0, iterations_stall = 0;
  for (const Eigen::Isometry3d& m : motions) {
    const DisplacementMap q = Map(m);
    Result<Registration> stop = RegisterMaps(p, world_, q, world_, geometry_);
    Result<Registration> stall = RegisterMaps(p, world_, q, world_, geometry_, until_stall);
    ASSERT_TRUE(stop.ok() && stall.ok());
    EXPECT_TRUE(stop->converged);
    const Eigen::Isometry3d truth = m.inverse();
    const Eigen::Vector3d centre = m * Eigen::Vector3d::Zero();
    EXPECT_LT(RotationError(stop->transform, truth) / kDeg, 0.15);
    EXPECT_LT(TranslationError(stop->transform, truth, centre), 0.1);
    // As close to the truth as the longer run, within its noise (0.02-0.16 deg, 0.01-0.02 mm
    // at this map size).
    EXPECT_LT(RotationError(stop->transform, truth),
              RotationError(stall->transform, truth) + 0.03 * kDeg);
    EXPECT_LT(TranslationError(stop->transform, truth, centre),
              TranslationError(stall->transform, truth, centre) + 0.01);
    iterations_stop += stop->iterations;
    iterations_stall += stall->iterations;
  }
  EXPECT_LT(iterations_stop, iterations_stall);
  RegistrationOptions bad;
  bad.stop_standard_errors = -1;
  EXPECT_FALSE(bad.Validate().ok());
}

// A level cut short by max_iterations keeps its last fit (it used to be dropped, so one pass
// per level returned the start): one pass per level moves the estimate well off the start.
TEST_F(Head, IterationCapKeepsTheLastStep) {
  const DisplacementMap p = Map(Eigen::Isometry3d::Identity());
  const Eigen::Isometry3d m = Motion(3, {0, 1, 0.2}, {3, 2, -4});
  const DisplacementMap q = Map(m);
  RegistrationOptions one_pass;
  one_pass.max_iterations = 1;
  one_pass.restart_rms_mm = 0;
  Result<Registration> r = RegisterMaps(p, world_, q, world_, geometry_, one_pass);
  ASSERT_TRUE(r.ok()) << r.status().message();
  EXPECT_LE(r->iterations, one_pass.coarse_levels + 1);  // one pass per level that ran
  const Eigen::Vector3d centre = m * Eigen::Vector3d::Zero();
  EXPECT_LT(RotationError(r->transform, m.inverse()) / kDeg, 2.5);      // started 3 deg off (1.7)
  EXPECT_LT(TranslationError(r->transform, m.inverse(), centre), 2.0);  // started ~5.4 mm off (0.5)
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
    Result<double> after =
        MapRmsDistance(*registered, r->ellipsoids[t], maps[0], world_, geometry_, kSize / 2);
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
  EXPECT_LT(RotationError(maps->transform, m.inverse()), RotationError(kd->transform, m.inverse()));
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
  Result<TriangleMesh> mesh = LoadPly(path);
  ASSERT_TRUE(mesh.ok()) << mesh.status().message();
  EXPECT_EQ(mesh->vertices.size(), 4u);
  EXPECT_EQ(mesh->faces.size(), 2u);  // the quad is fanned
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
  EXPECT_FALSE(LoadPly(path).ok());
  {
    std::ofstream f(path, std::ios::trunc);
    f << "not a ply";
  }
  EXPECT_FALSE(LoadPly(path).ok());
  EXPECT_FALSE(LoadPly(path + ".missing").ok());
  std::filesystem::remove(path);
}

TEST(AnalysisMeshMapping, SharedFaceRegistersBack) {
  const std::string path = std::string(FACECAST_SHARED_DATA) + "/faces/m26.ply";
  if (!std::filesystem::exists(path)) GTEST_SKIP() << "no shared face data at " << path;
  Result<TriangleMesh> mesh = LoadPly(path);
  ASSERT_TRUE(mesh.ok()) << mesh.status().message();
  EXPECT_EQ(mesh->vertices.size(), 30204u);
  const MapGeometry g = Geometry(128);
  const Ellipsoid e = FaceEllipsoid(*mesh, g.alpha);
  Result<DisplacementMap> p = MapMesh(*mesh, Eigen::Isometry3d::Identity(), e, g);
  ASSERT_TRUE(p.ok());
  EXPECT_GT(p->ValidCount(), 128u * 128u / 3);
  Eigen::Isometry3d m = Eigen::Isometry3d::Identity();
  m.linear() =
      Eigen::AngleAxisd(5 * kDeg, Eigen::Vector3d(0.2, 1, 0.1).normalized()).toRotationMatrix();
  m.translation() = e.centre - m.linear() * e.centre + Eigen::Vector3d(5, -4, 8);
  Result<DisplacementMap> q = MapMesh(*mesh, m, e, g);
  ASSERT_TRUE(q.ok());
  Result<Registration> r = RegisterMaps(*p, e, *q, e, g);
  ASSERT_TRUE(r.ok()) << r.status().message();
  EXPECT_LT(RotationError(r->transform, m.inverse()) / kDeg, 0.1);
  EXPECT_LT(TranslationError(r->transform, m.inverse(), m * e.centre), 0.2);
}

TEST(AnalysisMeshMapping, LargeTranslationIsRecoveredByTheFurtherStarts) {
  // A shared face moved 40 mm (no rotation): from the identity the rigid rows of the two maps
  // show different parts of the face and ICP settles about 33 mm off with an RMS of ~4 mm;
  // the further starts (centroid start, every row of q) find the pose.
  const std::string path = std::string(FACECAST_SHARED_DATA) + "/faces/f18.ply";
  if (!std::filesystem::exists(path)) GTEST_SKIP() << "no shared face data at " << path;
  Result<TriangleMesh> mesh = LoadPly(path);
  ASSERT_TRUE(mesh.ok()) << mesh.status().message();
  const MapGeometry g = Geometry(128);
  const Ellipsoid e = FaceEllipsoid(*mesh, g.alpha);
  Result<DisplacementMap> p = MapMesh(*mesh, Eigen::Isometry3d::Identity(), e, g);
  ASSERT_TRUE(p.ok());
  Eigen::Isometry3d m = Eigen::Isometry3d::Identity();
  m.translation() = 40 * Eigen::Vector3d(0.694, 0.250, -0.676).normalized();
  Result<DisplacementMap> q = MapMesh(*mesh, m, e, g);
  ASSERT_TRUE(q.ok());
  RegistrationOptions one_start;
  one_start.restart_rms_mm = 0;
  Result<Registration> single = RegisterMaps(*p, e, *q, e, g, one_start);
  ASSERT_TRUE(single.ok()) << single.status().message();
  EXPECT_EQ(single->starts, 1);
  EXPECT_GT(single->rms_mm, 1.0);
  EXPECT_GT(TranslationError(single->transform, m.inverse(), m * e.centre), 10.0);
  Result<Registration> r = RegisterMaps(*p, e, *q, e, g);
  ASSERT_TRUE(r.ok()) << r.status().message();
  EXPECT_GE(r->starts, 2);
  EXPECT_LT(r->rms_mm, 0.5);
  EXPECT_LT(RotationError(r->transform, m.inverse()) / kDeg, 0.2);
  EXPECT_LT(TranslationError(r->transform, m.inverse(), m * e.centre), 0.2);
  // A small motion ends below the RMS bound at the first start: the pose is that of one start.
  m.translation() = Eigen::Vector3d(3, -2, 4);
  q = MapMesh(*mesh, m, e, g);
  ASSERT_TRUE(q.ok());
  Result<Registration> small = RegisterMaps(*p, e, *q, e, g);
  Result<Registration> small_single = RegisterMaps(*p, e, *q, e, g, one_start);
  ASSERT_TRUE(small.ok() && small_single.ok());
  EXPECT_EQ(small->starts, 1);
  EXPECT_TRUE(small->transform.isApprox(small_single->transform, 1e-12));
  RegistrationOptions bad;
  bad.restart_rms_mm = -1;
  EXPECT_FALSE(bad.Validate().ok());
}

TEST(AnalysisMeshMapping, TexturedQuadGivesTheExpectedTexels) {
  // A 30 x 30 mm quad at z = 60 in front of the ellipsoid, uv (0, 0) at its bottom-left, and
  // a texture whose red grows with the column and green with the row: bilinear sampling of
  // a linear ramp returns the ramp, so every texel is predictable from where its ray hits.
  TriangleMesh quad;
  quad.vertices = {{-15, -15, 60}, {15, -15, 60}, {15, 15, 60}, {-15, 15, 60}};
  quad.faces = {{0, 1, 2}, {0, 2, 3}};
  quad.uvs = {{0, 0}, {1, 0}, {1, 1}, {0, 1}};
  quad.uv_faces = quad.faces;
  ImageRgb8 texture(64, 64);
  for (int y = 0; y < 64; ++y)
    for (int x = 0; x < 64; ++x) {
      uint8_t* p = texture.At(x, y);
      p[0] = static_cast<uint8_t>(4 * x);
      p[1] = static_cast<uint8_t>(4 * y);
      p[2] = 77;
    }
  const MapGeometry g = Geometry(32);  // the displacement map; the texture map is 48 x 40
  const Ellipsoid e = Ellipsoid::AxisAligned(Eigen::Vector3d::Zero(), 50, g.alpha);
  std::vector<uint8_t> covered;
  Result<TextureMap> map =
      MapMeshTexture(quad, texture, Eigen::Isometry3d::Identity(), e, g, 48, 40, &covered);
  ASSERT_TRUE(map.ok()) << map.status().message();
  ASSERT_EQ(map->width, 48);
  ASSERT_EQ(map->height, 40);
  ASSERT_EQ(covered.size(), 48u * 40u);
  MapGeometry tg = g;  // texture pixel (k, l) looks along the ray of the map domain at 48 x 40
  tg.width = 48;
  tg.height = 40;
  int hits = 0, misses = 0;
  for (int l = 0; l < 40; ++l)
    for (int k = 0; k < 48; ++k) {
      const Eigen::Vector3d ray = e.Ray(tg.Theta(k), tg.Phi(l));
      const bool inside = ray.z() > 0 && std::abs(ray.x() * 60 / ray.z()) < 14.9 &&
                          std::abs(ray.y() * 60 / ray.z()) < 14.9;
      const bool outside = ray.z() <= 0 || std::abs(ray.x() * 60 / ray.z()) > 15.1 ||
                           std::abs(ray.y() * 60 / ray.z()) > 15.1;
      const uint8_t* p = map->At(k, l);
      if (inside) {
        ASSERT_EQ(covered[static_cast<size_t>(l) * 48 + k], 1) << k << "," << l;
        const Eigen::Vector3d x = ray * (60 / ray.z());
        const double u = (x.x() + 15) / 30, v = (x.y() + 15) / 30;
        const double column = std::clamp(u * 64 - 0.5, 0.0, 63.0);
        const double row = std::clamp((1 - v) * 64 - 0.5, 0.0, 63.0);
        EXPECT_NEAR(p[0], 4 * column, 1.01) << k << "," << l;
        EXPECT_NEAR(p[1], 4 * row, 1.01) << k << "," << l;
        EXPECT_EQ(p[2], 77);
        ++hits;
      } else if (outside) {
        EXPECT_EQ(covered[static_cast<size_t>(l) * 48 + k], 0) << k << "," << l;
        EXPECT_EQ(p[2], 77);  // the mean colour of the covered texels
        ++misses;
      }
    }
  EXPECT_GT(hits, 20);
  EXPECT_GT(misses, 100);
  // The hits' barycentrics reproduce the hit points.
  std::vector<MeshHit> mesh_hits;
  Result<DisplacementMap> d = MapMesh(quad, Eigen::Isometry3d::Identity(), e, g, &mesh_hits);
  ASSERT_TRUE(d.ok());
  ASSERT_EQ(mesh_hits.size(), 32u * 32u);
  int checked = 0;
  for (int j = 0; j < 32; ++j)
    for (int i = 0; i < 32; ++i) {
      const size_t n = d->Index(i, j);
      ASSERT_EQ(d->mask[n] != 0, mesh_hits[n].triangle >= 0);
      if (!d->mask[n]) continue;
      const auto& t = quad.faces[static_cast<size_t>(mesh_hits[n].triangle)];
      const Eigen::Vector3d x =
          (1.0 - mesh_hits[n].b1 - mesh_hits[n].b2) * quad.vertices[t[0]].cast<double>() +
          mesh_hits[n].b1 * quad.vertices[t[1]].cast<double>() +
          mesh_hits[n].b2 * quad.vertices[t[2]].cast<double>();
      EXPECT_LT((x - e.Ray(g.Theta(i), g.Phi(j)) * d->distance_mm[n]).norm(), 1e-4);
      ++checked;
    }
  EXPECT_GT(checked, 5);
  // An untextured mesh, an empty texture and a bad size fail.
  TriangleMesh plain = quad;
  plain.uv_faces.clear();
  EXPECT_FALSE(MapMeshTexture(plain, texture, Eigen::Isometry3d::Identity(), e, g, 48, 40).ok());
  EXPECT_FALSE(MapMeshTexture(quad, ImageRgb8(), Eigen::Isometry3d::Identity(), e, g, 48, 40).ok());
  EXPECT_FALSE(MapMeshTexture(quad, texture, Eigen::Isometry3d::Identity(), e, g, 0, 40).ok());
}

// A face-like surface looking along +z: a cylinder across x, a nose bump at y = -20 and a
// 3 mm deep mouth groove at y = -56.
TriangleMesh SyntheticFace() {
  TriangleMesh mesh;
  const int nx = 61, ny = 91;
  for (int j = 0; j < ny; ++j)
    for (int i = 0; i < nx; ++i) {
      const double x = -60 + 2.0 * i, y = -100 + 2.0 * j;
      const double z = 60 - x * x / 80 - y * y / 1000 +
                       20 * std::exp(-(x * x + (y + 20) * (y + 20)) / 100) -
                       3 * std::exp(-(y + 56) * (y + 56) / 8);
      mesh.vertices.emplace_back(x, y, z);
    }
  for (int j = 0; j + 1 < ny; ++j)
    for (int i = 0; i + 1 < nx; ++i) {
      const uint32_t a = static_cast<uint32_t>(j * nx + i), row = static_cast<uint32_t>(nx);
      mesh.faces.push_back({a, a + 1, a + row + 1});
      mesh.faces.push_back({a, a + row + 1, a + row});
    }
  return mesh;
}

void ExpectJawOpensChinOnly(const TriangleMesh& mesh, double min_drop_mm, double min_back_mm) {
  Result<FaceJaw> jaw = FitFaceJaw(mesh);
  ASSERT_TRUE(jaw.ok()) << jaw.status().message();
  ASSERT_EQ(jaw->weight.size(), mesh.vertices.size());
  EXPECT_LT(jaw->mouth_y_mm, jaw->nose_tip.y());
  EXPECT_GT(jaw->mouth_y_mm, jaw->chin_y_mm);
  const FaceJawOptions options;
  const double angle = 12 * kDeg;
  const TriangleMesh open = OpenJaw(mesh, *jaw, angle);
  ASSERT_EQ(open.vertices.size(), mesh.vertices.size());
  EXPECT_EQ(open.faces, mesh.faces);
  size_t fixed = 0, chin = 0;
  for (size_t k = 0; k < mesh.vertices.size(); ++k) {
    const Eigen::Vector3d before = mesh.vertices[k].cast<double>();
    const Eigen::Vector3d after = open.vertices[k].cast<double>();
    ASSERT_GE(jaw->weight[k], 0);
    ASSERT_LE(jaw->weight[k], 1);
    if (before.y() > jaw->mouth_y_mm + options.mouth_band_mm / 2) {  // the upper face stays put
      ASSERT_EQ(after, before) << k;
      ++fixed;
    }
    // The chin: on the mid-line, within 5 mm of the menton, in front.
    if (std::abs(before.x() - jaw->nose_tip.x()) < 5 && before.y() < jaw->chin_y_mm + 5 &&
        before.z() > jaw->nose_tip.z() - 45) {
      EXPECT_LT(after.y(), before.y() - min_drop_mm) << k;  // down
      EXPECT_LT(after.z(), before.z() - min_back_mm) << k;  // and back
      ++chin;
    }
  }
  EXPECT_GT(fixed, mesh.vertices.size() / 4);
  EXPECT_GT(chin, 0u);
  // No tearing: the blend makes the motion Lipschitz, so no edge grows beyond
  // l (1 + a + a r g) (a the angle, r the largest distance from the axis, g the weight's
  // largest gradient); a step in the weights would break this on the edges across it.
  double r_max = 0;
  for (const Eigen::Vector3f& v : mesh.vertices)
    r_max = std::max(r_max, (v.cast<double>() - jaw->pivot).cross(jaw->axis).norm());
  const double g = std::hypot(1.5 / options.mouth_band_mm, 1.5 / options.axis_band_mm);
  double worst = 0;
  for (const auto& t : mesh.faces)
    for (int e = 0; e < 3; ++e) {
      const double l0 = (mesh.vertices[t[e]] - mesh.vertices[t[(e + 1) % 3]]).norm();
      const double l1 = (open.vertices[t[e]] - open.vertices[t[(e + 1) % 3]]).norm();
      worst = std::max(worst, l1 / l0);
      ASSERT_LE(l1, l0 * (1 + angle + angle * r_max * g) + 1e-9);
    }
  EXPECT_GT(worst, 1.05);  // the lips do stretch
  // Closed jaw = the input.
  const TriangleMesh closed = OpenJaw(mesh, *jaw, 0);
  EXPECT_EQ(closed.vertices, mesh.vertices);
}

TEST(AnalysisFaceAnimation, JawKeepsTheUpperFaceAndMovesTheChin) {
  const TriangleMesh face = SyntheticFace();
  Result<FaceJaw> jaw = FitFaceJaw(face);
  ASSERT_TRUE(jaw.ok()) << jaw.status().message();
  EXPECT_NEAR(jaw->nose_tip.y(), -20, 1e-9);
  EXPECT_NEAR(jaw->chin_y_mm, -100, 1e-9);
  EXPECT_NEAR(jaw->mouth_y_mm, -56, 1.01);  // the groove, found on the profile
  ExpectJawOpensChinOnly(face, 2.0, 10.0);
  EXPECT_FALSE(FitFaceJaw(TriangleMesh{}).ok());
  FaceJawOptions bad;
  bad.mouth_search_from = 0.8;  // after mouth_search_to
  EXPECT_FALSE(FitFaceJaw(SyntheticFace(), bad).ok());
}

TEST(AnalysisFaceAnimation, SharedTexturedFaceOpensItsJaw) {
  const std::string path = std::string(FACECAST_SHARED_DATA) + "/faces/textured_face.obj";
  if (!std::filesystem::exists(path)) GTEST_SKIP() << "no shared face data at " << path;
  Result<TriangleMesh> mesh = LoadObj(path);
  ASSERT_TRUE(mesh.ok()) << mesh.status().message();
  EXPECT_EQ(mesh->vertices.size(), 30204u);
  EXPECT_EQ(mesh->faces.size(), 59697u);
  EXPECT_TRUE(mesh->textured());
  Result<FaceJaw> jaw = FitFaceJaw(*mesh);
  ASSERT_TRUE(jaw.ok()) << jaw.status().message();
  // The stomion of this face lies 0.485 of the way from the nose tip to the chin (its
  // profile dips 1.2 mm there between the lips).
  const double fraction =
      (jaw->nose_tip.y() - jaw->mouth_y_mm) / (jaw->nose_tip.y() - jaw->chin_y_mm);
  EXPECT_GT(fraction, 0.45);
  EXPECT_LT(fraction, 0.52);
  ExpectJawOpensChinOnly(*mesh, 6.0, 6.0);
}

TEST(AnalysisFaceAnimation, MotionIsSmoothAndWithinThesisLimits) {
  const FaceMotion motion;
  ASSERT_TRUE(motion.Validate().ok());
  const Eigen::Vector3d centre(0, -20, -5);
  EXPECT_TRUE(motion.Pose(0, centre).isApprox(Eigen::Isometry3d::Identity(), 1e-12));
  EXPECT_DOUBLE_EQ(motion.JawAngle(0), 0);
  double max_step_deg = 0, max_step_mm = 0, max_jaw = 0, max_rotation = 0;
  for (int k = 1; k < 250; ++k) {
    const Eigen::Isometry3d a = motion.Pose(k - 1, centre), b = motion.Pose(k, centre);
    const Eigen::Isometry3d step = b * a.inverse();
    max_step_deg = std::max(max_step_deg, Eigen::AngleAxisd(step.linear()).angle() / kDeg);
    max_step_mm = std::max(max_step_mm, (b * centre - a * centre).norm());
    max_jaw = std::max(max_jaw, motion.JawAngle(k));
    max_rotation = std::max(max_rotation, Eigen::AngleAxisd(b.linear()).angle() / kDeg);
    EXPECT_GE(motion.JawAngle(k), 0);
  }
  EXPECT_LT(max_step_deg, 5);    // thesis §5.1.2: at most 5 deg
  EXPECT_LT(max_step_mm, 15);    // and 15 mm per frame
  EXPECT_LT(max_step_deg, 1.2);  // the documented 0.65 deg per axis
  EXPECT_LT(max_step_mm, 1.9);   // and 1.05 mm per axis
  EXPECT_GT(max_rotation, 5);    // it does move
  EXPECT_NEAR(max_jaw, 12 * kDeg, 0.05 * kDeg);
  FaceMotion bad;
  bad.fps = 0;
  EXPECT_FALSE(bad.Validate().ok());
}

// The fan shortcut (RegistrationOptions::fan_shortcut) only skips triangles that cannot be
// the closest: the pose, iterations and pairs are the same with it off, and a registrar reused
// for another pair (its per-point cache is reset per call) gives what a fresh one gives. The
// shortcut belongs to the scalar search (the vectorised one searches every fan).
TEST_F(Head, FanShortcutIsExactAndNotCarriedAcrossCalls) {
  const DisplacementMap p = Map(Eigen::Isometry3d::Identity());
  const Eigen::Isometry3d m = Motion(4, {1, -0.5, 0.2}, {-8, 6, 10});
  const DisplacementMap q = Map(m);
  RegistrationOptions scalar;
  scalar.vectorised = false;
  RegistrationOptions full = scalar;
  full.fan_shortcut = false;
  Result<Registration> a = RegisterMaps(p, world_, q, world_, geometry_, full);
  MapRegistrar registrar(geometry_, scalar);
  const DisplacementMap other = Map(Motion(2, {0, 1, 0}, {5, 0, 0}));
  ASSERT_TRUE(registrar.Register(p, world_, other, world_).ok());
  Result<Registration> b = registrar.Register(p, world_, q, world_);
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_EQ(a->iterations, b->iterations);
  EXPECT_EQ(a->correspondences, b->correspondences);
  EXPECT_LT((a->transform.matrix() - b->transform.matrix()).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_NEAR(a->rms_mm, b->rms_mm, 1e-12);
  EXPECT_LT(RotationError(b->transform, m.inverse()) / kDeg, 0.15);
}

// The vectorised lookup and fan search (RegistrationOptions::vectorised, AVX2 where the CPU
// has it) pairs every point as the scalar code does: the same iterations and pairs, and poses
// equal up to the rounding of sums taken in another order. On a CPU without AVX2 both runs
// take the scalar path.
TEST_F(Head, VectorisedSearchGivesTheScalarPairs) {
  const DisplacementMap p = Map(Eigen::Isometry3d::Identity());
  RegistrationOptions scalar;
  scalar.vectorised = false;
  for (const Eigen::Isometry3d& m :
       {Motion(4, {1, -0.5, 0.2}, {-8, 6, 10}), Motion(0.5, {0, 1, 0}, {1, 0, -0.5}),
        Motion(12, {0.3, 1, 0}, {0, 0, 0})}) {
    const DisplacementMap q = Map(m, 0.4);  // mouth open: part of q without partner
    Result<Registration> a = RegisterMaps(p, world_, q, world_, geometry_, scalar);
    Result<Registration> b = RegisterMaps(p, world_, q, world_, geometry_);
    ASSERT_TRUE(a.ok() && b.ok());
    EXPECT_EQ(a->iterations, b->iterations);
    EXPECT_EQ(a->correspondences, b->correspondences);
    EXPECT_LT((a->transform.matrix() - b->transform.matrix()).cwiseAbs().maxCoeff(), 1e-9);
    EXPECT_NEAR(a->rms_mm, b->rms_mm, 1e-9);
    EXPECT_NEAR(a->observability, b->observability, 1e-9);
    EXPECT_LT(RotationError(b->transform, m.inverse()) / kDeg, 0.15);
  }
}

}  // namespace
}  // namespace facecast
