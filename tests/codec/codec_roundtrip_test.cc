// Encoder -> decoder round trips: bit-exact for every lossless codec combination, keyframes
// every gop frames and on request, option and parameter validation.
#include <gtest/gtest.h>

#include <string>
#include <tuple>

#include "codec_test_util.h"

namespace facecast {
namespace {

using testing::Decode;
using testing::Encode;
using testing::HeadOptions;
using testing::MakeFrames;
using testing::ParamsFor;
using testing::SameFrame;

constexpr VideoCodec kLossless[] = {VideoCodec::kFfv1, VideoCodec::kH264Rgb, VideoCodec::kHevc};

class CodecRoundTrip : public ::testing::TestWithParam<std::tuple<VideoCodec, VideoCodec>> {};

TEST_P(CodecRoundTrip, LosslessIsBitExact) {
  const auto [displacement_codec, texture_codec] = GetParam();
  const ProceduralHeadOptions head = HeadOptions(64, 128);
  const std::vector<EllipsoidFrame> frames = MakeFrames(head, 5);
  EncoderOptions options;
  options.displacement_codec = displacement_codec;
  options.texture_codec = texture_codec;
  options.gop_size = 3;
  proto::StreamHeader header;
  const std::vector<EncodedFrame> coded = Encode(ParamsFor(head), options, frames, &header);
  ASSERT_EQ(coded.size(), frames.size());
  EXPECT_TRUE(ValidateStreamHeader(header).ok());
  EXPECT_EQ(header.displacement().codec(), ToProtoCodec(displacement_codec));
  EXPECT_EQ(header.texture().codec(), ToProtoCodec(texture_codec));
  for (size_t k = 0; k < coded.size(); ++k) {
    EXPECT_EQ(coded[k].header.pts(), static_cast<int64_t>(k));
    EXPECT_FALSE(coded[k].displacement.empty());
    EXPECT_FALSE(coded[k].texture.empty());
  }
  const std::vector<EllipsoidFrame> decoded = Decode(header, coded);
  ASSERT_EQ(decoded.size(), frames.size());
  for (size_t k = 0; k < frames.size(); ++k) EXPECT_TRUE(SameFrame(frames[k], decoded[k]));
}

std::string CombinationName(
    const ::testing::TestParamInfo<std::tuple<VideoCodec, VideoCodec>>& info) {
  return std::string(VideoCodecName(std::get<0>(info.param))) + "_" +
         VideoCodecName(std::get<1>(info.param));
}

INSTANTIATE_TEST_SUITE_P(AllLosslessCombinations, CodecRoundTrip,
                         ::testing::Combine(::testing::ValuesIn(kLossless),
                                            ::testing::ValuesIn(kLossless)),
                         CombinationName);

TEST(CodecEncoder, DeterministicOutput) {
  const ProceduralHeadOptions head = HeadOptions(32, 64);
  const std::vector<EllipsoidFrame> frames = MakeFrames(head, 3);
  EncoderOptions options;
  options.displacement_codec = VideoCodec::kFfv1;
  proto::StreamHeader h1, h2;
  const std::vector<EncodedFrame> a = Encode(ParamsFor(head), options, frames, &h1);
  const std::vector<EncodedFrame> b = Encode(ParamsFor(head), options, frames, &h2);
  ASSERT_EQ(a.size(), b.size());
  EXPECT_EQ(h1.SerializeAsString(), h2.SerializeAsString());
  for (size_t k = 0; k < a.size(); ++k) {
    EXPECT_EQ(a[k].displacement, b[k].displacement);
    EXPECT_EQ(a[k].texture, b[k].texture);
  }
}

TEST(CodecEncoder, KeyframesEveryGopFrames) {
  const ProceduralHeadOptions head = HeadOptions(32, 64);
  const std::vector<EllipsoidFrame> frames = MakeFrames(head, 10);
  for (VideoCodec codec : {VideoCodec::kH264Rgb, VideoCodec::kHevc}) {
    EncoderOptions options;
    options.displacement_codec = codec;
    options.texture_codec = codec;
    options.gop_size = 4;
    proto::StreamHeader header;
    const std::vector<EncodedFrame> coded = Encode(ParamsFor(head), options, frames, &header);
    ASSERT_EQ(coded.size(), 10u);
    EXPECT_EQ(header.gop_size(), 4u);
    for (size_t k = 0; k < coded.size(); ++k)
      EXPECT_EQ(coded[k].header.keyframe(), k % 4 == 0) << VideoCodecName(codec) << " frame " << k;
  }
  // FFV1 is intra only: with it on both tracks every frame is a keyframe.
  EncoderOptions intra;
  intra.displacement_codec = VideoCodec::kFfv1;
  intra.texture_codec = VideoCodec::kFfv1;
  intra.gop_size = 4;
  const std::vector<EncodedFrame> coded = Encode(ParamsFor(head), intra, frames, nullptr);
  ASSERT_EQ(coded.size(), 10u);
  for (const EncodedFrame& frame : coded) EXPECT_TRUE(frame.header.keyframe());
}

TEST(CodecEncoder, RequestKeyframeMakesTheNextFrameIntra) {
  const ProceduralHeadOptions head = HeadOptions(32, 64);
  const std::vector<EllipsoidFrame> frames = MakeFrames(head, 8);
  EncoderOptions options;
  options.gop_size = 100;
  Result<std::unique_ptr<FrameEncoder>> encoder = FrameEncoder::Create(ParamsFor(head), options);
  ASSERT_TRUE(encoder.ok()) << encoder.status().message();
  std::vector<EncodedFrame> coded;
  for (size_t k = 0; k < frames.size(); ++k) {
    if (k == 5) (*encoder)->RequestKeyframe();
    ASSERT_TRUE((*encoder)->SendFrame(&frames[k]).ok());
    EncodedFrame out;
    while ((*encoder)->ReceiveFrame(&out).ok()) coded.push_back(std::move(out));
  }
  ASSERT_TRUE((*encoder)->SendFrame(nullptr).ok());
  EncodedFrame out;
  while ((*encoder)->ReceiveFrame(&out).ok()) coded.push_back(std::move(out));
  ASSERT_EQ(coded.size(), 8u);
  for (size_t k = 0; k < coded.size(); ++k)
    EXPECT_EQ(coded[k].header.keyframe(), k == 0 || k == 5) << "frame " << k;
  // The requested keyframe really is a random access point: a fresh decoder starts there.
  const std::vector<EncodedFrame> tail(coded.begin() + 5, coded.end());
  const std::vector<EllipsoidFrame> decoded = Decode((*encoder)->header(), tail);
  ASSERT_EQ(decoded.size(), 3u);
  for (size_t k = 0; k < decoded.size(); ++k) EXPECT_TRUE(SameFrame(frames[5 + k], decoded[k]));
  // After the flush no more frames are accepted.
  EXPECT_FALSE((*encoder)->SendFrame(&frames[0]).ok());
  EXPECT_EQ((*encoder)->ReceiveFrame(&out).code(), StatusCode::kEndOfStream);
}

TEST(CodecEncoder, RejectsFramesOfTheWrongSize) {
  const ProceduralHeadOptions head = HeadOptions(32, 64);
  Result<std::unique_ptr<FrameEncoder>> encoder = FrameEncoder::Create(ParamsFor(head), {});
  ASSERT_TRUE(encoder.ok());
  EllipsoidFrame frame = MakeFrames(head, 1)[0];
  EllipsoidFrame wrong_map = frame;
  wrong_map.displacement = ImageRgb8(16, 16);
  Status s = (*encoder)->SendFrame(&wrong_map);
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("32x32"), std::string::npos) << s.message();
  EllipsoidFrame wrong_texture = frame;
  wrong_texture.texture = ImageRgb8(65, 64);
  EXPECT_EQ((*encoder)->SendFrame(&wrong_texture).code(), StatusCode::kInvalidArgument);
  EllipsoidFrame bad_ellipsoid = frame;
  bad_ellipsoid.ellipsoid.axis2 = bad_ellipsoid.ellipsoid.axis1;
  EXPECT_FALSE((*encoder)->SendFrame(&bad_ellipsoid).ok());
  // The encoder is still usable.
  EXPECT_TRUE((*encoder)->SendFrame(&frame).ok());
}

TEST(CodecOptions, ValidationAndParsing) {
  EXPECT_TRUE(EncoderOptions{}.Validate().ok());
  EncoderOptions o;
  o.texture_codec = VideoCodec::kH264;
  EXPECT_FALSE(o.Validate().ok());
  o = {};
  o.gop_size = 0;
  EXPECT_FALSE(o.Validate().ok());
  o = {};
  o.threads = 0;
  EXPECT_FALSE(o.Validate().ok());
  o = {};
  o.preset = "warp";
  EXPECT_NE(o.Validate().message().find("warp"), std::string::npos);
  o = {};
  o.mesh_max_edge_mm = 0;
  EXPECT_FALSE(o.Validate().ok());

  for (const char* name : {"ffv1", "x264rgb", "x265", "hevc", "x264"})
    EXPECT_TRUE(ParseVideoCodec(name).ok());
  const Result<VideoCodec> bad = ParseVideoCodec("mpeg2");
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("mpeg2"), std::string::npos);
  for (VideoCodec c : kLossless) {
    Result<VideoCodec> back = FromProtoCodec(ToProtoCodec(c));
    ASSERT_TRUE(back.ok());
    EXPECT_EQ(*back, c);
    EXPECT_EQ(ParseVideoCodec(VideoCodecName(c)).value(), c);
  }
  EXPECT_FALSE(FromProtoCodec(proto::CODEC_UNSPECIFIED).ok());
  EXPECT_FALSE(FromProtoCodec(proto::CODEC_AV1).ok());

  StreamParams p;
  EXPECT_TRUE(p.Validate().ok());
  p.frame_rate_num = 0;
  EXPECT_FALSE(p.Validate().ok());
  p = {};
  p.frame_rate_num = 100000;
  EXPECT_FALSE(p.Validate().ok());
  p = {};
  p.texture_width = 1;
  EXPECT_FALSE(p.Validate().ok());
  p = {};
  p.range_mm = 0;
  EXPECT_FALSE(p.Validate().ok());
  EXPECT_FALSE(FrameEncoder::Create(p, {}).ok());
}

TEST(CodecOptions, StreamParamsSurviveTheHeader) {
  StreamParams p;
  p.map.width = 40;
  p.map.height = 30;
  p.map.alpha = 1.25;
  p.range_mm = 300;
  p.texture_width = 80;
  p.texture_height = 60;
  p.frame_rate_num = 30000;
  p.frame_rate_den = 1001;
  const proto::StreamHeader header = MakeStreamHeader(p, {});
  EXPECT_TRUE(ValidateStreamHeader(header).ok()) << ValidateStreamHeader(header).message();
  const StreamParams back = StreamParamsFromHeader(header);
  EXPECT_EQ(back.map.width, 40);
  EXPECT_EQ(back.map.height, 30);
  EXPECT_EQ(back.map.alpha, 1.25);
  EXPECT_EQ(back.range_mm, 300);
  EXPECT_EQ(back.texture_width, 80);
  EXPECT_EQ(back.texture_height, 60);
  EXPECT_EQ(back.frame_rate_num, 30000);
  EXPECT_EQ(back.frame_rate_den, 1001);
  EXPECT_EQ(header.units(), "mm");
  EXPECT_EQ(header.format_version(), static_cast<uint32_t>(proto::FORMAT_VERSION_CURRENT));
}

}  // namespace
}  // namespace facecast
