#include "facecast/codec/sequence.h"

#include <google/protobuf/text_format.h>

#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <memory>
#include <sstream>

#include "facecast/codec/frame_header.h"
#include "facecast/model/image_io.h"
#include "facecast/model/proto_geometry.h"
#include "facecast/proto/sequence.pb.h"

namespace facecast {
namespace {

constexpr const char* kManifestName = "sequence.txt";
constexpr size_t kMaxManifestBytes = 64u << 20;
constexpr int kMaxFrames = 1000000;

std::string FrameFile(const char* prefix, int index, const char* extension) {
  char name[64];
  std::snprintf(name, sizeof(name), "%s_%06d.%s", prefix, index, extension);
  return name;
}

}  // namespace

Result<SequenceWriter> SequenceWriter::Create(const std::string& folder, const SequenceInfo& info) {
  FACECAST_RETURN_IF_ERROR(info.map.Validate());
  std::error_code error;
  if (std::filesystem::exists(folder + "/" + kManifestName, error))
    return InvalidArgument(folder + " already holds a sequence; choose a new folder");
  std::filesystem::create_directories(folder, error);
  if (error) return IoError("cannot create folder " + folder + ": " + error.message());
  SequenceWriter writer;
  writer.folder_ = folder;
  writer.info_ = info;
  return writer;
}

Status SequenceWriter::Append(const EllipsoidFrame& frame, const DisplacementMap* ground_truth) {
  proto::SequenceFrame entry;
  *entry.mutable_header() = MakeFrameHeader(frame, true);
  entry.set_displacement_png(FrameFile("displacement", frames_, "png"));
  entry.set_texture_png(FrameFile("texture", frames_, "png"));
  FACECAST_RETURN_IF_ERROR(WritePng(folder_ + "/" + entry.displacement_png(), frame.displacement));
  FACECAST_RETURN_IF_ERROR(WritePng(folder_ + "/" + entry.texture_png(), frame.texture));
  if (ground_truth) {
    entry.set_ground_truth_pfm(FrameFile("truth", frames_, "pfm"));
    std::vector<float> values(ground_truth->distance_mm.size());
    for (size_t k = 0; k < values.size(); ++k)
      values[k] = ground_truth->mask[k] ? static_cast<float>(ground_truth->distance_mm[k]) : 0.f;
    FACECAST_RETURN_IF_ERROR(WritePfm(folder_ + "/" + entry.ground_truth_pfm(), ground_truth->width,
                                      ground_truth->height, values));
  }
  std::string text;
  google::protobuf::TextFormat::PrintToString(entry, &text);
  manifest_frames_ += "frames {\n" + text + "}\n";
  ++frames_;
  return Status::Ok();
}

Status SequenceWriter::Finish() {
  proto::SequenceManifest manifest;
  manifest.set_format_version(proto::FORMAT_VERSION_CURRENT);
  ToProto(info_.map, manifest.mutable_map());
  manifest.mutable_quantisation()->set_packing(proto::DISPLACEMENT_PACKING_RGB24);
  manifest.mutable_quantisation()->set_range_mm(info_.range_mm);
  manifest.set_texture_width(static_cast<uint32_t>(info_.texture_width));
  manifest.set_texture_height(static_cast<uint32_t>(info_.texture_height));
  manifest.mutable_frame_rate()->set_num(info_.frame_rate_num);
  manifest.mutable_frame_rate()->set_den(info_.frame_rate_den);
  manifest.set_source(info_.source);
  std::string text;
  google::protobuf::TextFormat::PrintToString(manifest, &text);
  const std::string path = folder_ + "/" + kManifestName;
  const std::string temporary = path + ".tmp";
  {
    std::ofstream out(temporary, std::ios::binary);
    out << text << manifest_frames_;
    if (!out) return IoError("cannot write " + temporary);
  }
  std::error_code error;
  std::filesystem::rename(temporary, path, error);
  if (error) return IoError("cannot rename " + temporary + ": " + error.message());
  return Status::Ok();
}

Result<SequenceReader> SequenceReader::Open(const std::string& folder) {
  const std::string path = folder + "/" + kManifestName;
  std::error_code error;
  const auto size = std::filesystem::file_size(path, error);
  if (error) return IoError("not a sequence folder (no readable " + path + ")");
  if (size > kMaxManifestBytes) return InvalidData(path + " is larger than 64 MiB");
  std::ifstream in(path, std::ios::binary);
  std::stringstream text;
  text << in.rdbuf();
  proto::SequenceManifest manifest;
  if (!google::protobuf::TextFormat::ParseFromString(text.str(), &manifest))
    return InvalidData(path + ": malformed manifest");
  if (manifest.format_version() != proto::FORMAT_VERSION_CURRENT)
    return Unsupported(path + ": unsupported sequence format version " +
                       std::to_string(manifest.format_version()));
  Result<MapGeometry> map = FromProto(manifest.map());
  if (!map.ok()) return map.status().WithContext(path);
  SequenceReader reader;
  reader.folder_ = folder;
  reader.info_.map = *map;
  reader.info_.range_mm = manifest.quantisation().range_mm();
  FACECAST_RETURN_IF_ERROR(DisplacementQuantiser(reader.info_.range_mm).Validate());
  if (manifest.texture_width() < 2 || manifest.texture_height() < 2 ||
      manifest.texture_width() > MapGeometry::kMaxDimension ||
      manifest.texture_height() > MapGeometry::kMaxDimension)
    return InvalidData(path + ": texture size outside limits");
  reader.info_.texture_width = static_cast<int>(manifest.texture_width());
  reader.info_.texture_height = static_cast<int>(manifest.texture_height());
  reader.info_.frame_rate_num = manifest.frame_rate().num();
  reader.info_.frame_rate_den = manifest.frame_rate().den();
  if (reader.info_.frame_rate_num <= 0 || reader.info_.frame_rate_den <= 0)
    return InvalidData(path + ": frame rate must be positive");
  reader.info_.source = manifest.source();
  if (manifest.frames_size() > kMaxFrames) return InvalidData(path + ": too many frames");
  for (const proto::SequenceFrame& entry : manifest.frames()) {
    FrameEntry frame;
    Status status = ApplyFrameHeader(entry.header(), &frame.meta);
    if (!status.ok()) return status.WithContext(path);
    for (const std::string* name :
         {&entry.displacement_png(), &entry.texture_png(), &entry.ground_truth_pfm()})
      if (name->find('/') != std::string::npos || name->find("..") != std::string::npos)
        return InvalidData(path + ": frame file names must be plain names in the folder");
    frame.displacement_file = entry.displacement_png();
    frame.texture_file = entry.texture_png();
    frame.ground_truth_file = entry.ground_truth_pfm();
    reader.frames_.push_back(std::move(frame));
  }
  return reader;
}

Result<EllipsoidFrame> SequenceReader::ReadFrame(int index) const {
  if (index < 0 || index >= frame_count()) return InvalidArgument("frame index out of range");
  const FrameEntry& entry = frames_[static_cast<size_t>(index)];
  EllipsoidFrame frame = entry.meta;
  Result<ImageRgb8> displacement = ReadPng(folder_ + "/" + entry.displacement_file);
  if (!displacement.ok()) return displacement.status();
  Result<ImageRgb8> texture = ReadPng(folder_ + "/" + entry.texture_file);
  if (!texture.ok()) return texture.status();
  if (displacement->width != info_.map.width || displacement->height != info_.map.height)
    return InvalidData(entry.displacement_file + ": size does not match the manifest map");
  if (texture->width != info_.texture_width || texture->height != info_.texture_height)
    return InvalidData(entry.texture_file + ": size does not match the manifest texture");
  frame.displacement = std::move(*displacement);
  frame.texture = std::move(*texture);
  return frame;
}

Result<DisplacementMap> SequenceReader::ReadGroundTruth(int index) const {
  if (index < 0 || index >= frame_count()) return InvalidArgument("frame index out of range");
  const FrameEntry& entry = frames_[static_cast<size_t>(index)];
  if (entry.ground_truth_file.empty()) return InvalidArgument("sequence has no ground truth");
  int w = 0, h = 0;
  Result<std::vector<float>> values = ReadPfm(folder_ + "/" + entry.ground_truth_file, &w, &h);
  if (!values.ok()) return values.status();
  if (w != info_.map.width || h != info_.map.height)
    return InvalidData(entry.ground_truth_file + ": size does not match the manifest map");
  DisplacementMap map(w, h);
  for (size_t k = 0; k < values->size(); ++k) {
    map.distance_mm[k] = (*values)[k];
    map.mask[k] = (*values)[k] > 0;
  }
  return map;
}

}  // namespace facecast
