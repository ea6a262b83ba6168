// Helpers shared by the codec tests: small procedural-head streams, encode/decode loops,
// temporary folders and frame comparison.
#pragma once

#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <memory>
#include <string>
#include <vector>

#include "facecast/capture/procedural_head.h"
#include "facecast/codec/decoder.h"
#include "facecast/codec/encoder.h"
#include "facecast/codec/options.h"

namespace facecast::testing {

namespace fs = std::filesystem;

inline ProceduralHeadOptions HeadOptions(int map = 64, int texture = 128) {
  ProceduralHeadOptions options;
  options.map.width = map;
  options.map.height = map;
  options.texture_width = texture;
  options.texture_height = texture;
  return options;
}

inline StreamParams ParamsFor(const ProceduralHeadOptions& head) {
  StreamParams params;
  params.map = head.map;
  params.range_mm = head.range_mm;
  params.texture_width = head.texture_width;
  params.texture_height = head.texture_height;
  return params;
}

inline std::vector<EllipsoidFrame> MakeFrames(const ProceduralHeadOptions& head, int count,
                                              uint32_t first = 0) {
  const ProceduralHead generator(head);
  std::vector<EllipsoidFrame> frames;
  for (int k = 0; k < count; ++k)
    frames.push_back(generator.Frame(first + static_cast<uint32_t>(k)));
  return frames;
}

/// Encodes `frames` and flushes; returns the coded frames (or fails the test).
inline std::vector<EncodedFrame> EncodeAll(FrameEncoder* encoder,
                                           const std::vector<EllipsoidFrame>& frames) {
  std::vector<EncodedFrame> out;
  auto drain = [&]() {
    for (;;) {
      EncodedFrame coded;
      const Status s = encoder->ReceiveFrame(&coded);
      if (s.code() == StatusCode::kNeedMoreInput || s.code() == StatusCode::kEndOfStream) return;
      EXPECT_TRUE(s.ok()) << s.message();
      if (!s.ok()) return;
      out.push_back(std::move(coded));
    }
  };
  for (const EllipsoidFrame& frame : frames) {
    const Status s = encoder->SendFrame(&frame);
    EXPECT_TRUE(s.ok()) << s.message();
    drain();
  }
  EXPECT_TRUE(encoder->SendFrame(nullptr).ok());
  drain();
  return out;
}

/// Encodes with fresh encoder; header is returned through `header`.
inline std::vector<EncodedFrame> Encode(const StreamParams& params, const EncoderOptions& options,
                                        const std::vector<EllipsoidFrame>& frames,
                                        proto::StreamHeader* header) {
  Result<std::unique_ptr<FrameEncoder>> encoder = FrameEncoder::Create(params, options);
  EXPECT_TRUE(encoder.ok()) << encoder.status().message();
  if (!encoder.ok()) return {};
  if (header) *header = (*encoder)->header();
  return EncodeAll(encoder->get(), frames);
}

/// Sends every frame to `decoder` and collects what comes out.
inline std::vector<EllipsoidFrame> DecodeAll(FrameDecoder* decoder,
                                             const std::vector<EncodedFrame>& coded) {
  std::vector<EllipsoidFrame> out;
  for (const EncodedFrame& frame : coded) {
    const Status s = decoder->SendFrame(frame);
    EXPECT_TRUE(s.ok()) << "pts " << frame.header.pts() << ": " << s.message();
    for (;;) {
      EllipsoidFrame decoded;
      const Status r = decoder->ReceiveFrame(&decoded);
      if (r.code() == StatusCode::kNeedMoreInput) break;
      EXPECT_TRUE(r.ok()) << r.message();
      if (!r.ok()) break;
      out.push_back(std::move(decoded));
    }
  }
  return out;
}

inline std::vector<EllipsoidFrame> Decode(const proto::StreamHeader& header,
                                          const std::vector<EncodedFrame>& coded) {
  Result<std::unique_ptr<FrameDecoder>> decoder = FrameDecoder::Create(header);
  EXPECT_TRUE(decoder.ok()) << decoder.status().message();
  if (!decoder.ok()) return {};
  return DecodeAll(decoder->get(), coded);
}

/// Bit-exact comparison of maps plus equality of the per-frame metadata.
inline ::testing::AssertionResult SameFrame(const EllipsoidFrame& expected,
                                            const EllipsoidFrame& actual) {
  if (expected.displacement.width != actual.displacement.width ||
      expected.displacement.height != actual.displacement.height ||
      expected.displacement.pixels != actual.displacement.pixels)
    return ::testing::AssertionFailure() << "displacement differs (frame " << expected.index << ")";
  if (expected.texture.width != actual.texture.width ||
      expected.texture.height != actual.texture.height ||
      expected.texture.pixels != actual.texture.pixels)
    return ::testing::AssertionFailure() << "texture differs (frame " << expected.index << ")";
  if (expected.ellipsoid.centre != actual.ellipsoid.centre ||
      expected.ellipsoid.axis1 != actual.ellipsoid.axis1 ||
      expected.ellipsoid.axis2 != actual.ellipsoid.axis2 ||
      expected.ellipsoid.axis3 != actual.ellipsoid.axis3)
    return ::testing::AssertionFailure() << "ellipsoid differs (frame " << expected.index << ")";
  if (expected.pose.rotation != actual.pose.rotation ||
      expected.pose.translation_mm != actual.pose.translation_mm)
    return ::testing::AssertionFailure() << "pose differs (frame " << expected.index << ")";
  if (expected.timestamp_us != actual.timestamp_us || expected.index != actual.index)
    return ::testing::AssertionFailure()
           << "timestamp/index differ (frame " << expected.index << " vs " << actual.index << ")";
  return ::testing::AssertionSuccess();
}

/// A temporary folder removed at scope exit.
class TempDir {
 public:
  TempDir() {
    std::string pattern = (fs::temp_directory_path() / "facecast_codec_XXXXXX").string();
    if (mkdtemp(pattern.data())) path_ = pattern;
  }
  ~TempDir() {
    std::error_code ignored;
    if (!path_.empty()) fs::remove_all(path_, ignored);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  const fs::path& path() const { return path_; }
  std::string File(const std::string& name) const { return (path_ / name).string(); }

 private:
  fs::path path_;
};

inline std::vector<uint8_t> ReadBytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}
inline void WriteBytes(const std::string& path, const std::vector<uint8_t>& bytes) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(reinterpret_cast<const char*>(bytes.data()),
            static_cast<std::streamsize>(bytes.size()));
}

}  // namespace facecast::testing
