// Tests of the mesh writers (PLY, OBJ + MTL + PNG), Draco export/import and the preview
// renderer, on small synthetic meshes.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <numbers>
#include <random>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include <unistd.h>

#include "facecast/codec/mesh.h"
#include "facecast/codec/sequence.h"

namespace facecast {
namespace {

namespace fs = std::filesystem;

// A planar grid of n x n vertices spanning [-size/2, size/2]^2 in x/y at depth z, facing +z
// (counter-clockwise seen from +z), uv over [0, 1] with v = 0 at the top (largest y), and a
// texture whose top half is red and bottom half blue.
Mesh MakeGrid(int n, float size_mm, float z_mm = 0.f, bool wavy = false) {
  Mesh mesh;
  for (int j = 0; j < n; ++j) {
    for (int i = 0; i < n; ++i) {
      const float u = static_cast<float>(i) / (n - 1);
      const float v = static_cast<float>(j) / (n - 1);
      const float x = (u - 0.5f) * size_mm;
      const float y = (0.5f - v) * size_mm;
      const float z = z_mm + (wavy ? 5.f * std::sin(0.7f * i) * std::cos(0.5f * j) : 0.f);
      mesh.positions.push_back({x, y, z});
      mesh.uvs.push_back({u, v});
    }
  }
  for (int j = 0; j + 1 < n; ++j) {
    for (int i = 0; i + 1 < n; ++i) {
      const uint32_t a = j * n + i, b = a + 1, c = a + n, d = c + 1;
      // a at top-left; rows go downwards (-y), so (a, c, b) is counter-clockwise from +z.
      mesh.faces.push_back({a, c, b});
      mesh.faces.push_back({b, c, d});
    }
  }
  mesh.texture = ImageRgb8(16, 16);
  for (int y = 0; y < 16; ++y) {
    for (int x = 0; x < 16; ++x) {
      uint8_t* p = mesh.texture.At(x, y);
      p[0] = y < 8 ? 220 : 20;
      p[1] = 30;
      p[2] = y < 8 ? 20 : 220;
    }
  }
  return mesh;
}

std::string ReadAll(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

class MeshIoTest : public ::testing::Test {
 protected:
  void SetUp() override {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    dir_ = fs::path(::testing::TempDir()) / (std::string("facecast_mesh_io_") + info->name() + "_" +
                                             std::to_string(static_cast<long>(::getpid())));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override {
    std::error_code ec;
    fs::remove_all(dir_, ec);
  }
  fs::path dir_;
};

TEST_F(MeshIoTest, PlyHeaderAndPayload) {
  const Mesh mesh = MakeGrid(10, 100.f, 5.f);
  const fs::path path = dir_ / "grid.ply";
  ASSERT_TRUE(WritePly(path.string(), mesh).ok());
  const std::string bytes = ReadAll(path);
  const std::string end_marker = "end_header\n";
  const size_t header_end = bytes.find(end_marker);
  ASSERT_NE(header_end, std::string::npos);
  const std::string header = bytes.substr(0, header_end + end_marker.size());

  std::istringstream lines(header);
  std::vector<std::string> header_lines;
  for (std::string line; std::getline(lines, line);) header_lines.push_back(line);
  ASSERT_GE(header_lines.size(), 4u);
  EXPECT_EQ(header_lines[0], "ply");
  EXPECT_EQ(header_lines[1], "format binary_little_endian 1.0");
  auto has = [&](const std::string& l) {
    return std::find(header_lines.begin(), header_lines.end(), l) != header_lines.end();
  };
  EXPECT_TRUE(has("element vertex 100"));
  EXPECT_TRUE(has("element face 162"));
  EXPECT_TRUE(has("property float x"));
  EXPECT_TRUE(has("property float texture_u"));
  EXPECT_TRUE(has("property float texture_v"));
  EXPECT_TRUE(has("property list uchar uint vertex_indices"));
  // No PNG is written for PLY, so no TextureFile comment either.
  EXPECT_EQ(header.find("TextureFile"), std::string::npos);

  ASSERT_EQ(bytes.size(), header.size() + 100 * 5 * 4 + 162 * (1 + 3 * 4));
  // Vertex 11 and face 7 read back exactly (host assumed little-endian, as x86/ARM are).
  float vertex[5];
  std::memcpy(vertex, bytes.data() + header.size() + 11 * 20, sizeof(vertex));
  EXPECT_EQ(vertex[0], mesh.positions[11][0]);
  EXPECT_EQ(vertex[1], mesh.positions[11][1]);
  EXPECT_EQ(vertex[2], mesh.positions[11][2]);
  EXPECT_EQ(vertex[3], mesh.uvs[11][0]);
  EXPECT_EQ(vertex[4], mesh.uvs[11][1]);
  const char* face = bytes.data() + header.size() + 100 * 20 + 7 * 13;
  EXPECT_EQ(static_cast<uint8_t>(face[0]), 3);
  uint32_t indices[3];
  std::memcpy(indices, face + 1, sizeof(indices));
  EXPECT_EQ(indices[0], mesh.faces[7][0]);
  EXPECT_EQ(indices[1], mesh.faces[7][1]);
  EXPECT_EQ(indices[2], mesh.faces[7][2]);

  // Deterministic bytes.
  const fs::path again = dir_ / "again.ply";
  ASSERT_TRUE(WritePly(again.string(), mesh).ok());
  EXPECT_EQ(ReadAll(again), bytes);
}

TEST_F(MeshIoTest, ObjWithMaterialAndTexture) {
  const Mesh mesh = MakeGrid(10, 100.f);
  const fs::path path = dir_ / "grid.obj";
  ASSERT_TRUE(WriteObj(path.string(), mesh).ok());
  ASSERT_TRUE(fs::exists(dir_ / "grid.mtl"));
  ASSERT_TRUE(fs::exists(dir_ / "grid.png"));

  const std::string mtl = ReadAll(dir_ / "grid.mtl");
  EXPECT_NE(mtl.find("newmtl face"), std::string::npos);
  EXPECT_NE(mtl.find("map_Kd grid.png"), std::string::npos);
  auto png = ReadPng((dir_ / "grid.png").string());
  ASSERT_TRUE(png.ok()) << png.status().message();
  EXPECT_EQ(png->width, 16);
  EXPECT_EQ(png->height, 16);
  EXPECT_EQ(png->pixels, mesh.texture.pixels);

  std::istringstream obj(ReadAll(path));
  int v = 0, vt = 0, f = 0;
  bool mtllib = false, usemtl = false;
  std::string first_vt, first_f;
  for (std::string line; std::getline(obj, line);) {
    if (line.rfind("v ", 0) == 0) ++v;
    if (line.rfind("vt ", 0) == 0 && vt++ == 0) first_vt = line;
    if (line.rfind("f ", 0) == 0 && f++ == 0) first_f = line;
    if (line == "mtllib grid.mtl") mtllib = true;
    if (line == "usemtl face") usemtl = true;
  }
  EXPECT_EQ(v, 100);
  EXPECT_EQ(vt, 100);
  EXPECT_EQ(f, 162);
  EXPECT_TRUE(mtllib);
  EXPECT_TRUE(usemtl);
  // Vertex 0 has uv (0, 0) = top-left, which is OBJ's (0, 1); faces are 1-based.
  EXPECT_EQ(first_vt, "vt 0.0000 1.0000");
  EXPECT_EQ(first_f, "f 1/1 11/11 2/2");

  EXPECT_FALSE(WriteObj((dir_ / "grid.txt").string(), mesh).ok());
}

TEST_F(MeshIoTest, WritersRejectBadMeshesAndPaths) {
  Mesh mesh = MakeGrid(3, 10.f);
  mesh.faces.push_back({0, 1, 9});  // only 9 vertices
  const Status ply = WritePly((dir_ / "bad.ply").string(), mesh);
  EXPECT_EQ(ply.code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(WriteObj((dir_ / "bad.obj").string(), mesh).code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(EncodeDraco(mesh, DracoOptions()).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(EncodeDraco(Mesh(), DracoOptions()).status().code(), StatusCode::kInvalidArgument);
  Mesh nan_mesh = MakeGrid(3, 10.f);
  nan_mesh.positions[2][1] = NAN;
  EXPECT_EQ(EncodeDraco(nan_mesh, DracoOptions()).status().code(), StatusCode::kInvalidArgument);

  const Mesh good = MakeGrid(3, 10.f);
  EXPECT_EQ(WritePly((dir_ / "missing" / "x.ply").string(), good).code(), StatusCode::kIoError);
  EXPECT_EQ(WriteDrc((dir_ / "missing" / "x.drc").string(), good, DracoOptions()).code(),
            StatusCode::kIoError);
}

TEST(DracoOptionsTest, Validate) {
  EXPECT_TRUE(DracoOptions().Validate().ok());
  DracoOptions o;
  o.position_bits = 0;
  EXPECT_FALSE(o.Validate().ok());
  o = DracoOptions();
  o.uv_bits = 31;
  EXPECT_FALSE(o.Validate().ok());
  o = DracoOptions();
  o.speed = 11;
  EXPECT_FALSE(o.Validate().ok());
  o.speed = -1;
  EXPECT_FALSE(o.Validate().ok());
  EXPECT_FALSE(EncodeDraco(MakeGrid(3, 10.f), o).ok());
}

// Maps each decoded vertex to the nearest original vertex (brute force; meshes are small).
std::vector<uint32_t> MatchVertices(const Mesh& decoded, const Mesh& original, double* max_error) {
  std::vector<uint32_t> match(decoded.positions.size());
  *max_error = 0;
  for (size_t k = 0; k < decoded.positions.size(); ++k) {
    double best = HUGE_VAL;
    for (size_t m = 0; m < original.positions.size(); ++m) {
      double e = 0;
      for (int c = 0; c < 3; ++c)
        e = std::max(
            e, std::abs(static_cast<double>(decoded.positions[k][c]) - original.positions[m][c]));
      if (e < best) {
        best = e;
        match[k] = static_cast<uint32_t>(m);
      }
    }
    *max_error = std::max(*max_error, best);
  }
  return match;
}

// A face as a canonical rotation (smallest index first), preserving orientation.
std::array<uint32_t, 3> Canonical(std::array<uint32_t, 3> f) {
  while (f[0] > f[1] || f[0] > f[2]) f = {f[1], f[2], f[0]};
  return f;
}

TEST(DracoTest, RoundTripWithinQuantisation) {
  const Mesh mesh = MakeGrid(10, 100.f, 20.f, /*wavy=*/true);
  for (int speed : {0, 5, 10}) {
    DracoOptions options;
    options.speed = speed;
    auto encoded = EncodeDraco(mesh, options);
    ASSERT_TRUE(encoded.ok()) << encoded.status().message();
    EXPECT_LT(encoded->size(), mesh.positions.size() * 20 + mesh.faces.size() * 12);
    auto decoded = DecodeDraco(encoded->data(), encoded->size());
    ASSERT_TRUE(decoded.ok()) << decoded.status().message();
    ASSERT_EQ(decoded->positions.size(), mesh.positions.size());
    ASSERT_EQ(decoded->uvs.size(), mesh.uvs.size());
    ASSERT_EQ(decoded->faces.size(), mesh.faces.size());

    // Draco quantises over the largest bounding-box extent (100 mm) into 2^bits - 1 steps;
    // each value is off by at most half a step (one step allowed for rounding in Draco).
    const double position_step = 100.0 / ((1 << options.position_bits) - 1);
    double max_error = 0;
    const std::vector<uint32_t> match = MatchVertices(*decoded, mesh, &max_error);
    EXPECT_LE(max_error, position_step) << "speed " << speed;
    EXPECT_EQ(std::set<uint32_t>(match.begin(), match.end()).size(), mesh.positions.size());

    const double uv_step = 1.0 / ((1 << options.uv_bits) - 1);
    for (size_t k = 0; k < match.size(); ++k) {
      EXPECT_NEAR(decoded->uvs[k][0], mesh.uvs[match[k]][0], uv_step);
      EXPECT_NEAR(decoded->uvs[k][1], mesh.uvs[match[k]][1], uv_step);
    }
    std::set<std::array<uint32_t, 3>> original_faces, decoded_faces;
    for (const auto& f : mesh.faces) original_faces.insert(Canonical(f));
    for (const auto& f : decoded->faces)
      decoded_faces.insert(Canonical({match[f[0]], match[f[1]], match[f[2]]}));
    EXPECT_EQ(decoded_faces, original_faces) << "speed " << speed;
  }
}

TEST(DracoTest, FewerBitsGiveSmallerFiles) {
  const Mesh mesh = MakeGrid(20, 100.f, 0.f, /*wavy=*/true);
  DracoOptions coarse;
  coarse.position_bits = 8;
  coarse.uv_bits = 6;
  DracoOptions fine;
  fine.position_bits = 20;
  fine.uv_bits = 16;
  auto small = EncodeDraco(mesh, coarse);
  auto large = EncodeDraco(mesh, fine);
  ASSERT_TRUE(small.ok() && large.ok());
  EXPECT_LT(small->size(), large->size());
}

TEST(DracoTest, GarbageAndTruncatedBuffersFailCleanly) {
  EXPECT_FALSE(DecodeDraco(nullptr, 0).ok());
  std::mt19937 rng(1234);
  for (int trial = 0; trial < 200; ++trial) {
    std::vector<uint8_t> garbage(1 + rng() % 512);
    for (auto& b : garbage) b = static_cast<uint8_t>(rng());
    if (trial % 2 == 0 && garbage.size() >= 5) std::memcpy(garbage.data(), "DRACO", 5);
    auto decoded = DecodeDraco(garbage.data(), garbage.size());
    if (!decoded.ok()) {
      EXPECT_EQ(decoded.status().code(), StatusCode::kInvalidData);
    }
  }
  const Mesh mesh = MakeGrid(10, 100.f, 0.f, /*wavy=*/true);
  auto encoded = EncodeDraco(mesh, DracoOptions());
  ASSERT_TRUE(encoded.ok());
  int failures = 0;
  for (size_t size = 0; size < encoded->size(); ++size) {
    auto decoded = DecodeDraco(encoded->data(), size);
    if (!decoded.ok()) {
      ++failures;
      EXPECT_EQ(decoded.status().code(), StatusCode::kInvalidData);
      EXPECT_FALSE(decoded.status().message().empty());
    }
  }
  // Nearly every truncation must be detected; the header alone certainly does not decode.
  EXPECT_GE(failures, static_cast<int>(encoded->size()) / 2);
  EXPECT_FALSE(DecodeDraco(encoded->data(), 8).ok());
  // Flipped bytes must not crash either.
  for (size_t k = 0; k < encoded->size(); ++k) {
    std::vector<uint8_t> corrupt = *encoded;
    corrupt[k] ^= 0x5a;
    auto decoded = DecodeDraco(corrupt.data(), corrupt.size());
    if (decoded.ok()) {
      for (const auto& f : decoded->faces)
        for (uint32_t i : f) EXPECT_LT(i, decoded->positions.size());
    }
  }
}

TEST_F(MeshIoTest, DracoDecoderCliReadsDrc) {
  const char* cli = "/usr/bin/draco_decoder";
  if (!fs::exists(cli)) GTEST_SKIP() << cli << " is not installed (Debian package draco)";
  const Mesh mesh = MakeGrid(10, 100.f, 0.f, /*wavy=*/true);
  const fs::path drc = dir_ / "grid.drc";
  const fs::path ply = dir_ / "from_cli.ply";
  ASSERT_TRUE(WriteDrc(drc.string(), mesh, DracoOptions()).ok());
  const std::string command =
      std::string(cli) + " -i '" + drc.string() + "' -o '" + ply.string() + "' > /dev/null 2>&1";
  ASSERT_EQ(std::system(command.c_str()), 0) << command;
  const std::string out = ReadAll(ply);
  EXPECT_NE(out.find("element vertex 100"), std::string::npos);
  EXPECT_NE(out.find("element face 162"), std::string::npos);
}

// A 100 mm textured quad at z = 0 facing +z: top half red, bottom half blue.
TEST(RenderTest, TexturedQuadFacingCamera) {
  const Mesh quad = MakeGrid(2, 100.f);
  const ImageRgb8 image = RenderMesh(quad, RenderView(), 160, 120);
  ASSERT_EQ(image.width, 160);
  ASSERT_EQ(image.height, 120);
  ASSERT_EQ(image.pixels.size(), 160u * 120 * 3);
  auto is_background = [&](int x, int y) {
    const uint8_t* p = image.At(x, y);
    return p[0] == 64 && p[1] == 64 && p[2] == 64;
  };
  EXPECT_FALSE(is_background(80, 60));
  for (auto [x, y] : {std::pair{0, 0}, {159, 0}, {0, 119}, {159, 119}})
    EXPECT_TRUE(is_background(x, y)) << x << "," << y;
  // v = 0 is the top row of the texture and the top of the quad (largest y).
  const uint8_t* above = image.At(80, 45);
  const uint8_t* below = image.At(80, 75);
  EXPECT_GT(above[0], 2 * above[2]);
  EXPECT_GT(below[2], 2 * below[0]);
  // A front-facing plane under a headlight is brightly lit.
  EXPECT_GT(above[0], 150);
  // The quad spans 100 mm of the ~310 mm visible at 700 mm, i.e. about a third of the height.
  int covered_rows = 0;
  for (int y = 0; y < 120; ++y) covered_rows += !is_background(80, y);
  EXPECT_NEAR(covered_rows, 120 * 100.0 / (2 * 700 * std::tan(12.5 * std::numbers::pi / 180)), 3);
}

TEST(RenderTest, BackFacesAndYaw) {
  const Mesh quad = MakeGrid(2, 100.f);
  RenderView back;
  back.yaw_deg = 180;
  const ImageRgb8 from_behind = RenderMesh(quad, back, 64, 64);
  EXPECT_NE(from_behind.At(32, 32)[0], 64);  // two-sided
  RenderView edge_on;
  edge_on.yaw_deg = 90;
  const ImageRgb8 side = RenderMesh(quad, edge_on, 64, 64);
  int lit = 0;
  for (int y = 0; y < 64; ++y)
    for (int x = 0; x < 64; ++x) lit += side.At(x, y)[0] != 64 || side.At(x, y)[2] != 64;
  EXPECT_LT(lit, 64 * 3);  // a plane seen edge-on covers at most a thin line
}

TEST(RenderTest, NearerSurfaceWins) {
  // A big quad behind (green texel) and a small quad in front (red texel) in one mesh, with
  // the front quad's faces first in one order and last in the other: it must win either way.
  const Mesh back = MakeGrid(2, 200.f, -50.f);
  const Mesh front = MakeGrid(2, 40.f, 50.f);
  TextureMap texture(2, 1);
  texture.At(0, 0)[0] = 250;  // red at u = 0.25
  texture.At(1, 0)[1] = 200;  // green at u = 0.75
  for (bool front_last : {false, true}) {
    Mesh m;
    m.texture = texture;
    for (const Mesh* part : front_last ? std::array{&back, &front} : std::array{&front, &back}) {
      const uint32_t offset = static_cast<uint32_t>(m.positions.size());
      const float u = part == &front ? 0.25f : 0.75f;
      for (const auto& p : part->positions) {
        m.positions.push_back(p);
        m.uvs.push_back({u, 0.5f});
      }
      for (const auto& f : part->faces)
        m.faces.push_back({f[0] + offset, f[1] + offset, f[2] + offset});
    }
    const ImageRgb8 image = RenderMesh(m, RenderView(), 100, 100);
    const uint8_t* centre = image.At(50, 50);
    EXPECT_GT(centre[0], 150) << "front_last " << front_last;
    EXPECT_EQ(centre[1], 0) << "front_last " << front_last;
    const uint8_t* side = image.At(50, 20);  // only the back quad there
    EXPECT_GT(side[1], 100) << "front_last " << front_last;
    EXPECT_EQ(side[0], 0) << "front_last " << front_last;
  }
}

TEST(RenderTest, EmptyMeshGivesBackgroundAndBadSizesGiveEmptyImage) {
  const ImageRgb8 image = RenderMesh(Mesh(), RenderView(), 32, 24);
  ASSERT_EQ(image.pixels.size(), 32u * 24 * 3);
  EXPECT_TRUE(
      std::all_of(image.pixels.begin(), image.pixels.end(), [](uint8_t b) { return b == 64; }));
  EXPECT_TRUE(RenderMesh(MakeGrid(2, 10.f), RenderView(), 0, 10).empty());
  EXPECT_TRUE(RenderMesh(MakeGrid(2, 10.f), RenderView(), 10, -1).empty());
  // Out-of-range indices and non-finite positions are skipped, not dereferenced.
  Mesh bad = MakeGrid(3, 100.f);
  bad.faces.push_back({0, 1, 1000});
  bad.positions[4] = {NAN, 0.f, 0.f};
  const ImageRgb8 rendered = RenderMesh(bad, RenderView(), 32, 32);
  EXPECT_EQ(rendered.pixels.size(), 32u * 32 * 3);
}

TEST(RenderTest, Deterministic) {
  const Mesh mesh = MakeGrid(60, 180.f, 0.f, /*wavy=*/true);
  RenderView view;
  view.yaw_deg = 30;
  view.pitch_deg = 15;
  const ImageRgb8 a = RenderMesh(mesh, view, 200, 160);
  const ImageRgb8 b = RenderMesh(mesh, view, 200, 160);
  EXPECT_EQ(a.pixels, b.pixels);
  EXPECT_GT(std::count_if(a.pixels.begin(), a.pixels.end(), [](uint8_t v) { return v != 64; }),
            1000);
}

}  // namespace
}  // namespace facecast
