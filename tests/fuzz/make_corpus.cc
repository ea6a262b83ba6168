// Writes the fuzz seed corpus: tiny archives (16x16 map, 32x32 texture, 2-3 frames) with
// truncated variants into OUT/archive/, and framed live-stream messages into OUT/framing/
// (first byte = chunk-size selector of fuzz_framing.cc). Usage:
//   facecast_make_corpus tests/fuzz/corpus
// Archive bytes are not bit-reproducible (the Matroska muxer writes random UIDs and a date);
// their content (headers and packets) is.
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <memory>
#include <string>
#include <vector>

#include "facecast/capture/procedural_head.h"
#include "facecast/codec/archive.h"
#include "facecast/codec/encoder.h"
#include "facecast/codec/framing.h"

namespace {

using namespace facecast;
namespace fs = std::filesystem;

bool Fail(const std::string& what, const Status& status) {
  std::fprintf(stderr, "%s: %s\n", what.c_str(), status.message().c_str());
  return false;
}

void WriteFile(const fs::path& path, const std::vector<uint8_t>& bytes) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(reinterpret_cast<const char*>(bytes.data()), static_cast<std::streamsize>(bytes.size()));
  std::printf("%s (%zu bytes)\n", path.c_str(), bytes.size());
}
std::vector<uint8_t> ReadFile(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

struct Stream {
  proto::StreamHeader header;
  std::vector<EncodedFrame> frames;
};

bool EncodeStream(VideoCodec displacement, VideoCodec texture, int map, int tex, int count,
                  int gop, Stream* out) {
  ProceduralHeadOptions head;
  head.map.width = head.map.height = map;
  head.texture_width = head.texture_height = tex;
  StreamParams params;
  params.map = head.map;
  params.texture_width = params.texture_height = tex;
  EncoderOptions options;
  options.displacement_codec = displacement;
  options.texture_codec = texture;
  options.gop_size = gop;
  Result<std::unique_ptr<FrameEncoder>> encoder = FrameEncoder::Create(params, options);
  if (!encoder.ok()) return Fail("encoder", encoder.status());
  const ProceduralHead generator(head);
  auto drain = [&] {
    EncodedFrame frame;
    while ((*encoder)->ReceiveFrame(&frame).ok()) out->frames.push_back(std::move(frame));
  };
  for (int k = 0; k < count; ++k) {
    const EllipsoidFrame frame = generator.Frame(static_cast<uint32_t>(k));
    if (Status s = (*encoder)->SendFrame(&frame); !s.ok()) return Fail("encode", s);
    drain();
  }
  if (Status s = (*encoder)->SendFrame(nullptr); !s.ok()) return Fail("flush", s);
  drain();
  out->header = (*encoder)->header();
  return static_cast<int>(out->frames.size()) == count;
}

// Writes an archive; with `close` false the bytes are taken while the writer is still open.
bool WriteArchive(const fs::path& path, const Stream& stream, bool close) {
  const fs::path temporary = path.string() + ".tmp";
  Result<std::unique_ptr<ArchiveWriter>> writer = ArchiveWriter::Open(temporary.string(), stream.header);
  if (!writer.ok()) return Fail("archive", writer.status());
  for (const EncodedFrame& frame : stream.frames)
    if (Status s = (*writer)->Write(frame); !s.ok()) return Fail("write", s);
  if (close) {
    if (Status s = (*writer)->Close(); !s.ok()) return Fail("close", s);
  }
  WriteFile(path, ReadFile(temporary));
  writer->reset();
  fs::remove(temporary);
  return true;
}

void Append(std::vector<uint8_t>* bytes, const proto::Envelope& envelope) {
  const std::vector<uint8_t> framed = FrameMessage(envelope);
  bytes->insert(bytes->end(), framed.begin(), framed.end());
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: %s OUT_DIR (e.g. tests/fuzz/corpus)\n", argv[0]);
    return 2;
  }
  const fs::path out = argv[1];
  fs::create_directories(out / "archive");
  fs::create_directories(out / "framing");

  Stream h264, ffv1, mixed;
  if (!EncodeStream(VideoCodec::kH264Rgb, VideoCodec::kH264Rgb, 16, 32, 3, 2, &h264) ||
      !EncodeStream(VideoCodec::kFfv1, VideoCodec::kFfv1, 16, 32, 2, 1, &ffv1) ||
      !EncodeStream(VideoCodec::kFfv1, VideoCodec::kHevc, 16, 32, 2, 2, &mixed))
    return 1;
  const fs::path archive = out / "archive";
  if (!WriteArchive(archive / "x264rgb_3frames.mkv", h264, true) ||
      !WriteArchive(archive / "ffv1_2frames.mkv", ffv1, true) ||
      !WriteArchive(archive / "ffv1_x265_2frames.mkv", mixed, true) ||
      !WriteArchive(archive / "x264rgb_3frames_unclosed.mkv", h264, false))
    return 1;
  const std::vector<uint8_t> full = ReadFile(archive / "x264rgb_3frames.mkv");
  for (const auto& [name, length] :
       std::initializer_list<std::pair<const char*, size_t>>{
           {"x264rgb_cut_header.mkv", full.size() / 8},
           {"x264rgb_cut_half.mkv", full.size() / 2},
           {"x264rgb_cut_end.mkv", full.size() - 7}})
    WriteFile(archive / name, std::vector<uint8_t>(full.begin(), full.begin() + static_cast<ptrdiff_t>(length)));

  const fs::path framing = out / "framing";
  {
    std::vector<uint8_t> bytes = {0x05};
    Append(&bytes, MakeHeaderEnvelope(h264.header));
    WriteFile(framing / "header.bin", bytes);
    for (const EncodedFrame& frame : h264.frames) Append(&bytes, MakeFrameEnvelope(frame));
    bytes[0] = 0xC0;  // large chunks
    WriteFile(framing / "header_frames_x264rgb.bin", bytes);
  }
  {
    std::vector<uint8_t> bytes = {0x00};  // byte by byte
    Append(&bytes, MakeHeaderEnvelope(ffv1.header));
    for (const EncodedFrame& frame : ffv1.frames) Append(&bytes, MakeFrameEnvelope(frame));
    WriteFile(framing / "header_frames_ffv1.bin", bytes);
  }
  {
    std::vector<uint8_t> bytes = {0x03};
    proto::Envelope e;
    e.mutable_hello()->set_protocol_version(1);
    e.mutable_hello()->set_token("token");
    e.mutable_hello()->set_client_name("fuzz");
    Append(&bytes, e);
    e.Clear();
    e.mutable_join()->set_room("room");
    e.mutable_join()->set_role(proto::ROLE_PUBLISH);
    Append(&bytes, e);
    e.Clear();
    e.mutable_joined()->set_room("room");
    e.mutable_joined()->set_session_id("s1");
    Append(&bytes, e);
    e.Clear();
    e.mutable_keyframe_request()->set_room("room");
    e.mutable_keyframe_request()->set_reason("late join");
    Append(&bytes, e);
    e.Clear();
    e.mutable_error()->set_code(proto::Error::CODE_LIMIT);
    e.mutable_error()->set_message("too big");
    Append(&bytes, e);
    WriteFile(framing / "hello_join.bin", bytes);
  }
  {
    std::vector<uint8_t> bytes = {0x01};
    proto::Envelope e;
    e.mutable_hello()->set_protocol_version(1);
    Append(&bytes, e);
    for (uint8_t b : {0xFF, 0xFF, 0xFF, 0xFF, 0x00}) bytes.push_back(b);
    WriteFile(framing / "oversize_length.bin", bytes);
  }
  WriteFile(framing / "garbage_body.bin", {0x02, 0x00, 0x00, 0x00, 0x02, 0x0A, 0x7F});
  WriteFile(framing / "partial.bin", {0x01, 0x00, 0x00, 0x01, 0x00, 0x0A});
  return 0;
}
