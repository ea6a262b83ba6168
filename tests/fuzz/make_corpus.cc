// Writes the fuzz seed corpus: tiny archives (16x16 map, 32x32 texture, 2-3 frames) with
// truncated variants into OUT/archive/, and framed live-stream messages into OUT/framing/
// (first byte = chunk-size selector of fuzz_framing.cc), and handshakes as a client sends them
// into OUT/handshake/ (first byte = policy selector of fuzz_handshake.cc; tokens minted with
// its fixed secret and time, and each seed checked to get the verdict it was made for). Usage:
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
#include "facecast/net/auth.h"
#include "handshake.h"
#include "mask_seeds.h"

namespace {

using namespace facecast;
namespace fs = std::filesystem;

bool Fail(const std::string& what, const Status& status) {
  std::fprintf(stderr, "%s: %s\n", what.c_str(), status.message().c_str());
  return false;
}

void WriteFile(const fs::path& path, const std::vector<uint8_t>& bytes) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(reinterpret_cast<const char*>(bytes.data()),
            static_cast<std::streamsize>(bytes.size()));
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

bool EncodeStream(VideoCodec displacement, VideoCodec texture, int map, int tex, int count, int gop,
                  Stream* out) {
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
  Result<std::unique_ptr<ArchiveWriter>> writer =
      ArchiveWriter::Open(temporary.string(), stream.header);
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

proto::Envelope Hello(const std::string& token, uint32_t version = 1,
                      const std::string& name = "fuzz") {
  proto::Envelope e;
  e.mutable_hello()->set_protocol_version(version);
  e.mutable_hello()->set_token(token);
  e.mutable_hello()->set_client_name(name);
  return e;
}

proto::Envelope Join(const std::string& room, proto::Role role) {
  proto::Envelope e;
  e.mutable_join()->set_room(room);
  e.mutable_join()->set_role(role);
  return e;
}

std::string FuzzToken(const std::string& room, proto::Role role, int64_t ttl_s,
                      const std::string& secret = FACECAST_FUZZ_SECRET) {
  net::TokenClaims claims;
  claims.room = room;
  claims.role = role;
  claims.expiry_unix = FACECAST_FUZZ_NOW + ttl_s;
  Result<std::string> token = net::MintToken(claims, secret);
  return token.ok() ? *token : std::string();
}

/// One handshake seed and the verdict fuzz_handshake's parser must give it.
struct HandshakeSeed {
  const char* name;
  std::vector<uint8_t> bytes;  // selector byte + stream
  server::HandshakeParse::State state;
  proto::Error::Code code;
};

/// Writes the handshake seeds; false when one does not get its intended verdict (the fixed
/// secret or time and the seeds disagree, or the parser changed).
bool WriteHandshakeSeeds(const fs::path& dir) {
  using State = server::HandshakeParse::State;
  constexpr uint8_t kChecked = 0x02, kAnonymous = 0x03, kSmallLimit = 0x00;
  auto stream = [](uint8_t selector, std::initializer_list<proto::Envelope> messages) {
    std::vector<uint8_t> bytes = {selector};
    for (const proto::Envelope& e : messages) Append(&bytes, e);
    return bytes;
  };
  const std::string publish = FuzzToken("demo", proto::ROLE_PUBLISH, 3600);
  const std::string subscribe = FuzzToken("demo", proto::ROLE_SUBSCRIBE, 60);
  std::string forged = publish;
  forged.back() = forged.back() == 'A' ? 'B' : 'A';
  proto::Envelope request;
  request.mutable_keyframe_request()->set_room("demo");

  std::vector<HandshakeSeed> seeds;
  seeds.push_back({"publish_valid.bin",
                   stream(kChecked, {Hello(publish), Join("demo", proto::ROLE_PUBLISH)}),
                   State::kJoined, proto::Error::CODE_UNSPECIFIED});
  seeds.push_back(
      {"subscribe_valid_then_request.bin",
       stream(kChecked, {Hello(subscribe), Join("demo", proto::ROLE_SUBSCRIBE), request}),
       State::kJoined, proto::Error::CODE_UNSPECIFIED});
  seeds.push_back({"anonymous.bin",
                   stream(kAnonymous, {Hello(""), Join("room-1.a_b", proto::ROLE_SUBSCRIBE)}),
                   State::kJoined, proto::Error::CODE_UNSPECIFIED});
  seeds.push_back({"forged_signature.bin",
                   stream(kChecked, {Hello(forged), Join("demo", proto::ROLE_PUBLISH)}),
                   State::kFailed, proto::Error::CODE_UNAUTHORIZED});
  seeds.push_back({"other_secret.bin",
                   stream(kChecked, {Hello(FuzzToken("demo", proto::ROLE_PUBLISH, 3600,
                                                     "another-secret-0123456789")),
                                     Join("demo", proto::ROLE_PUBLISH)}),
                   State::kFailed, proto::Error::CODE_UNAUTHORIZED});
  seeds.push_back({"expired.bin",
                   stream(kChecked, {Hello(FuzzToken("demo", proto::ROLE_PUBLISH, -10)),
                                     Join("demo", proto::ROLE_PUBLISH)}),
                   State::kFailed, proto::Error::CODE_TOKEN_EXPIRED});
  seeds.push_back({"other_room.bin",
                   stream(kChecked, {Hello(publish), Join("other", proto::ROLE_PUBLISH)}),
                   State::kFailed, proto::Error::CODE_UNAUTHORIZED});
  seeds.push_back({"other_role.bin",
                   stream(kChecked, {Hello(subscribe), Join("demo", proto::ROLE_PUBLISH)}),
                   State::kFailed, proto::Error::CODE_UNAUTHORIZED});
  seeds.push_back({"malformed_token.bin",
                   stream(kChecked, {Hello("not-a-token"), Join("demo", proto::ROLE_PUBLISH)}),
                   State::kFailed, proto::Error::CODE_UNAUTHORIZED});
  seeds.push_back({"wrong_version.bin",
                   stream(kChecked, {Hello(publish, 2), Join("demo", proto::ROLE_PUBLISH)}),
                   State::kFailed, proto::Error::CODE_VERSION});
  seeds.push_back({"bad_room.bin",
                   stream(kAnonymous, {Hello(""), Join("bad room|x", proto::ROLE_PUBLISH)}),
                   State::kFailed, proto::Error::CODE_BAD_MESSAGE});
  seeds.push_back({"no_role.bin",
                   stream(kAnonymous, {Hello(""), Join("demo", proto::ROLE_UNSPECIFIED)}),
                   State::kFailed, proto::Error::CODE_BAD_MESSAGE});
  seeds.push_back({"join_first.bin", stream(kChecked, {Join("demo", proto::ROLE_PUBLISH)}),
                   State::kFailed, proto::Error::CODE_BAD_MESSAGE});
  seeds.push_back({"hello_twice.bin", stream(kChecked, {Hello(publish), Hello(publish)}),
                   State::kFailed, proto::Error::CODE_BAD_MESSAGE});
  {
    std::vector<uint8_t> bytes = stream(kChecked, {Hello(publish)});
    for (uint8_t b : {0xFF, 0xFF, 0xFF, 0xFF, 0x0A}) bytes.push_back(b);
    seeds.push_back({"oversize_length.bin", bytes, State::kFailed, proto::Error::CODE_LIMIT});
  }
  seeds.push_back({"long_name_small_limit.bin",
                   stream(kSmallLimit, {Hello(publish, 1, std::string(300, 'n')),
                                        Join("demo", proto::ROLE_PUBLISH)}),
                   State::kFailed, proto::Error::CODE_LIMIT});
  {
    std::vector<uint8_t> bytes =
        stream(kChecked, {Hello(publish), Join("demo", proto::ROLE_PUBLISH)});
    bytes.resize(bytes.size() - 5);
    seeds.push_back(
        {"truncated_join.bin", bytes, State::kNeedMoreInput, proto::Error::CODE_UNSPECIFIED});
  }
  seeds.push_back({"garbage_body.bin",
                   {kChecked, 0x00, 0x00, 0x00, 0x03, 0x0A, 0x7F, 0xFF},
                   State::kFailed,
                   proto::Error::CODE_BAD_MESSAGE});

  fs::create_directories(dir);
  bool ok = true;
  for (const HandshakeSeed& seed : seeds) {
    server::HandshakePolicy policy;
    policy.secret = FACECAST_FUZZ_SECRET;
    policy.allow_anonymous = (seed.bytes[0] & 1) != 0;
    policy.now_unix = FACECAST_FUZZ_NOW;
    const uint32_t max_bytes = (seed.bytes[0] & 2) != 0 ? 65536 : 256;
    const server::HandshakeParse verdict = server::ParseHandshakeStream(
        seed.bytes.data() + 1, seed.bytes.size() - 1, max_bytes, policy);
    if (verdict.state != seed.state || verdict.code != seed.code) {
      std::fprintf(stderr, "%s: verdict %d / %s (%s), expected %d / %s\n", seed.name,
                   static_cast<int>(verdict.state), proto::Error::Code_Name(verdict.code).c_str(),
                   verdict.message.c_str(), static_cast<int>(seed.state),
                   proto::Error::Code_Name(seed.code).c_str());
      ok = false;
    }
    WriteFile(dir / seed.name, seed.bytes);
  }
  return ok;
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
  fs::create_directories(out / "mask");
  const std::vector<std::pair<std::string, std::vector<uint8_t>>> mask_seeds =
      fuzz_seeds::MaskSeeds();
  if (mask_seeds.empty()) {
    Fail("mask seeds", Internal("the mask encoder failed"));
    return 1;
  }
  for (const auto& [name, bytes] : mask_seeds) WriteFile(out / "mask" / name, bytes);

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
  for (const auto& [name, length] : std::initializer_list<std::pair<const char*, size_t>>{
           {"x264rgb_cut_header.mkv", full.size() / 8},
           {"x264rgb_cut_half.mkv", full.size() / 2},
           {"x264rgb_cut_end.mkv", full.size() - 7}})
    WriteFile(archive / name,
              std::vector<uint8_t>(full.begin(), full.begin() + static_cast<ptrdiff_t>(length)));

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
  if (!WriteHandshakeSeeds(out / "handshake")) return 1;
  return 0;
}
