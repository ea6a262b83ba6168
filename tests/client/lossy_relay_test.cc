// A lossy stream (--bitrate: windowed displacement, exact mask track, lossy texture) published
// from an archive through a real server on loopback: the relayed packets equal the published
// ones, the subscriber's meshes equal a direct decode of the archive, and a late joiner starts
// at a keyframe and decodes without error.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <iterator>
#include <map>
#include <thread>

#include <unistd.h>

#include "commands.h"
#include "facecast/capture/procedural_head.h"
#include "facecast/codec/archive.h"
#include "facecast/codec/decoder.h"
#include "facecast/codec/encoder.h"
#include "facecast/codec/mesh.h"
#include "facecast/server/server.h"
#include "test_support.h"

namespace facecast::client {
namespace {

using namespace facecast::server::testing;  // NOLINT

std::string ReadBytes(const std::filesystem::path& path) {
  std::ifstream f(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>());
}

// The frame header as it travels, minus the capture time the publisher restamps live.
std::string HeaderBytes(proto::FrameHeader header) {
  header.clear_timestamp_us();
  return header.SerializeAsString();
}

// Encodes `count` procedural-head frames in the lossy rate-controlled mode into `path`.
void WriteLossyArchive(const std::string& path, int count, int gop) {
  ProceduralHeadOptions head;
  head.map.width = head.map.height = 64;
  head.texture_width = head.texture_height = 128;
  ASSERT_TRUE(head.Validate().ok());
  ProceduralHead generator(head);
  StreamParams params;
  params.map = head.map;
  params.range_mm = head.range_mm;
  params.texture_width = head.texture_width;
  params.texture_height = head.texture_height;
  EncoderOptions options;  // what `facecast encode --bitrate 150000 --gop N` selects
  options.lossless = false;
  options.displacement_codec = options.texture_codec = VideoCodec::kH264;
  options.bitrate_bps = 150000;
  options.gop_size = gop;
  ASSERT_TRUE(options.Validate().ok());
  auto encoder = FrameEncoder::Create(params, options);
  ASSERT_TRUE(encoder.ok()) << encoder.status().message();
  std::vector<EncodedFrame> frames;
  for (int i = 0; i <= count; ++i) {
    EllipsoidFrame frame = generator.Frame(static_cast<uint32_t>(i));
    ASSERT_TRUE((*encoder)->SendFrame(i < count ? &frame : nullptr).ok());
    EncodedFrame coded;
    while ((*encoder)->ReceiveFrame(&coded).ok()) frames.push_back(std::move(coded));
  }
  ASSERT_EQ(frames.size(), static_cast<size_t>(count));
  auto writer = ArchiveWriter::Open(path, (*encoder)->header());
  ASSERT_TRUE(writer.ok()) << writer.status().message();
  for (const EncodedFrame& f : frames) ASSERT_TRUE((*writer)->Write(f).ok());
  ASSERT_TRUE((*writer)->Close().ok());
}

struct Archive {
  proto::StreamHeader header;
  std::vector<EncodedFrame> frames;
};

Archive ReadArchive(const std::string& path) {
  Archive archive;
  auto reader = ArchiveReader::Open(path);
  EXPECT_TRUE(reader.ok()) << path << ": " << reader.status().message();
  if (!reader.ok()) return archive;
  archive.header = (*reader)->header();
  EncodedFrame frame;
  Status s;
  while ((s = (*reader)->Read(&frame)).ok()) archive.frames.push_back(std::move(frame));
  EXPECT_EQ(s.code(), StatusCode::kEndOfStream) << path << ": " << s.message();
  return archive;
}

// The reference decoder's meshes (PLY bytes by frame index) of `frames` decoded in order;
// every frame must decode.
std::map<uint32_t, std::string> DecodeToPly(const proto::StreamHeader& header,
                                            const std::vector<EncodedFrame>& frames) {
  std::map<uint32_t, std::string> meshes;
  auto decoder = FrameDecoder::Create(header);
  EXPECT_TRUE(decoder.ok()) << decoder.status().message();
  if (!decoder.ok()) return meshes;
  const StreamParams params = StreamParamsFromHeader(header);
  TriangulationOptions triangulation;
  if (header.mesh().max_edge_mm() > 0) triangulation.max_edge_mm = header.mesh().max_edge_mm();
  for (const EncodedFrame& coded : frames) {
    Status sent = (*decoder)->SendFrame(coded);
    EXPECT_TRUE(sent.ok()) << "frame " << coded.header.frame_index() << ": " << sent.message();
    EllipsoidFrame frame;
    while ((*decoder)->ReceiveFrame(&frame).ok()) {
      Result<Mesh> mesh = TriangulateFrame(frame, params.map,
                                           DisplacementQuantiser(params.range_mm), triangulation);
      EXPECT_TRUE(mesh.ok()) << mesh.status().message();
      if (!mesh.ok()) continue;
      Result<std::string> ply = EncodePly(*mesh);
      EXPECT_TRUE(ply.ok());
      if (ply.ok()) meshes[frame.index] = *ply;
    }
  }
  return meshes;
}

std::map<uint32_t, std::string> PlyFiles(const std::filesystem::path& dir) {
  std::map<uint32_t, std::string> meshes;
  for (const auto& entry : std::filesystem::directory_iterator(dir)) {
    const std::string name = entry.path().filename().string();
    if (name.rfind("frame_", 0) != 0 || entry.path().extension() != ".ply") continue;
    meshes[static_cast<uint32_t>(std::stoul(name.substr(6, 6)))] = ReadBytes(entry.path());
  }
  return meshes;
}

// The relayed frames equal the published ones from `first` on: every packet and header.
void ExpectSamePackets(const Archive& published, const Archive& relayed, size_t first) {
  ASSERT_EQ(relayed.frames.size() + first, published.frames.size());
  for (size_t k = 0; k < relayed.frames.size(); ++k) {
    const EncodedFrame& a = published.frames[first + k];
    const EncodedFrame& b = relayed.frames[k];
    EXPECT_EQ(HeaderBytes(b.header), HeaderBytes(a.header)) << "frame " << first + k;
    EXPECT_EQ(b.displacement, a.displacement) << "frame " << first + k;
    EXPECT_EQ(b.texture, a.texture) << "frame " << first + k;
    EXPECT_EQ(b.mask, a.mask) << "frame " << first + k;
  }
}

class LossyRelayTest : public ::testing::Test {
 protected:
  void SetUp() override {
    auto s = server::Server::Create(TestOptions());
    ASSERT_TRUE(s.ok());
    server_ = std::move(*s);
    ASSERT_TRUE(server_->Start().ok());
    address_ = "127.0.0.1:" + std::to_string(server_->port());
    // One folder per test and process: ctest may run the tests side by side.
    tmp_ = std::filesystem::path(::testing::TempDir()) /
           ("facecast_lossy_relay_" +
            std::string(::testing::UnitTest::GetInstance()->current_test_info()->name()) + "_" +
            std::to_string(::getpid()));
    std::filesystem::remove_all(tmp_);
    std::filesystem::create_directories(tmp_);
  }
  void TearDown() override {
    server_->Stop();
    std::filesystem::remove_all(tmp_);
  }
  double Metric(const std::string& series) { return MetricValue(server_->MetricsText(), series); }
  int Publish(const std::string& room, const std::string& source) {
    return Invoke(tools::RunPublish, {"publish", "--server", address_, "--room", room, "--token",
                                      Token(room, proto::ROLE_PUBLISH), "--source", source});
  }
  // Subscribes until the publisher ends the stream (60 s at most, so a subscriber that
  // missed the stream fails the test instead of hanging it); `mode` is --archive or --out.
  int Subscribe(const std::string& room, const std::string& mode, const std::string& target) {
    return Invoke(tools::RunSubscribe, {"subscribe", "--server", address_, "--room", room,
                                        "--token", Token(room, proto::ROLE_SUBSCRIBE), "--seconds",
                                        "60", "--until-end", mode, target});
  }

  std::unique_ptr<server::Server> server_;
  std::string address_;
  std::filesystem::path tmp_;
};

TEST_F(LossyRelayTest, PacketsAndMeshesSurviveTheRelay) {
  const std::string source = (tmp_ / "source.mkv").string();
  const std::string relayed_path = (tmp_ / "relayed.mkv").string();
  const std::filesystem::path meshes_dir = tmp_ / "meshes";
  WriteLossyArchive(source, 30, 10);
  const Archive published = ReadArchive(source);
  ASSERT_EQ(published.frames.size(), 30u);
  // It is the lossy mode: windowed displacement with its mask track, lossy texture.
  ASSERT_EQ(published.header.quantisation().packing(), proto::DISPLACEMENT_PACKING_WINDOWED);
  ASSERT_TRUE(published.header.has_mask());
  ASSERT_FALSE(published.header.texture().lossless());
  for (const EncodedFrame& f : published.frames) ASSERT_FALSE(f.mask.empty());

  int archive_rc = -1, meshes_rc = -1;
  std::thread archive_subscriber(
      [&] { archive_rc = Subscribe("lossy", "--archive", relayed_path); });
  std::thread mesh_subscriber(
      [&] { meshes_rc = Subscribe("lossy", "--out", meshes_dir.string()); });
  ASSERT_TRUE(WaitUntil([&] { return Metric("facecast_subscribers") == 2; }));
  EXPECT_EQ(Publish("lossy", source), 0);
  archive_subscriber.join();  // both exit at the publisher's EndOfStream
  mesh_subscriber.join();
  EXPECT_EQ(archive_rc, 0);
  EXPECT_EQ(meshes_rc, 0);

  const Archive relayed = ReadArchive(relayed_path);
  EXPECT_EQ(relayed.header.SerializeAsString(), published.header.SerializeAsString());
  ExpectSamePackets(published, relayed, 0);

  const std::map<uint32_t, std::string> direct = DecodeToPly(published.header, published.frames);
  const std::map<uint32_t, std::string> received = PlyFiles(meshes_dir);
  ASSERT_EQ(direct.size(), 30u);
  ASSERT_EQ(received.size(), direct.size());
  for (const auto& [index, ply] : direct) {
    ASSERT_TRUE(received.count(index)) << "frame " << index;
    EXPECT_GT(ply.size(), 1000u);
    EXPECT_TRUE(received.at(index) == ply) << "mesh of frame " << index << " differs";
  }
}

TEST_F(LossyRelayTest, LateJoinerStartsAtAKeyframeAndDecodes) {
  const std::string source = (tmp_ / "source.mkv").string();
  const std::string late_path = (tmp_ / "late.mkv").string();
  const std::filesystem::path late_dir = tmp_ / "late";
  constexpr int kFrames = 60, kGop = 10;  // 2.4 s at 25 fps
  WriteLossyArchive(source, kFrames, kGop);
  const Archive published = ReadArchive(source);
  ASSERT_EQ(published.frames.size(), static_cast<size_t>(kFrames));

  int publish_rc = -1;
  std::thread publisher([&] { publish_rc = Publish("late", source); });
  // Join mid-stream, inside a GOP (frame 15 or so of 60, keyframes every 10).
  ASSERT_TRUE(WaitUntil([&] { return Metric("facecast_received_frames_total") >= 15; }));
  int archive_rc = -1, meshes_rc = -1;
  std::thread archive_subscriber([&] { archive_rc = Subscribe("late", "--archive", late_path); });
  std::thread mesh_subscriber([&] { meshes_rc = Subscribe("late", "--out", late_dir.string()); });
  publisher.join();
  archive_subscriber.join();
  mesh_subscriber.join();
  EXPECT_EQ(publish_rc, 0);
  EXPECT_EQ(archive_rc, 0);
  EXPECT_EQ(meshes_rc, 0);

  const Archive late = ReadArchive(late_path);
  ASSERT_FALSE(late.frames.empty());
  const uint32_t first = late.frames.front().header.frame_index();
  EXPECT_GT(first, 0u) << "the subscriber joined mid-stream";
  EXPECT_TRUE(late.frames.front().header.keyframe()) << "first frame " << first;
  EXPECT_EQ(first % kGop, 0u);
  ExpectSamePackets(published, late, first);
  // The late archive decodes on its own, frame for frame like the whole archive's decode.
  const std::map<uint32_t, std::string> direct = DecodeToPly(published.header, published.frames);
  const std::map<uint32_t, std::string> from_late = DecodeToPly(late.header, late.frames);
  EXPECT_EQ(from_late.size(), late.frames.size());
  for (const auto& [index, ply] : from_late)
    EXPECT_TRUE(ply == direct.at(index)) << "frame " << index;

  // The decoding subscriber wrote every frame from its own first keyframe on.
  const std::map<uint32_t, std::string> received = PlyFiles(late_dir);
  ASSERT_FALSE(received.empty());
  const uint32_t mesh_first = received.begin()->first;
  EXPECT_GT(mesh_first, 0u);
  EXPECT_EQ(mesh_first % kGop, 0u);
  EXPECT_EQ(received.size(), kFrames - mesh_first);
  for (const auto& [index, ply] : received)
    EXPECT_TRUE(ply == direct.at(index)) << "frame " << index;
}

}  // namespace
}  // namespace facecast::client
