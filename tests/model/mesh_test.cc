// Tests of the one mesh type's readers (facecast/model/mesh.h): PLY in its three encodings
// with and without colours, OBJ with and without texture coordinates, and the refusals.
#include "facecast/model/mesh.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>

namespace facecast {
namespace {

// A file in the temporary folder, named per process (test binaries may run side by side).
std::string WriteTemp(const std::string& name, const std::string& text) {
  const std::string path =
      (std::filesystem::temp_directory_path() / (std::to_string(::getpid()) + "_" + name)).string();
  std::ofstream f(path, std::ios::binary | std::ios::trunc);
  f << text;
  return path;
}

template <typename T>
std::string Bytes(const T& value, bool big_endian) {
  std::string bytes(sizeof(T), '\0');
  std::memcpy(bytes.data(), &value, sizeof(T));
  if (big_endian) std::reverse(bytes.begin(), bytes.end());
  return bytes;
}

// A coloured quad (two triangles after fanning) in binary PLY of either byte order.
std::string BinaryQuad(bool big_endian) {
  std::string text = std::string("ply\nformat ") +
                     (big_endian ? "binary_big_endian" : "binary_little_endian") +
                     " 1.0\nelement vertex 4\nproperty float x\nproperty float y\n"
                     "property double z\nproperty uchar red\nproperty uchar green\n"
                     "property uchar blue\nproperty float quality\nelement face 1\n"
                     "property list uchar int vertex_indices\nend_header\n";
  const float xy[4][2] = {{-15, -15}, {15, -15}, {15, 15}, {-15, 15}};
  for (int k = 0; k < 4; ++k) {
    text += Bytes(xy[k][0], big_endian) + Bytes(xy[k][1], big_endian) + Bytes(60.0 + k, big_endian);
    text +=
        std::string{static_cast<char>(10 * k), static_cast<char>(20 * k), static_cast<char>(200)};
    text += Bytes(0.5f, big_endian);
  }
  text += std::string(1, '\4');
  for (int index : {0, 1, 2, 3}) text += Bytes(index, big_endian);
  return text;
}

TEST(ModelMesh, PlyBinaryBothByteOrdersWithColours) {
  for (bool big_endian : {false, true}) {
    const std::string path = WriteTemp("facecast_mesh.ply", BinaryQuad(big_endian));
    Result<TriangleMesh> mesh = LoadPly(path);
    ASSERT_TRUE(mesh.ok()) << mesh.status().message();
    ASSERT_EQ(mesh->vertices.size(), 4u);
    ASSERT_EQ(mesh->faces.size(), 2u);  // the quad is fanned
    EXPECT_EQ(mesh->faces[1], (std::array<uint32_t, 3>{0, 2, 3}));
    EXPECT_FLOAT_EQ(mesh->vertices[2].x(), 15);
    EXPECT_FLOAT_EQ(mesh->vertices[3].z(), 63);
    ASSERT_EQ(mesh->colours.size(), 4u);
    EXPECT_EQ(mesh->colours[3], (std::array<uint8_t, 3>{30, 60, 200}));
    EXPECT_FALSE(mesh->textured());
    EXPECT_TRUE(LoadMesh(path).ok());
    std::filesystem::remove(path);
  }
}

TEST(ModelMesh, PlyAsciiWithoutColours) {
  const std::string path =
      WriteTemp("facecast_ascii.ply",
                "ply\nformat ascii 1.0\ncomment x\nelement vertex 3\nproperty float x\n"
                "property float y\nproperty float z\nelement face 1\n"
                "property list uchar uint vertex_index\nend_header\n0 0 0\n1 0 0\n0 1 2.5\n"
                "3 0 1 2\n");
  Result<TriangleMesh> mesh = LoadPly(path);
  ASSERT_TRUE(mesh.ok()) << mesh.status().message();
  EXPECT_EQ(mesh->faces.size(), 1u);
  EXPECT_TRUE(mesh->colours.empty());
  EXPECT_FLOAT_EQ(mesh->vertices[2].z(), 2.5f);
  std::filesystem::remove(path);
}

TEST(ModelMesh, PlyRefusals) {
  const std::string header =
      "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
      "property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n";
  const struct {
    const char* name;
    std::string text;
    const char* message;
  } cases[] = {
      {"not a PLY", "not a ply", "not a PLY file"},
      {"truncated body", header + "0 0 0\n1 0 0\n", "truncated"},
      {"index out of range", header + "0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n", "out of range"},
      {"negative index", header + "0 0 0\n1 0 0\n0 1 0\n3 0 1 -1\n", "out of range"},
      {"no z",
       "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\n"
       "end_header\n0 0\n",
       "lacks x y z"},
      {"huge count",
       "ply\nformat ascii 1.0\nelement vertex 4000000000\nproperty float x\n"
       "end_header\n",
       "bad element line"},
      {"unknown format", "ply\nformat binary_middle_endian 1.0\nend_header\n", "format"},
      {"non-finite", header + "0 0 nan\n1 0 0\n0 1 0\n3 0 1 2\n", "non-finite"},
      {"no faces",
       "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\n"
       "property float y\nproperty float z\nend_header\n0 0 0\n",
       "no vertices or no faces"},
  };
  for (const auto& c : cases) {
    const std::string path = WriteTemp("facecast_bad.ply", c.text);
    Result<TriangleMesh> mesh = LoadPly(path);
    ASSERT_FALSE(mesh.ok()) << c.name;
    EXPECT_NE(mesh.status().message().find(c.message), std::string::npos)
        << c.name << ": " << mesh.status().message();
    std::filesystem::remove(path);
  }
  EXPECT_FALSE(LoadPly("/nonexistent/facecast.ply").ok());
  EXPECT_EQ(LoadMesh("/tmp/facecast.stl").status().code(), StatusCode::kUnsupported);
}

TEST(ModelMesh, ValidateChecksEveryAttribute) {
  TriangleMesh mesh;
  mesh.vertices = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}};
  mesh.faces = {{0, 1, 2}};
  EXPECT_TRUE(mesh.Validate().ok());
  TriangleMesh bad = mesh;
  bad.colours.resize(2);
  EXPECT_FALSE(bad.Validate().ok());
  bad = mesh;
  bad.confidence.resize(1);
  EXPECT_FALSE(bad.Validate().ok());
  bad = mesh;
  bad.uvs = {{0, 0}};
  bad.uv_faces = {{0, 0, 1}};
  EXPECT_FALSE(bad.Validate().ok());
  bad = mesh;
  bad.faces[0][2] = 3;
  EXPECT_FALSE(bad.Validate().ok());
  mesh.Transform(Eigen::Matrix3d::Identity(), Eigen::Vector3d(1, 2, 3));
  EXPECT_FLOAT_EQ(mesh.vertices[1].x(), 2);
  EXPECT_FLOAT_EQ(mesh.vertices[1].z(), 3);
}

TEST(ModelMesh, ObjReaderGoodFile) {
  // A textured quad (v/vt), a triangle with normals (v/vt/vn, relative indices) and comments.
  const std::string path = WriteTemp("facecast_obj_good.obj",
                                     "# quad\nv -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\n"
                                     "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nvn 0 0 1\n"
                                     "mtllib x.mtl\ng g1\nf 1/1 2/2 3/3 4/4\n"
                                     "v 0 0 5\nvt 0.5 0.5\nf -1/-1/1 1/1/1 2/2/1  # comment\r\n");
  Result<TriangleMesh> mesh = LoadObj(path);
  ASSERT_TRUE(mesh.ok()) << mesh.status().message();
  ASSERT_EQ(mesh->vertices.size(), 5u);
  ASSERT_EQ(mesh->faces.size(), 3u);  // the quad is fanned into two
  ASSERT_TRUE(mesh->textured());
  ASSERT_EQ(mesh->uv_faces.size(), 3u);
  EXPECT_EQ(mesh->faces[0], (std::array<uint32_t, 3>{0, 1, 2}));
  EXPECT_EQ(mesh->faces[1], (std::array<uint32_t, 3>{0, 2, 3}));
  EXPECT_EQ(mesh->faces[2], (std::array<uint32_t, 3>{4, 0, 1}));
  EXPECT_EQ(mesh->uv_faces[2], (std::array<uint32_t, 3>{4, 0, 1}));
  EXPECT_DOUBLE_EQ(mesh->vertices[4].z(), 5);
  EXPECT_DOUBLE_EQ(mesh->uvs[2].x(), 1);
  EXPECT_DOUBLE_EQ(mesh->uvs[2].y(), 1);
  // Untextured faces (v and v//vn) give an untextured mesh.
  const std::string plain =
      WriteTemp("facecast_obj_plain.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1//1 2//1 3//1\n");
  Result<TriangleMesh> untextured = LoadObj(plain);
  ASSERT_TRUE(untextured.ok()) << untextured.status().message();
  EXPECT_FALSE(untextured->textured());
  EXPECT_EQ(untextured->faces.size(), 1u);
  std::filesystem::remove(path);
  std::filesystem::remove(plain);
}

TEST(ModelMesh, ObjReaderRejectsBadFiles) {
  const std::string head = "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\n";
  const struct {
    const char* name;
    std::string text;
    const char* message;  // part of the expected error
  } cases[] = {
      {"truncated vertex", "v 0 0 0\nv 1 0\n", ":2: bad vertex"},
      {"truncated face", head + "f 1/1 2/2 3/", "bad texture index"},
      {"two corners", head + "f 1 2\n", "fewer than 3 corners"},
      {"bad vertex index", head + "f 1 2 9\n", "vertex index 9 out of range"},
      {"zero index", head + "f 0 1 2\n", "out of range"},
      {"bad texture index", head + "f 1/1 2/2 3/7\n", "texture index 7 out of range"},
      {"relative index too far back", head + "f -4 -1 -2\n", "out of range"},
      {"mixed corners", head + "f 1/1 2 3/3\n", "mixes corners"},
      {"mixed faces", head + "f 1/1 2/2 3/3\nf 1 2 3\n", "some faces have texture"},
      {"garbage number", "v 0 0 x\n", "bad vertex"},
      {"no faces", "v 0 0 0\n", "no vertices or no faces"},
      {"empty", "", "no vertices or no faces"},
  };
  for (const auto& c : cases) {
    const std::string path = WriteTemp("facecast_obj_bad.obj", c.text);
    Result<TriangleMesh> mesh = LoadObj(path);
    ASSERT_FALSE(mesh.ok()) << c.name;
    EXPECT_NE(mesh.status().message().find(c.message), std::string::npos)
        << c.name << ": " << mesh.status().message();
    std::filesystem::remove(path);
  }
  EXPECT_FALSE(LoadObj("/nonexistent/facecast.obj").ok());
}

}  // namespace
}  // namespace facecast
