// Reference triangulation (thesis eq. 4.9 and the §3.3.8 step-discontinuity constraint).
#include <gtest/gtest.h>

#include <cmath>
#include <thread>

#include "codec_test_util.h"
#include "facecast/codec/mesh.h"

namespace facecast {
namespace {

MapGeometry Geometry(int w, int h, double half_angle = 0.5) {
  MapGeometry g;
  g.width = w;
  g.height = h;
  g.theta_min = g.phi_min = -half_angle;
  g.theta_max = g.phi_max = half_angle;
  return g;
}

EllipsoidFrame ConstantFrame(const MapGeometry& g, const DisplacementQuantiser& q, double d_mm) {
  EllipsoidFrame frame;
  DisplacementMap map(g.width, g.height);
  std::fill(map.distance_mm.begin(), map.distance_mm.end(), d_mm);
  std::fill(map.mask.begin(), map.mask.end(), uint8_t{1});
  frame.displacement = q.Pack(map);
  frame.texture = ImageRgb8(4, 4);
  frame.ellipsoid = Ellipsoid::AxisAligned(Eigen::Vector3d(10, 20, 30), 100.0, 1.5);
  return frame;
}

void SetCode(EllipsoidFrame* frame, int i, int j, uint32_t code) {
  uint8_t* p = frame->displacement.At(i, j);
  p[0] = static_cast<uint8_t>(code >> 16);
  p[1] = static_cast<uint8_t>(code >> 8);
  p[2] = static_cast<uint8_t>(code);
}

TriangulationOptions Edge(double mm) {
  TriangulationOptions o;
  o.max_edge_mm = mm;
  return o;
}

TEST(CodecTriangulate, ConstantMapGivesAFullGrid) {
  const MapGeometry g = Geometry(32, 24);
  const DisplacementQuantiser q;
  const EllipsoidFrame frame = ConstantFrame(g, q, 100.0);
  const Result<Mesh> mesh = TriangulateFrame(frame, g, q, Edge(20));
  ASSERT_TRUE(mesh.ok()) << mesh.status().message();
  EXPECT_EQ(mesh->positions.size(), 32u * 24);
  EXPECT_EQ(mesh->uvs.size(), 32u * 24);
  EXPECT_EQ(mesh->faces.size(), 31u * 23 * 2);
  const Eigen::Vector3d c = frame.ellipsoid.centre;
  const double d = q.Distance(q.Code(100.0));
  for (size_t k = 0; k < mesh->positions.size(); ++k) {
    const auto& p = mesh->positions[k];
    const Eigen::Vector3d x(p[0], p[1], p[2]);
    ASSERT_NEAR((x - c).norm(), d, 1e-3) << k;  // eq. 4.9: |x - c| = D
  }
  // Vertex (i, j) lies on the ray of pixel (i, j) and carries uv of its pixel centre.
  const int i = 5, j = 17;
  const size_t k = static_cast<size_t>(j) * 32 + i;
  const Eigen::Vector3d expected = c + d * frame.ellipsoid.Ray(g.Theta(i), g.Phi(j));
  const auto& p = mesh->positions[k];
  EXPECT_NEAR(p[0], expected.x(), 1e-3);
  EXPECT_NEAR(p[1], expected.y(), 1e-3);
  EXPECT_NEAR(p[2], expected.z(), 1e-3);
  EXPECT_FLOAT_EQ(mesh->uvs[k][0], (i + 0.5f) / 32);
  EXPECT_FLOAT_EQ(mesh->uvs[k][1], (j + 0.5f) / 24);
  // Every face is wound counter-clockwise seen from outside (normal away from the centre).
  for (const auto& f : mesh->faces) {
    const auto v = [&](uint32_t n) {
      return Eigen::Vector3d(mesh->positions[n][0], mesh->positions[n][1], mesh->positions[n][2]);
    };
    const Eigen::Vector3d normal = (v(f[1]) - v(f[0])).cross(v(f[2]) - v(f[0]));
    ASSERT_GT(normal.dot((v(f[0]) + v(f[1]) + v(f[2])) / 3 - c), 0);
  }
  EXPECT_EQ(mesh->texture.pixels, frame.texture.pixels);
}

TEST(CodecTriangulate, StepDiscontinuityRemovesTriangles) {
  const MapGeometry g = Geometry(32, 32);
  const DisplacementQuantiser q;
  EllipsoidFrame frame = ConstantFrame(g, q, 100.0);
  // Right half 50 mm further out: a step far above the 20 mm limit.
  for (int j = 0; j < 32; ++j)
    for (int i = 16; i < 32; ++i) SetCode(&frame, i, j, q.Code(150.0));
  const Result<Mesh> mesh = TriangulateFrame(frame, g, q, Edge(20));
  ASSERT_TRUE(mesh.ok());
  EXPECT_EQ(mesh->positions.size(), 32u * 32);
  // The column of quads straddling the step loses both of its triangles.
  EXPECT_EQ(mesh->faces.size(), 31u * 31 * 2 - 31 * 2);
  for (const auto& f : mesh->faces) {
    const bool right0 = f[0] % 32 >= 16, right1 = f[1] % 32 >= 16, right2 = f[2] % 32 >= 16;
    ASSERT_TRUE(right0 == right1 && right1 == right2) << "a triangle bridges the step";
  }
  // With a generous limit the step is bridged.
  const Result<Mesh> bridged = TriangulateFrame(frame, g, q, Edge(200));
  ASSERT_TRUE(bridged.ok());
  EXPECT_EQ(bridged->faces.size(), 31u * 31 * 2);
  // A limit below the sample spacing keeps no triangle at all.
  const Result<Mesh> none = TriangulateFrame(frame, g, q, Edge(0.5));
  ASSERT_TRUE(none.ok());
  EXPECT_TRUE(none->faces.empty());
  EXPECT_EQ(none->positions.size(), 32u * 32);
}

TEST(CodecTriangulate, InvalidPixelsMakeNoVertices) {
  const MapGeometry g = Geometry(16, 16);
  const DisplacementQuantiser q;
  EllipsoidFrame frame = ConstantFrame(g, q, 100.0);
  SetCode(&frame, 7, 9, 0);  // one isolated interior hole
  const Result<Mesh> one = TriangulateFrame(frame, g, q, Edge(30));
  ASSERT_TRUE(one.ok());
  EXPECT_EQ(one->positions.size(), 16u * 16 - 1);
  // Each of the four quads around the hole keeps exactly one of its two triangles.
  EXPECT_EQ(one->faces.size(), 15u * 15 * 2 - 4);
  for (const auto& f : one->faces)
    for (uint32_t n : f) ASSERT_LT(n, one->positions.size());
  // No vertex sits on the hole's ray: check the uv of the missing pixel is absent.
  for (const auto& uv : one->uvs)
    ASSERT_FALSE(std::abs(uv[0] - 7.5f / 16) < 1e-6f && std::abs(uv[1] - 9.5f / 16) < 1e-6f);

  // A block of holes plus a whole row.
  for (int j = 2; j < 5; ++j)
    for (int i = 2; i < 5; ++i) SetCode(&frame, i, j, 0);
  for (int i = 0; i < 16; ++i) SetCode(&frame, i, 15, 0);
  const Result<Mesh> many = TriangulateFrame(frame, g, q, Edge(30));
  ASSERT_TRUE(many.ok());
  EXPECT_EQ(many->positions.size(), 16u * 16 - 1 - 9 - 16);

  // An all-invalid map is an empty mesh, not an error.
  EllipsoidFrame empty = frame;
  std::fill(empty.displacement.pixels.begin(), empty.displacement.pixels.end(), uint8_t{0});
  const Result<Mesh> nothing = TriangulateFrame(empty, g, q, Edge(30));
  ASSERT_TRUE(nothing.ok());
  EXPECT_TRUE(nothing->positions.empty());
  EXPECT_TRUE(nothing->faces.empty());
}

TEST(CodecTriangulate, DeterministicAndIndependentOfEarlierCalls) {
  const ProceduralHeadOptions head = testing::HeadOptions(64, 64);
  const ProceduralHead generator(head);
  const EllipsoidFrame frame = generator.Frame(12);
  const DisplacementQuantiser q(head.range_mm);
  const Result<Mesh> a = TriangulateFrame(frame, head.map, q, Edge(10));
  ASSERT_TRUE(a.ok());
  EXPECT_GT(a->faces.size(), 1000u);
  // Triangulate another geometry in between (the ray table is cached per thread).
  const MapGeometry other = Geometry(16, 16);
  ASSERT_TRUE(TriangulateFrame(ConstantFrame(other, q, 80), other, q, Edge(10)).ok());
  const Result<Mesh> b = TriangulateFrame(frame, head.map, q, Edge(10));
  ASSERT_TRUE(b.ok());
  EXPECT_EQ(a->positions, b->positions);
  EXPECT_EQ(a->uvs, b->uvs);
  EXPECT_EQ(a->faces, b->faces);
  // Same pixel grid but different angles must not reuse the cached rays.
  MapGeometry shifted = head.map;
  shifted.theta_min += 0.1;
  const Result<Mesh> c = TriangulateFrame(frame, shifted, q, Edge(10));
  ASSERT_TRUE(c.ok());
  EXPECT_NE(c->positions, a->positions);
}

TEST(CodecTriangulate, MovingEllipsoidGivesTheMeshOfAFreshCache) {
  // A rotating ellipsoid's axis lengths differ in their last bits from frame to frame, so
  // the cached rays are renormalised; the mesh must equal one made with empty caches.
  const ProceduralHeadOptions head = testing::HeadOptions(64, 64);
  const ProceduralHead generator(head);
  const DisplacementQuantiser q(head.range_mm);
  Mesh sequential;
  for (int k = 0; k < 6; ++k)
    ASSERT_TRUE(TriangulateFrame(generator.Frame(k), head.map, q, Edge(10), &sequential).ok());
  const EllipsoidFrame last = generator.Frame(5);
  Result<Mesh> fresh = Mesh{};
  std::thread([&] { fresh = TriangulateFrame(last, head.map, q, Edge(10)); }).join();
  ASSERT_TRUE(fresh.ok());
  EXPECT_EQ(sequential.positions, fresh->positions);
  EXPECT_EQ(sequential.faces, fresh->faces);
}

// The triangulation as first written (scalar, one pass per stage): the optimised code
// (ray tables in SIMD, edge lengths per block row) must give exactly this mesh.
Mesh ReferenceMesh(const EllipsoidFrame& frame, const MapGeometry& g,
                   const DisplacementQuantiser& q, double max_edge_mm) {
  Mesh mesh;
  const Ellipsoid& e = frame.ellipsoid;
  const double lengths[3] = {e.axis1.norm(), e.axis2.norm(), e.axis3.norm()};
  const Eigen::Vector3d u1 = e.axis1 / lengths[0], u2 = e.axis2 / lengths[1],
                        u3 = e.axis3 / lengths[2];
  const int w = g.width, h = g.height;
  constexpr uint32_t kNone = UINT32_MAX;
  std::vector<uint32_t> vertex_of(static_cast<size_t>(w) * h, kNone);
  for (int j = 0; j < h; ++j) {
    for (int i = 0; i < w; ++i) {
      const size_t k = static_cast<size_t>(j) * w + i;
      const uint32_t code = PackedCode(frame.displacement.pixels.data() + 3 * k);
      if (code == 0) continue;
      const double phi = g.Phi(j), theta = g.Theta(i);
      const double f[3] = {std::cos(phi) * std::sin(theta), std::sin(phi),
                           std::cos(phi) * std::cos(theta)};
      const double x[3] = {f[0] * lengths[0], f[1] * lengths[1], f[2] * lengths[2]};
      const double norm = std::sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2]);
      const double l[3] = {x[0] / norm, x[1] / norm, x[2] / norm};
      const double d = code * q.step_mm();
      vertex_of[k] = static_cast<uint32_t>(mesh.positions.size());
      mesh.positions.push_back(
          {static_cast<float>(e.centre.x() + d * (l[0] * u1.x() + l[1] * u2.x() + l[2] * u3.x())),
           static_cast<float>(e.centre.y() + d * (l[0] * u1.y() + l[1] * u2.y() + l[2] * u3.y())),
           static_cast<float>(e.centre.z() + d * (l[0] * u1.z() + l[1] * u2.z() + l[2] * u3.z()))});
      mesh.uvs.push_back({(i + 0.5f) * (1.0f / w), (j + 0.5f) * (1.0f / h)});
    }
  }
  auto squared = [&](uint32_t a, uint32_t b) {
    const auto &p = mesh.positions[a], &r = mesh.positions[b];
    const float x = p[0] - r[0], y = p[1] - r[1], z = p[2] - r[2];
    return x * x + y * y + z * z;
  };
  const float max2 = static_cast<float>(max_edge_mm * max_edge_mm);
  auto close = [&](uint32_t a, uint32_t b) {
    return a != kNone && b != kNone && squared(a, b) < max2;
  };
  for (int j = 0; j + 1 < h; ++j) {
    for (int i = 0; i + 1 < w; ++i) {
      const size_t k = static_cast<size_t>(j) * w + i;
      const uint32_t a = vertex_of[k], b = vertex_of[k + w], c = vertex_of[k + 1],
                     d = vertex_of[k + w + 1];
      const bool ab = close(a, b), ac = close(a, c), bd = close(b, d), cd = close(c, d);
      if (!((ab && ac) || (bd && cd) || (ab && bd) || (cd && ac))) continue;
      const bool split_bc =
          a == kNone || d == kNone || (b != kNone && c != kNone && squared(b, c) <= squared(a, d));
      if (split_bc) {
        if (!close(b, c)) continue;
        if (ab && ac) mesh.faces.push_back({a, b, c});
        if (bd && cd) mesh.faces.push_back({c, b, d});
      } else {
        if (!close(a, d)) continue;
        if (ab && bd) mesh.faces.push_back({a, b, d});
        if (cd && ac) mesh.faces.push_back({a, d, c});
      }
    }
  }
  return mesh;
}

TEST(CodecTriangulate, EqualsTheScalarReferenceBitForBit) {
  // Odd sizes exercise the vector loops' tails; holes, whole invalid rows and steps exercise
  // every branch of the block split; a rotated ellipsoid changes the axis lengths' last bits.
  const DisplacementQuantiser q;
  uint32_t state = 12345;
  auto next = [&] { return state = state * 1664525u + 1013904223u; };
  struct Case {
    int w, h;
    double max_edge_mm;  // above the grid spacing, below the 20 mm steps
  };
  for (const Case& c : {Case{37, 29, 8.0}, Case{64, 64, 6.0}, Case{5, 3, 19.0}}) {
    const int w = c.w, h = c.h;
    const MapGeometry g = Geometry(w, h, w < 10 ? 0.1 : 0.9);
    size_t faces = 0;
    for (int trial = 0; trial < 3; ++trial) {
      EllipsoidFrame frame = ConstantFrame(g, q, 100.0);
      frame.ellipsoid = Ellipsoid::AxisAligned(Eigen::Vector3d(3, -7, 11), 90.0 + trial, 1.5);
      const Eigen::Matrix3d r =
          Eigen::AngleAxisd(0.1 + 0.3 * trial, Eigen::Vector3d(1, 2, 3).normalized())
              .toRotationMatrix();
      frame.ellipsoid.axis1 = r * frame.ellipsoid.axis1;
      frame.ellipsoid.axis2 = r * frame.ellipsoid.axis2;
      frame.ellipsoid.axis3 = r * frame.ellipsoid.axis3;
      for (int j = 0; j < h; ++j) {
        for (int i = 0; i < w; ++i) {
          const uint32_t u = next() >> 8;
          const bool hole = u % 7 == 0 || (trial == 1 && j == 1);
          const double d = 100.0 + (u % 13 == 0 ? 20.0 : 0.0) + (u % 1000) * 0.004;
          SetCode(&frame, i, j, hole ? 0 : q.Code(d));
        }
      }
      const Mesh expected = ReferenceMesh(frame, g, q, c.max_edge_mm);
      const Result<Mesh> mesh = TriangulateFrame(frame, g, q, Edge(c.max_edge_mm));
      ASSERT_TRUE(mesh.ok()) << mesh.status().message();
      EXPECT_EQ(mesh->positions, expected.positions) << w << "x" << h << " trial " << trial;
      EXPECT_EQ(mesh->uvs, expected.uvs);
      EXPECT_EQ(mesh->faces, expected.faces) << w << "x" << h << " trial " << trial;
      faces += expected.faces.size();
    }
    EXPECT_GT(faces, 0u) << w << "x" << h;  // the comparison covered triangles too
  }
}

TEST(CodecTriangulate, RejectsInconsistentInput) {
  const MapGeometry g = Geometry(16, 16);
  const DisplacementQuantiser q;
  const EllipsoidFrame frame = ConstantFrame(g, q, 100.0);
  EXPECT_EQ(TriangulateFrame(frame, Geometry(16, 17), q, Edge(10)).status().code(),
            StatusCode::kInvalidArgument);
  EXPECT_FALSE(TriangulateFrame(frame, g, q, Edge(0)).ok());
  EXPECT_FALSE(TriangulateFrame(frame, g, q, Edge(NAN)).ok());
  MapGeometry bad = g;
  bad.width = 1;
  EXPECT_FALSE(TriangulateFrame(frame, bad, q, Edge(10)).ok());
  EllipsoidFrame degenerate = frame;
  degenerate.ellipsoid.axis1.setZero();
  EXPECT_FALSE(TriangulateFrame(degenerate, g, q, Edge(10)).ok());
}

}  // namespace
}  // namespace facecast
