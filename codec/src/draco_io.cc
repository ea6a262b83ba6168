// Draco (.drc) export and import of meshes: positions (float3) and texture coordinates
// (float2) per vertex, quantised by DracoOptions. Every draco::Status becomes a facecast
// Status and no exception leaves these functions.
#include <cerrno>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <exception>
#include <memory>
#include <new>
#include <string>
#include <tuple>
#include <utility>
#include <vector>

#include "draco/attributes/geometry_attribute.h"
#include "draco/attributes/point_attribute.h"
#include "draco/compression/decode.h"
#include "draco/compression/encode.h"
#include "draco/core/decoder_buffer.h"
#include "draco/core/encoder_buffer.h"
#include "draco/mesh/mesh.h"
#include "facecast/codec/mesh.h"
#include "facecast/model/file_io.h"

namespace facecast {
namespace {

Status CheckMeshForDraco(const Mesh& mesh) {
  // Draco's mesh encoders need at least one non-degenerate triangle.
  if (mesh.faces.empty()) return InvalidArgument("Draco cannot encode a mesh without faces");
  // Draco indexes points and faces with uint32 and reserves the largest value as invalid.
  if (mesh.positions.size() >= UINT32_MAX || mesh.faces.size() >= UINT32_MAX / 3)
    return InvalidArgument("mesh is too large for Draco");
  for (const auto& p : mesh.positions) {
    if (!std::isfinite(p[0]) || !std::isfinite(p[1]) || !std::isfinite(p[2]))
      return InvalidArgument("mesh has a non-finite position");
  }
  for (const auto& uv : mesh.uvs) {
    if (!std::isfinite(uv[0]) || !std::isfinite(uv[1]))
      return InvalidArgument("mesh has a non-finite texture coordinate");
  }
  return mesh.Validate();
}

// Adds a per-vertex float attribute with `components` components from `values` (contiguous
// arrays of floats, one per point) and identity point-to-value mapping.
template <typename Array>
Status AddFloatAttribute(draco::Mesh* out, draco::GeometryAttribute::Type type,
                         const std::vector<Array>& values) {
  constexpr int kComponents = static_cast<int>(std::tuple_size_v<Array>);
  draco::GeometryAttribute attribute;
  attribute.Init(type, nullptr, kComponents, draco::DT_FLOAT32, false, sizeof(float) * kComponents,
                 0);
  const int id = out->AddAttribute(attribute, true, static_cast<uint32_t>(values.size()));
  if (id < 0) return Internal("Draco refused to add a mesh attribute");
  draco::PointAttribute* added = out->attribute(id);
  if (!values.empty())
    added->buffer()->Write(0, values.data(), values.size() * sizeof(float) * kComponents);
  return Status::Ok();
}

Result<std::vector<uint8_t>> EncodeDracoUnchecked(const Mesh& mesh, const DracoOptions& options) {
  draco::Mesh dm;
  dm.set_num_points(static_cast<uint32_t>(mesh.positions.size()));
  dm.SetNumFaces(mesh.faces.size());
  for (size_t f = 0; f < mesh.faces.size(); ++f) {
    const auto& face = mesh.faces[f];
    draco::Mesh::Face df;
    for (int c = 0; c < 3; ++c) df[c] = draco::PointIndex(face[c]);
    dm.SetFace(draco::FaceIndex(static_cast<uint32_t>(f)), df);
  }
  FACECAST_RETURN_IF_ERROR(
      AddFloatAttribute(&dm, draco::GeometryAttribute::POSITION, mesh.positions));
  if (!mesh.uvs.empty())
    FACECAST_RETURN_IF_ERROR(AddFloatAttribute(&dm, draco::GeometryAttribute::TEX_COORD, mesh.uvs));

  draco::Encoder encoder;
  encoder.SetAttributeQuantization(draco::GeometryAttribute::POSITION, options.position_bits);
  encoder.SetAttributeQuantization(draco::GeometryAttribute::TEX_COORD, options.uv_bits);
  encoder.SetSpeedOptions(options.speed, options.speed);
  draco::EncoderBuffer buffer;
  const draco::Status status = encoder.EncodeMeshToBuffer(dm, &buffer);
  if (!status.ok()) return Internal("Draco encoding failed: " + status.error_msg_string());
  const auto* begin = reinterpret_cast<const uint8_t*>(buffer.data());
  return std::vector<uint8_t>(begin, begin + buffer.size());
}

Result<Mesh> DecodeDracoUnchecked(const uint8_t* data, size_t size) {
  draco::DecoderBuffer buffer;
  buffer.Init(reinterpret_cast<const char*>(data), size);
  draco::Decoder decoder;
  auto decoded = decoder.DecodeMeshFromBuffer(&buffer);
  if (!decoded.ok())
    return InvalidData("Draco decoding failed: " + decoded.status().error_msg_string());
  const std::unique_ptr<draco::Mesh> dm = std::move(decoded).value();
  if (dm == nullptr) return InvalidData("Draco decoding returned no mesh");

  const draco::PointAttribute* position = dm->GetNamedAttribute(draco::GeometryAttribute::POSITION);
  if (position == nullptr) return InvalidData("Draco mesh has no POSITION attribute");
  if (position->num_components() < 3)
    return InvalidData("Draco POSITION attribute has fewer than 3 components");
  const draco::PointAttribute* tex = dm->GetNamedAttribute(draco::GeometryAttribute::TEX_COORD);
  if (tex != nullptr && tex->num_components() < 2)
    return InvalidData("Draco TEX_COORD attribute has fewer than 2 components");

  Mesh mesh;
  const uint32_t num_points = dm->num_points();
  mesh.positions.resize(num_points);
  if (tex != nullptr) mesh.uvs.resize(num_points);
  for (uint32_t p = 0; p < num_points; ++p) {
    const draco::PointIndex point(p);
    const draco::AttributeValueIndex pos_index = position->mapped_index(point);
    if (pos_index.value() >= position->size() ||
        !position->ConvertValue<float>(pos_index, 3, mesh.positions[p].data()))
      return InvalidData("Draco mesh has an invalid position for point " + std::to_string(p));
    if (tex != nullptr) {
      const draco::AttributeValueIndex tex_index = tex->mapped_index(point);
      if (tex_index.value() >= tex->size() ||
          !tex->ConvertValue<float>(tex_index, 2, mesh.uvs[p].data()))
        return InvalidData("Draco mesh has an invalid texture coordinate for point " +
                           std::to_string(p));
    }
  }
  const uint32_t num_faces = dm->num_faces();
  mesh.faces.resize(num_faces);
  for (uint32_t f = 0; f < num_faces; ++f) {
    const draco::Mesh::Face& face = dm->face(draco::FaceIndex(f));
    for (int c = 0; c < 3; ++c) {
      const uint32_t index = face[c].value();
      if (index >= num_points)
        return InvalidData("Draco face " + std::to_string(f) + " refers to point " +
                           std::to_string(index) + " of " + std::to_string(num_points));
      mesh.faces[f][c] = index;
    }
  }
  return mesh;
}

}  // namespace

Status DracoOptions::Validate() const {
  if (position_bits < 1 || position_bits > 30)
    return InvalidArgument("Draco position_bits " + std::to_string(position_bits) +
                           " outside [1, 30]");
  if (uv_bits < 1 || uv_bits > 30)
    return InvalidArgument("Draco uv_bits " + std::to_string(uv_bits) + " outside [1, 30]");
  if (speed < 0 || speed > 10)
    return InvalidArgument("Draco speed " + std::to_string(speed) + " outside [0, 10]");
  return Status::Ok();
}

Result<std::vector<uint8_t>> EncodeDraco(const Mesh& mesh, const DracoOptions& options) {
  FACECAST_RETURN_IF_ERROR(options.Validate());
  FACECAST_RETURN_IF_ERROR(CheckMeshForDraco(mesh).WithContext("cannot encode Draco mesh"));
  try {
    return EncodeDracoUnchecked(mesh, options);
  } catch (const std::bad_alloc&) {
    return ResourceExhausted("out of memory while encoding a Draco mesh");
  } catch (const std::exception& e) {
    return Internal(std::string("Draco encoding failed: ") + e.what());
  } catch (...) {
    return Internal("Draco encoding failed with an unknown exception");
  }
}

Status WriteDrc(const std::string& path, const Mesh& mesh, const DracoOptions& options) {
  auto encoded = EncodeDraco(mesh, options);
  if (!encoded.ok()) return encoded.status().WithContext("cannot write " + path);
  return WriteFileBytes(path, encoded->data(), encoded->size());
}

Result<Mesh> DecodeDraco(const uint8_t* data, size_t size) {
  if (data == nullptr || size == 0) return InvalidData("empty Draco buffer");
  try {
    return DecodeDracoUnchecked(data, size);
  } catch (const std::bad_alloc&) {
    return InvalidData("Draco buffer asks for more memory than is available");
  } catch (const std::exception& e) {
    return InvalidData(std::string("Draco decoding failed: ") + e.what());
  } catch (...) {
    return InvalidData("Draco decoding failed with an unknown exception");
  }
}

}  // namespace facecast
