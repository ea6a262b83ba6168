// Bad input: truncated, corrupted and hostile archives, hostile stream headers and garbage
// packets. Every case must end in an error or in frames that decode; none may crash, hang
// or allocate by an untrusted number.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <random>
#include <set>

#include "codec_test_util.h"
#include "facecast/codec/archive.h"
#include "facecast/codec/mesh.h"
#include "facecast/model/proto_geometry.h"

namespace facecast {
namespace {

using testing::Decode;
using testing::Encode;
using testing::HeadOptions;
using testing::MakeFrames;
using testing::ParamsFor;
using testing::ReadBytes;
using testing::SameFrame;
using testing::TempDir;
using testing::WriteBytes;

struct SmallArchive {
  std::vector<EllipsoidFrame> frames;
  proto::StreamHeader header;
  std::vector<EncodedFrame> coded;
  std::vector<uint8_t> bytes;
};

SmallArchive MakeArchive(VideoCodec displacement, VideoCodec texture, int count, int gop,
                         const proto::StreamHeader* header_override = nullptr) {
  SmallArchive a;
  const ProceduralHeadOptions head = HeadOptions(16, 32);
  a.frames = MakeFrames(head, count);
  EncoderOptions options;
  options.displacement_codec = displacement;
  options.texture_codec = texture;
  options.gop_size = gop;
  a.coded = Encode(ParamsFor(head), options, a.frames, &a.header);
  TempDir dir;
  const std::string path = dir.File("small.mkv");
  Result<std::unique_ptr<ArchiveWriter>> writer =
      ArchiveWriter::Open(path, header_override ? *header_override : a.header);
  EXPECT_TRUE(writer.ok()) << writer.status().message();
  if (!writer.ok()) return a;
  for (const EncodedFrame& f : a.coded) EXPECT_TRUE((*writer)->Write(f).ok());
  EXPECT_TRUE((*writer)->Close().ok());
  a.bytes = ReadBytes(path);
  return a;
}

struct ReadOutcome {
  bool opened = false;
  Status open_status;
  proto::StreamHeader header;
  std::vector<EncodedFrame> frames;
  Status end;
};

// Opens a private copy of `bytes` (so ASan sees reads past its end) and reads it through.
ReadOutcome ReadBuffer(const std::vector<uint8_t>& bytes,
                       const ArchiveReaderOptions& options = {}) {
  ReadOutcome outcome;
  const std::unique_ptr<uint8_t[]> copy(new uint8_t[std::max<size_t>(bytes.size(), 1)]);
  std::copy(bytes.begin(), bytes.end(), copy.get());
  Result<std::unique_ptr<ArchiveReader>> reader =
      ArchiveReader::OpenMemory(copy.get(), bytes.size(), options);
  if (!reader.ok()) {
    outcome.open_status = reader.status();
    return outcome;
  }
  outcome.opened = true;
  outcome.header = (*reader)->header();
  for (int guard = 0; guard < 1000; ++guard) {
    EncodedFrame frame;
    Status s = (*reader)->Read(&frame);
    if (!s.ok()) {
      outcome.end = s;
      return outcome;
    }
    outcome.frames.push_back(std::move(frame));
  }
  ADD_FAILURE() << "reader did not end after 1000 frames";
  return outcome;
}

bool SameCoded(const EncodedFrame& a, const EncodedFrame& b) {
  return a.header.SerializeAsString() == b.header.SerializeAsString() &&
         a.displacement == b.displacement && a.texture == b.texture;
}

// Decodes and triangulates whatever an opened (possibly corrupted) archive yields; returns
// the decoded frames. Must never crash.
std::vector<EllipsoidFrame> DecodeAndMesh(const ReadOutcome& outcome) {
  std::vector<EllipsoidFrame> decoded;
  Result<std::unique_ptr<FrameDecoder>> decoder = FrameDecoder::Create(outcome.header);
  if (!decoder.ok()) {
    EXPECT_FALSE(decoder.status().message().empty());
    return decoded;
  }
  const Result<MapGeometry> geometry = FromProto(outcome.header.map());
  EXPECT_TRUE(geometry.ok());  // the reader validated the header
  const DisplacementQuantiser quantiser(outcome.header.quantisation().range_mm());
  TriangulationOptions mesh_options;
  mesh_options.max_edge_mm = outcome.header.mesh().max_edge_mm();
  for (const EncodedFrame& frame : outcome.frames) {
    (void)(*decoder)->SendFrame(frame);
    for (int guard = 0; guard < 64; ++guard) {
      EllipsoidFrame out;
      if (!(*decoder)->ReceiveFrame(&out).ok()) break;
      EXPECT_EQ(out.displacement.width, static_cast<int>(outcome.header.map().width()));
      EXPECT_EQ(out.texture.width, static_cast<int>(outcome.header.texture().width()));
      if (geometry.ok()) {
        const Result<Mesh> mesh = TriangulateFrame(out, geometry.value(), quantiser, mesh_options);
        if (mesh.ok()) {
          EXPECT_LE(mesh->positions.size(), out.displacement.pixels.size() / 3);
        }
      }
      decoded.push_back(std::move(out));
    }
  }
  return decoded;
}

TEST(CodecBadInput, TruncationAtEveryOffsetGivesAnErrorOrAPrefixOfFrames) {
  const SmallArchive a = MakeArchive(VideoCodec::kH264Rgb, VideoCodec::kH264Rgb, 4, 2);
  ASSERT_FALSE(a.bytes.empty());
  const ReadOutcome full = ReadBuffer(a.bytes);
  ASSERT_TRUE(full.opened) << full.open_status.message();
  ASSERT_EQ(full.frames.size(), 4u);
  const std::vector<EllipsoidFrame> decoded = Decode(full.header, full.frames);
  ASSERT_EQ(decoded.size(), 4u);
  for (size_t k = 0; k < 4; ++k) ASSERT_TRUE(SameFrame(a.frames[k], decoded[k]));

  const size_t size = a.bytes.size();
  const size_t stride = size / 2500 + 1;
  size_t opened = 0, previous_frames = 0;
  std::set<size_t> frame_counts;
  for (size_t length = 0; length <= size; length += (length + 300 >= size ? 1 : stride)) {
    const std::vector<uint8_t> prefix(a.bytes.begin(),
                                      a.bytes.begin() + static_cast<ptrdiff_t>(length));
    const ReadOutcome cut = ReadBuffer(prefix);
    if (!cut.opened) {
      EXPECT_FALSE(cut.open_status.message().empty());
      EXPECT_EQ(previous_frames, 0u) << "a prefix of " << length << " bytes no longer opens";
      continue;
    }
    ++opened;
    EXPECT_EQ(cut.header.SerializeAsString(), full.header.SerializeAsString()) << length;
    ASSERT_LE(cut.frames.size(), 4u) << length;
    for (size_t k = 0; k < cut.frames.size(); ++k)
      ASSERT_TRUE(SameCoded(cut.frames[k], full.frames[k]))
          << "prefix " << length << " frame " << k;
    EXPECT_GE(cut.frames.size(), previous_frames)
        << "a longer prefix gave fewer frames: " << length;
    previous_frames = cut.frames.size();
    frame_counts.insert(cut.frames.size());
  }
  EXPECT_GT(opened, 0u);
  EXPECT_EQ(previous_frames, 4u);
  // Cuts between frames recover every intermediate count.
  EXPECT_EQ(frame_counts, (std::set<size_t>{0, 1, 2, 3, 4}));
}

void FuzzCorruption(VideoCodec codec, uint32_t seed, int variants, bool expect_exact) {
  const SmallArchive a = MakeArchive(codec, codec, 3, 2);
  ASSERT_FALSE(a.bytes.empty());
  std::mt19937 rng(seed);
  int opened = 0, with_frames = 0, decoded_frames = 0, silent = 0;
  std::string first_silent;
  for (int v = 0; v < variants; ++v) {
    std::vector<uint8_t> bytes = a.bytes;
    const int flips = 1 + static_cast<int>(rng() % 4);
    std::string where;
    for (int f = 0; f < flips; ++f) {
      const size_t at = rng() % bytes.size();
      bytes[at] ^= static_cast<uint8_t>(1 + rng() % 255);
      where += " " + std::to_string(at);
    }
    const ReadOutcome outcome = ReadBuffer(bytes);
    if (!outcome.opened) {
      EXPECT_FALSE(outcome.open_status.message().empty());
      continue;
    }
    ++opened;
    if (!outcome.frames.empty()) ++with_frames;
    const std::vector<EllipsoidFrame> decoded = DecodeAndMesh(outcome);
    decoded_frames += static_cast<int>(decoded.size());
    if (!expect_exact) continue;
    // With CRC-protected FFV1 slices, a picture either decodes exactly or is refused.
    for (const EllipsoidFrame& d : decoded) {
      bool displacement_found = false, texture_found = false;
      for (const EllipsoidFrame& original : a.frames) {
        displacement_found |= d.displacement.pixels == original.displacement.pixels;
        texture_found |= d.texture.pixels == original.texture.pixels;
      }
      if (displacement_found && texture_found) continue;
      if (silent++ == 0)
        first_silent = "variant " + std::to_string(v) + " (bytes" + where + " of " +
                       std::to_string(bytes.size()) + " changed): displacement " +
                       (displacement_found ? "intact" : "wrong") + ", texture " +
                       (texture_found ? "intact" : "wrong");
    }
  }
  EXPECT_EQ(silent, 0) << silent << " corrupted pictures were returned as valid by FrameDecoder "
                       << "(slicecrc does not make the FFV1 decoder fail); first: " << first_silent;
  // Most single-byte corruptions leave the file readable: the test exercised the decoders.
  EXPECT_GT(opened, variants / 4);
  EXPECT_GT(with_frames, 0);
  EXPECT_GT(decoded_frames, 0);
  ::testing::Test::RecordProperty("opened", opened);
}

TEST(CodecBadInput, CorruptedBytesH264NeverCrash) {
  FuzzCorruption(VideoCodec::kH264Rgb, 20240601, 300, false);
}

TEST(CodecBadInput, CorruptedBytesFfv1AreDetectedOrHarmless) {
  FuzzCorruption(VideoCodec::kFfv1, 77, 120, true);
}

TEST(CodecBadInput, CorruptedBytesHevcNeverCrash) {
  // x265 needs a picture of at least one CTU; the small archive uses FFV1 for the 16x16 map.
  const ProceduralHeadOptions head = HeadOptions(32, 64);
  const std::vector<EllipsoidFrame> frames = MakeFrames(head, 3);
  EncoderOptions options;
  options.displacement_codec = VideoCodec::kHevc;
  options.texture_codec = VideoCodec::kHevc;
  options.gop_size = 2;
  proto::StreamHeader header;
  const std::vector<EncodedFrame> coded = Encode(ParamsFor(head), options, frames, &header);
  ASSERT_EQ(coded.size(), 3u);
  TempDir dir;
  Result<std::unique_ptr<ArchiveWriter>> writer = ArchiveWriter::Open(dir.File("h.mkv"), header);
  ASSERT_TRUE(writer.ok());
  for (const EncodedFrame& f : coded) ASSERT_TRUE((*writer)->Write(f).ok());
  ASSERT_TRUE((*writer)->Close().ok());
  const std::vector<uint8_t> original = ReadBytes(dir.File("h.mkv"));
  std::mt19937 rng(5);
  int decoded = 0;
  for (int v = 0; v < 150; ++v) {
    std::vector<uint8_t> bytes = original;
    bytes[rng() % bytes.size()] ^= static_cast<uint8_t>(1 + rng() % 255);
    const ReadOutcome outcome = ReadBuffer(bytes);
    if (outcome.opened) decoded += static_cast<int>(DecodeAndMesh(outcome).size());
  }
  EXPECT_GT(decoded, 0);
}

TEST(CodecBadInput, NotAnArchive) {
  for (const std::vector<uint8_t>& bytes :
       {std::vector<uint8_t>{}, std::vector<uint8_t>{0x1A}, std::vector<uint8_t>(5000, 0),
        std::vector<uint8_t>{0x89, 'P', 'N', 'G', '\r', '\n', 0x1A, '\n'},
        std::vector<uint8_t>{0x1A, 0x45, 0xDF, 0xA3, 0x01, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00,
                             0x00}}) {
    const ReadOutcome outcome = ReadBuffer(bytes);
    ASSERT_FALSE(outcome.opened) << bytes.size();
    EXPECT_EQ(outcome.open_status.code(), StatusCode::kInvalidData);
    EXPECT_NE(outcome.open_status.message().find("<memory>"), std::string::npos)
        << outcome.open_status.message();
  }
  TempDir dir;
  const Result<std::unique_ptr<ArchiveReader>> missing = ArchiveReader::Open(dir.File("none.mkv"));
  ASSERT_FALSE(missing.ok());
  EXPECT_NE(missing.status().message().find("none.mkv"), std::string::npos);
}

// ---- minimal EBML walking, to keep a patched Matroska file's CRC-32 elements valid ----

uint32_t Crc32(const uint8_t* data, size_t size) {
  uint32_t crc = 0xFFFFFFFFu;
  for (size_t k = 0; k < size; ++k) {
    crc ^= data[k];
    for (int b = 0; b < 8; ++b) crc = (crc >> 1) ^ (0xEDB88320u & (0u - (crc & 1u)));
  }
  return crc ^ 0xFFFFFFFFu;
}

// Reads an EBML variable-length integer at `at`; `keep_marker` for element IDs.
bool ReadVint(const std::vector<uint8_t>& b, size_t* at, uint64_t* value, bool keep_marker) {
  if (*at >= b.size() || b[*at] == 0) return false;
  int length = 1;
  while (!(b[*at] & (0x80 >> (length - 1)))) ++length;
  if (*at + static_cast<size_t>(length) > b.size()) return false;
  uint64_t v = keep_marker ? b[*at] : (b[*at] & (0xFF >> length));
  for (int k = 1; k < length; ++k) v = (v << 8) | b[*at + static_cast<size_t>(k)];
  *at += static_cast<size_t>(length);
  *value = v;
  return true;
}

// Recomputes the CRC-32 of every level-1 element of the Segment that carries one.
void FixMatroskaCrcs(std::vector<uint8_t>* bytes) {
  const std::vector<uint8_t>& b = *bytes;
  size_t at = 0;
  uint64_t id = 0, size = 0;
  ASSERT_TRUE(ReadVint(b, &at, &id, true) && id == 0x1A45DFA3);  // EBML header
  ASSERT_TRUE(ReadVint(b, &at, &size, false));
  at += size;
  ASSERT_TRUE(ReadVint(b, &at, &id, true) && id == 0x18538067);  // Segment
  ASSERT_TRUE(ReadVint(b, &at, &size, false));
  while (at < b.size()) {
    if (!ReadVint(b, &at, &id, true) || !ReadVint(b, &at, &size, false)) return;
    const size_t payload = at;
    if (payload + size > b.size()) return;
    if (size >= 6 && b[payload] == 0xBF && b[payload + 1] == 0x84) {
      const uint32_t crc = Crc32(b.data() + payload + 6, size - 6);
      for (int k = 0; k < 4; ++k)
        (*bytes)[payload + 2 + static_cast<size_t>(k)] = static_cast<uint8_t>(crc >> (8 * k));
    }
    at = payload + size;
  }
}

// Replaces the archive's StreamHeader attachment with `mutate`d bytes of the same length.
std::vector<uint8_t> TamperedArchive(const std::function<void(proto::StreamHeader*)>& mutate) {
  const SmallArchive base = MakeArchive(VideoCodec::kFfv1, VideoCodec::kFfv1, 2, 1);
  proto::StreamHeader valid = base.header;
  valid.set_encoder("facecast " + std::string(60, 'x'));
  proto::StreamHeader tampered = valid;
  mutate(&tampered);
  const long diff =
      static_cast<long>(tampered.ByteSizeLong()) - static_cast<long>(valid.ByteSizeLong());
  tampered.set_encoder(
      std::string(static_cast<size_t>(static_cast<long>(valid.encoder().size()) - diff), 'y'));
  EXPECT_EQ(tampered.ByteSizeLong(), valid.ByteSizeLong());
  const SmallArchive written = MakeArchive(VideoCodec::kFfv1, VideoCodec::kFfv1, 2, 1, &valid);
  std::vector<uint8_t> bytes = written.bytes;
  const std::string from_text = valid.SerializeAsString(), to_text = tampered.SerializeAsString();
  const std::vector<uint8_t> from(from_text.begin(), from_text.end()),
      to(to_text.begin(), to_text.end());
  auto at = std::search(bytes.begin(), bytes.end(), from.begin(), from.end());
  EXPECT_NE(at, bytes.end()) << "stream header attachment not found in the file";
  if (at == bytes.end()) return {};
  EXPECT_EQ(std::search(at + 1, bytes.end(), from.begin(), from.end()), bytes.end());
  std::copy(to.begin(), to.end(), at);
  FixMatroskaCrcs(&bytes);
  // The untampered file opens (so the failure below is the tampering's).
  EXPECT_TRUE(ReadBuffer(written.bytes).opened);
  return bytes;
}

void ExpectRefused(const std::vector<uint8_t>& bytes, const std::vector<std::string>& words) {
  const ReadOutcome outcome = ReadBuffer(bytes);
  ASSERT_FALSE(outcome.opened) << "tampered archive was accepted";
  for (const std::string& word : words)
    EXPECT_NE(outcome.open_status.message().find(word), std::string::npos)
        << "message '" << outcome.open_status.message() << "' lacks '" << word << "'";
}

TEST(CodecBadInput, TamperedHeaderWrongVersion) {
  ExpectRefused(TamperedArchive([](proto::StreamHeader* h) { h->set_format_version(2); }),
                {"version 2", "not supported"});
}

TEST(CodecBadInput, TamperedHeaderAbsurdMapDimensions) {
  ExpectRefused(TamperedArchive([](proto::StreamHeader* h) {
                  h->mutable_map()->set_width(100000);
                  h->mutable_map()->set_height(100000);
                }),
                {"100000x100000", "limit"});
  ExpectRefused(TamperedArchive([](proto::StreamHeader* h) {
                  h->mutable_texture()->set_width(100000);
                  h->mutable_texture()->set_height(100000);
                }),
                {"texture", "100000x100000"});
}

TEST(CodecBadInput, TamperedHeaderZeroFrameRate) {
  ExpectRefused(
      TamperedArchive([](proto::StreamHeader* h) { h->mutable_frame_rate()->set_num(0); }),
      {"frame rate"});
  ExpectRefused(
      TamperedArchive([](proto::StreamHeader* h) { h->mutable_frame_rate()->set_den(0); }),
      {"frame rate"});
}

TEST(CodecBadInput, TamperedHeaderUnknownCodec) {
  ExpectRefused(TamperedArchive([](proto::StreamHeader* h) {
                  h->mutable_displacement()->set_codec(static_cast<proto::Codec>(99));
                }),
                {"displacement", "codec id 99"});
}

TEST(CodecBadInput, TamperedAttachmentNameIsNotAFacecastArchive) {
  const SmallArchive a = MakeArchive(VideoCodec::kFfv1, VideoCodec::kFfv1, 2, 1);
  std::vector<uint8_t> bytes = a.bytes;
  const std::string name = "facecast-stream-header.pb";
  auto at = std::search(bytes.begin(), bytes.end(), name.begin(), name.end());
  ASSERT_NE(at, bytes.end());
  *(at + static_cast<ptrdiff_t>(name.size()) - 1) = 'x';
  ExpectRefused(bytes, {"not a facecast archive", name});
}

TEST(CodecBadInput, OversizedHeaderAttachmentIsRefused) {
  // ArchiveWriter accepts it (the header is valid), the reader caps the attachment at 1 MiB.
  proto::StreamHeader big = MakeArchive(VideoCodec::kFfv1, VideoCodec::kFfv1, 1, 1).header;
  big.set_encoder(std::string((1u << 20) + 10, 'e'));
  const SmallArchive a = MakeArchive(VideoCodec::kFfv1, VideoCodec::kFfv1, 1, 1, &big);
  ExpectRefused(a.bytes, {"larger than 1 MiB"});
}

TEST(CodecBadInput, PacketsAboveTheConfiguredCapAreRefused) {
  const SmallArchive a = MakeArchive(VideoCodec::kFfv1, VideoCodec::kFfv1, 2, 1);
  ArchiveReaderOptions options;
  options.max_packet_bytes = 16;
  const ReadOutcome outcome = ReadBuffer(a.bytes, options);
  ASSERT_TRUE(outcome.opened);
  EXPECT_TRUE(outcome.frames.empty());
  EXPECT_EQ(outcome.end.code(), StatusCode::kInvalidData);
  EXPECT_NE(outcome.end.message().find("accepted size"), std::string::npos)
      << outcome.end.message();
}

proto::StreamHeader ValidHeader() {
  StreamParams params;
  params.map.width = 64;
  params.map.height = 64;
  params.texture_width = 128;
  params.texture_height = 128;
  return MakeStreamHeader(params, EncoderOptions{});
}

void ExpectHeaderRefused(const std::function<void(proto::StreamHeader*)>& mutate,
                         const std::vector<std::string>& words) {
  proto::StreamHeader header = ValidHeader();
  mutate(&header);
  const Status s = ValidateStreamHeader(header);
  ASSERT_FALSE(s.ok()) << header.DebugString();
  for (const std::string& word : words)
    EXPECT_NE(s.message().find(word), std::string::npos)
        << "'" << s.message() << "' lacks '" << word << "'";
  const Result<std::unique_ptr<FrameDecoder>> decoder = FrameDecoder::Create(header);
  ASSERT_FALSE(decoder.ok());
  EXPECT_EQ(decoder.status().message(), s.message());
}

TEST(CodecBadInput, HostileStreamHeaders) {
  ASSERT_TRUE(ValidateStreamHeader(ValidHeader()).ok());
  ExpectHeaderRefused([](proto::StreamHeader* h) { h->set_format_version(2); }, {"version 2"});
  ExpectHeaderRefused([](proto::StreamHeader* h) { h->set_format_version(0); }, {"version 0"});
  ExpectHeaderRefused([](proto::StreamHeader* h) { h->set_units("inch"); }, {"units"});
  ExpectHeaderRefused(
      [](proto::StreamHeader* h) {
        h->mutable_map()->set_width(100000);
        h->mutable_map()->set_height(100000);
      },
      {"100000x100000"});
  ExpectHeaderRefused([](proto::StreamHeader* h) { h->mutable_map()->set_width(0xFFFFFFFFu); },
                      {"4294967295"});
  ExpectHeaderRefused([](proto::StreamHeader* h) { h->mutable_map()->set_alpha(0); }, {"alpha"});
  ExpectHeaderRefused([](proto::StreamHeader* h) { h->mutable_map()->set_theta_max_rad(NAN); },
                      {"angles"});
  ExpectHeaderRefused([](proto::StreamHeader* h) { h->mutable_texture()->set_width(100000); },
                      {"texture", "100000x128"});
  ExpectHeaderRefused([](proto::StreamHeader* h) { h->mutable_displacement()->set_width(32); },
                      {"differs from the map"});
  ExpectHeaderRefused([](proto::StreamHeader* h) { h->mutable_frame_rate()->set_num(0); },
                      {"frame rate"});
  ExpectHeaderRefused([](proto::StreamHeader* h) { h->mutable_frame_rate()->set_den(-1); },
                      {"frame rate"});
  ExpectHeaderRefused([](proto::StreamHeader* h) { h->mutable_frame_rate()->set_num(1000000); },
                      {"frame rate"});
  ExpectHeaderRefused([](proto::StreamHeader* h) { h->clear_frame_rate(); }, {"frame rate"});
  ExpectHeaderRefused(
      [](proto::StreamHeader* h) {
        h->mutable_texture()->set_codec(static_cast<proto::Codec>(99));
      },
      {"texture", "codec id 99"});
  ExpectHeaderRefused(
      [](proto::StreamHeader* h) { h->mutable_texture()->set_codec(proto::CODEC_AV1); }, {"codec"});
  ExpectHeaderRefused(
      [](proto::StreamHeader* h) {
        h->mutable_displacement()->set_extradata(std::string(2u << 20, '\0'));
      },
      {"extradata", "1 MiB"});
  ExpectHeaderRefused(
      [](proto::StreamHeader* h) { h->mutable_texture()->set_pixel_format("yuv420p"); },
      {"pixel format"});
  ExpectHeaderRefused([](proto::StreamHeader* h) { h->mutable_texture()->set_lossless(false); },
                      {"lossless"});
  ExpectHeaderRefused(
      [](proto::StreamHeader* h) {
        h->mutable_quantisation()->set_packing(proto::DISPLACEMENT_PACKING_UNSPECIFIED);
      },
      {"packing"});
  ExpectHeaderRefused([](proto::StreamHeader* h) { h->mutable_quantisation()->set_range_mm(-1); },
                      {"range"});
  ExpectHeaderRefused([](proto::StreamHeader* h) { h->set_gop_size(0); }, {"GOP"});
  ExpectHeaderRefused([](proto::StreamHeader* h) { h->mutable_mesh()->set_max_edge_mm(NAN); },
                      {"max edge"});
  ExpectHeaderRefused([](proto::StreamHeader* h) { h->clear_displacement(); }, {});
}

TEST(CodecBadInput, DecoderRecoversAfterGarbagePackets) {
  for (VideoCodec codec : {VideoCodec::kH264Rgb, VideoCodec::kFfv1}) {
    SCOPED_TRACE(VideoCodecName(codec));
    const ProceduralHeadOptions head = HeadOptions(32, 64);
    const std::vector<EllipsoidFrame> frames = MakeFrames(head, 4);
    EncoderOptions options;
    options.displacement_codec = codec;
    options.texture_codec = codec;
    options.gop_size = 2;
    proto::StreamHeader header;
    const std::vector<EncodedFrame> coded = Encode(ParamsFor(head), options, frames, &header);
    ASSERT_EQ(coded.size(), 4u);
    ASSERT_TRUE(coded[2].header.keyframe());
    Result<std::unique_ptr<FrameDecoder>> created = FrameDecoder::Create(header);
    ASSERT_TRUE(created.ok());
    FrameDecoder& decoder = **created;
    ASSERT_TRUE(decoder.SendFrame(coded[0]).ok());
    EllipsoidFrame out;
    ASSERT_TRUE(decoder.ReceiveFrame(&out).ok());
    EXPECT_TRUE(SameFrame(frames[0], out));

    std::mt19937 rng(3);
    // Random bytes, in the Annex B framing the decoder expects (a start code, then noise).
    EncodedFrame garbage = coded[1];
    garbage.header.set_keyframe(true);
    garbage.displacement.assign(400, 0);
    garbage.texture.assign(400, 0);
    for (auto* packet : {&garbage.displacement, &garbage.texture}) {
      for (uint8_t& b : *packet) b = static_cast<uint8_t>(rng());
      (*packet)[0] = 0, (*packet)[1] = 0, (*packet)[2] = 0, (*packet)[3] = 1, (*packet)[4] = 0x65;
    }
    const Status g = decoder.SendFrame(garbage);
    EXPECT_FALSE(g.ok()) << "garbage packets were accepted";
    if (!g.ok()) {
      EXPECT_EQ(g.code(), StatusCode::kInvalidData) << g.message();
    }
    EXPECT_NE(decoder.ReceiveFrame(&out).code(), StatusCode::kOk) << "garbage became a frame";

    // Empty packets.
    EncodedFrame empty = coded[1];
    empty.displacement.clear();
    empty.texture.clear();
    const Status e = decoder.SendFrame(empty);
    EXPECT_EQ(e.code(), StatusCode::kInvalidData);
    EXPECT_NE(e.message().find("empty"), std::string::npos) << e.message();

    // A frame header with a degenerate ellipsoid.
    EncodedFrame bad_header = coded[1];
    bad_header.header.mutable_ellipsoid()->mutable_axis1()->set_x(0);
    bad_header.header.mutable_ellipsoid()->mutable_axis1()->set_y(0);
    bad_header.header.mutable_ellipsoid()->mutable_axis1()->set_z(0);
    EXPECT_EQ(decoder.SendFrame(bad_header).code(), StatusCode::kInvalidData);
    EncodedFrame nan_pose = coded[1];
    nan_pose.header.mutable_pose()->mutable_rotation()->set_x(NAN);
    EXPECT_EQ(decoder.SendFrame(nan_pose).code(), StatusCode::kInvalidData);

    // The next keyframe decodes exactly, and so does the frame after it.
    ASSERT_TRUE(decoder.SendFrame(coded[2]).ok());
    Status r = decoder.ReceiveFrame(&out);
    ASSERT_TRUE(r.ok()) << r.message();
    EXPECT_TRUE(SameFrame(frames[2], out));
    ASSERT_TRUE(decoder.SendFrame(coded[3]).ok());
    r = decoder.ReceiveFrame(&out);
    ASSERT_TRUE(r.ok()) << r.message();
    EXPECT_TRUE(SameFrame(frames[3], out));
  }
}

TEST(CodecBadInput, FlippedByteInAnFfv1PacketIsRefused) {
  // The FFV1 tracks are coded with slicecrc=1 "so corruption is detected" (video_track.cc):
  // a damaged slice must make SendFrame/ReceiveFrame fail, not come back concealed.
  const ProceduralHeadOptions head = HeadOptions(32, 64);
  const std::vector<EllipsoidFrame> frames = MakeFrames(head, 2);
  EncoderOptions options;
  options.displacement_codec = VideoCodec::kFfv1;
  options.texture_codec = VideoCodec::kFfv1;
  proto::StreamHeader header;
  const std::vector<EncodedFrame> coded = Encode(ParamsFor(head), options, frames, &header);
  ASSERT_EQ(coded.size(), 2u);
  Result<std::unique_ptr<FrameDecoder>> decoder = FrameDecoder::Create(header);
  ASSERT_TRUE(decoder.ok());
  ASSERT_TRUE((*decoder)->SendFrame(coded[0]).ok());
  EllipsoidFrame out;
  ASSERT_TRUE((*decoder)->ReceiveFrame(&out).ok());
  EncodedFrame flipped = coded[1];
  flipped.displacement[flipped.displacement.size() / 3] ^= 0x10;
  const Status s = (*decoder)->SendFrame(flipped);
  const Status r = (*decoder)->ReceiveFrame(&out);
  if (r.ok()) {
    EXPECT_TRUE(SameFrame(frames[1], out))
        << "a displacement packet with a CRC mismatch decoded to a wrong picture reported as "
           "valid (SendFrame: '"
        << s.message() << "')";
  }
}

TEST(CodecBadInput, TruncatedPacketIsNotReturnedAsAValidPicture) {
  for (VideoCodec codec : {VideoCodec::kFfv1, VideoCodec::kH264Rgb}) {
    SCOPED_TRACE(VideoCodecName(codec));
    const ProceduralHeadOptions head = HeadOptions(32, 64);
    const std::vector<EllipsoidFrame> frames = MakeFrames(head, 2);
    EncoderOptions options;
    options.displacement_codec = codec;
    options.texture_codec = codec;
    proto::StreamHeader header;
    const std::vector<EncodedFrame> coded = Encode(ParamsFor(head), options, frames, &header);
    ASSERT_EQ(coded.size(), 2u);
    Result<std::unique_ptr<FrameDecoder>> decoder = FrameDecoder::Create(header);
    ASSERT_TRUE(decoder.ok());
    EncodedFrame cut = coded[0];
    cut.displacement.resize(cut.displacement.size() / 2);
    cut.texture.resize(cut.texture.size() / 2);
    const Status s = (*decoder)->SendFrame(cut);
    EllipsoidFrame out;
    const Status r = (*decoder)->ReceiveFrame(&out);
    if (r.ok()) {
      EXPECT_TRUE(SameFrame(frames[0], out)) << "a truncated packet decoded to a wrong picture "
                                                "reported as valid (send: "
                                             << s.message() << ")";
    }
    // The intact keyframe, sent next, is what comes out: not a concealed picture left
    // behind by the truncated packet.
    const Status again = (*decoder)->SendFrame(coded[0]);
    ASSERT_TRUE(again.ok()) << again.message();
    const Status received = (*decoder)->ReceiveFrame(&out);
    ASSERT_TRUE(received.ok()) << received.message();
    EXPECT_TRUE(SameFrame(frames[0], out))
        << "after a truncated packet (send: '" << s.message() << "', receive: '" << r.message()
        << "'), the next ReceiveFrame returned a damaged picture as valid";
  }
}

}  // namespace
}  // namespace facecast
