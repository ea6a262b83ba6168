// libFuzzer target: an archive in memory -> ArchiveReader -> FrameDecoder -> meshes.
// Whatever the bytes, this must neither crash nor hang nor allocate without bound.
#include <cstddef>
#include <cstdint>
#include <memory>

#include "facecast/codec/archive.h"
#include "facecast/codec/decoder.h"
#include "facecast/codec/mesh.h"
#include "facecast/codec/options.h"
#include "facecast/model/proto_geometry.h"

namespace {
constexpr int kMaxFrames = 48;  // frames read per input
constexpr int kMaxMeshes = 3;   // frames triangulated per input
}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace facecast;
  ArchiveReaderOptions options;
  options.max_packet_bytes = 8 << 20;
  Result<std::unique_ptr<ArchiveReader>> opened = ArchiveReader::OpenMemory(data, size, options);
  if (!opened.ok()) return 0;
  ArchiveReader& reader = **opened;
  const proto::StreamHeader& header = reader.header();
  // The reader only hands out validated headers.
  if (!ValidateStreamHeader(header).ok()) __builtin_trap();
  Result<std::unique_ptr<FrameDecoder>> decoder = FrameDecoder::Create(header);
  Result<MapGeometry> geometry = FromProto(header.map());
  DisplacementQuantiser quantiser(header.quantisation().range_mm());
  if (!quantiser.Validate().ok()) quantiser = DisplacementQuantiser();
  TriangulationOptions mesh_options;
  mesh_options.max_edge_mm = header.mesh().max_edge_mm();
  if (!mesh_options.Validate().ok()) mesh_options = TriangulationOptions();

  int meshes = 0;
  auto consume = [&](const EncodedFrame& frame) {
    if (!decoder.ok()) return;
    (void)(*decoder)->SendFrame(frame);
    for (int guard = 0; guard < 32; ++guard) {
      EllipsoidFrame out;
      if (!(*decoder)->ReceiveFrame(&out).ok()) break;
      if (meshes < kMaxMeshes && geometry.ok()) {
        ++meshes;
        Result<Mesh> mesh = TriangulateFrame(out, geometry.value(), quantiser, mesh_options);
        if (mesh.ok() && mesh->positions.size() > out.displacement.pixels.size() / 3)
          __builtin_trap();  // more vertices than pixels
      }
    }
  };
  int frames = 0;
  for (; frames < kMaxFrames; ++frames) {
    EncodedFrame frame;
    if (!reader.Read(&frame).ok()) break;
    consume(frame);
  }
  (void)reader.displacement_stats();
  (void)reader.texture_stats();
  (void)reader.duration_seconds();
  // Seeking back and reading again must also be safe.
  if (frames > 0 && reader.Seek(frames / 2).ok()) {
    EncodedFrame frame;
    if (reader.Read(&frame).ok()) consume(frame);
  }
  return 0;
}
