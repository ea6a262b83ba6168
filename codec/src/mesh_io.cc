// Mesh file writers: binary little-endian PLY and Wavefront OBJ with its MTL and PNG texture.
// Both produce deterministic bytes (locale-independent number formatting, no timestamps) and
// write each file with one buffered write.
#include <bit>
#include <cerrno>
#include <charconv>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <string>
#include <system_error>

#include "facecast/codec/mesh.h"
#include "facecast/codec/sequence.h"
#include "facecast/model/file_io.h"

namespace facecast {
namespace {

// Writes `bytes` to `path` in one call, replacing any existing file.
Status WriteWholeFile(const std::string& path, const std::string& bytes) {
  return WriteFileBytes(path, bytes.data(), bytes.size());
}

void AppendU32Le(std::string* out, uint32_t value) {
  if constexpr (std::endian::native == std::endian::big) {
    value = ((value & 0xffu) << 24) | ((value & 0xff00u) << 8) | ((value >> 8) & 0xff00u) |
            (value >> 24);
  }
  char bytes[4];
  std::memcpy(bytes, &value, 4);
  out->append(bytes, 4);
}

void AppendF32Le(std::string* out, float value) {
  AppendU32Le(out, std::bit_cast<uint32_t>(value));
}

// Appends `value` as "%.4f" would print it in the C locale (std::to_chars is exact and
// locale-independent, and much faster than snprintf).
void AppendFixed4(std::string* out, float value) {
  char buffer[64];
  const auto [end, ec] =
      std::to_chars(buffer, buffer + sizeof(buffer), value, std::chars_format::fixed, 4);
  if (ec != std::errc()) {  // only for absurd magnitudes; fall back to scientific
    const auto [end2, ec2] = std::to_chars(buffer, buffer + sizeof(buffer), value);
    if (ec2 != std::errc()) {
      out->append("0");
      return;
    }
    out->append(buffer, end2);
    return;
  }
  out->append(buffer, end);
}

void AppendUint(std::string* out, uint64_t value) {
  char buffer[24];
  const auto [end, ec] = std::to_chars(buffer, buffer + sizeof(buffer), value);
  (void)ec;  // 24 characters always suffice for a 64-bit value
  out->append(buffer, end);
}

}  // namespace

Status Mesh::Validate() const {
  if (!uvs.empty() && uvs.size() != positions.size())
    return InvalidArgument("mesh has " + std::to_string(uvs.size()) + " uvs for " +
                           std::to_string(positions.size()) + " positions");
  if (positions.size() > UINT32_MAX)
    return InvalidArgument("mesh has more than 2^32 - 1 positions");
  const uint64_t n = positions.size();
  for (size_t f = 0; f < faces.size(); ++f) {
    for (uint32_t index : faces[f]) {
      if (index >= n)
        return InvalidArgument("face " + std::to_string(f) + " refers to vertex " +
                               std::to_string(index) + " of " + std::to_string(n));
    }
  }
  return Status::Ok();
}

Result<std::string> EncodePly(const Mesh& mesh) {
  FACECAST_RETURN_IF_ERROR(mesh.Validate());
  std::string header =
      "ply\n"
      "format binary_little_endian 1.0\n"
      "comment facecast mesh, positions in mm, uv with v = 0 at the top of the texture\n";
  header += "element vertex " + std::to_string(mesh.positions.size()) + "\n";
  header +=
      "property float x\n"
      "property float y\n"
      "property float z\n"
      "property float texture_u\n"
      "property float texture_v\n";
  header += "element face " + std::to_string(mesh.faces.size()) + "\n";
  header +=
      "property list uchar uint vertex_indices\n"
      "end_header\n";

  std::string bytes;
  bytes.reserve(header.size() + mesh.positions.size() * 20 + mesh.faces.size() * 13);
  bytes += header;
  const bool has_uv = !mesh.uvs.empty();
  for (size_t k = 0; k < mesh.positions.size(); ++k) {
    const auto& p = mesh.positions[k];
    AppendF32Le(&bytes, p[0]);
    AppendF32Le(&bytes, p[1]);
    AppendF32Le(&bytes, p[2]);
    AppendF32Le(&bytes, has_uv ? mesh.uvs[k][0] : 0.f);
    AppendF32Le(&bytes, has_uv ? mesh.uvs[k][1] : 0.f);
  }
  for (const auto& face : mesh.faces) {
    bytes.push_back(3);
    AppendU32Le(&bytes, face[0]);
    AppendU32Le(&bytes, face[1]);
    AppendU32Le(&bytes, face[2]);
  }
  return bytes;
}

Status WritePly(const std::string& path, const Mesh& mesh) {
  Result<std::string> bytes = EncodePly(mesh);
  if (!bytes.ok()) return bytes.status().WithContext("cannot write PLY " + path);
  return WriteWholeFile(path, *bytes);
}

Status WriteObj(const std::string& path, const Mesh& mesh) {
  const std::filesystem::path obj_path(path);
  if (obj_path.extension() != ".obj" || obj_path.stem().empty())
    return InvalidArgument("OBJ path " + path + " does not end in <name>.obj");
  FACECAST_RETURN_IF_ERROR(mesh.Validate().WithContext("cannot write OBJ " + path));

  std::filesystem::path mtl_path = obj_path;
  mtl_path.replace_extension(".mtl");
  std::filesystem::path png_path = obj_path;
  png_path.replace_extension(".png");
  const std::string mtl_name = mtl_path.filename().string();
  const std::string png_name = png_path.filename().string();
  const bool has_texture = !mesh.texture.empty();

  // The material: a white diffuse surface modulated by the texture when there is one.
  std::string mtl =
      "# facecast mesh material\n"
      "newmtl face\n"
      "Ka 1.0000 1.0000 1.0000\n"
      "Kd 1.0000 1.0000 1.0000\n"
      "Ks 0.0000 0.0000 0.0000\n"
      "illum 1\n";
  if (has_texture) mtl += "map_Kd " + png_name + "\n";

  const bool has_uv = !mesh.uvs.empty();
  std::string obj;
  // About 30 bytes per v line, 15 per vt line and 30 per f line.
  obj.reserve(256 + mesh.positions.size() * 48 + mesh.faces.size() * 36);
  obj += "# facecast mesh, positions in mm\n";
  obj += "mtllib " + mtl_name + "\n";
  for (const auto& p : mesh.positions) {
    obj += "v ";
    AppendFixed4(&obj, p[0]);
    obj += ' ';
    AppendFixed4(&obj, p[1]);
    obj += ' ';
    AppendFixed4(&obj, p[2]);
    obj += '\n';
  }
  if (has_uv) {
    for (const auto& uv : mesh.uvs) {
      obj += "vt ";
      AppendFixed4(&obj, uv[0]);
      obj += ' ';
      AppendFixed4(&obj, 1.0f - uv[1]);  // OBJ's v points up, the mesh's v = 0 is the top row
      obj += '\n';
    }
  }
  obj += "usemtl face\n";
  for (const auto& face : mesh.faces) {
    obj += 'f';
    for (uint32_t index : face) {
      obj += ' ';
      AppendUint(&obj, uint64_t{index} + 1);
      if (has_uv) {
        obj += '/';
        AppendUint(&obj, uint64_t{index} + 1);
      }
    }
    obj += '\n';
  }

  FACECAST_RETURN_IF_ERROR(WriteWholeFile(mtl_path.string(), mtl));
  if (has_texture) FACECAST_RETURN_IF_ERROR(WritePng(png_path.string(), mesh.texture));
  return WriteWholeFile(path, obj);
}

}  // namespace facecast
