// Live-stream framing: length-prefixed Envelopes parsed incrementally.
#include <gtest/gtest.h>

#include <string>
#include <vector>

#include "codec_test_util.h"
#include "facecast/codec/framing.h"

namespace facecast {
namespace {

std::vector<proto::Envelope> SampleMessages() {
  std::vector<proto::Envelope> messages;
  proto::Envelope hello;
  hello.mutable_hello()->set_protocol_version(1);
  hello.mutable_hello()->set_token("secret-token");
  hello.mutable_hello()->set_client_name("test");
  messages.push_back(hello);
  proto::Envelope join;
  join.mutable_join()->set_room("room-1");
  join.mutable_join()->set_role(proto::ROLE_SUBSCRIBE);
  messages.push_back(join);
  StreamParams params;
  params.map.width = 16;
  params.map.height = 16;
  params.texture_width = 32;
  params.texture_height = 32;
  messages.push_back(MakeHeaderEnvelope(MakeStreamHeader(params, {})));
  EncodedFrame frame;
  frame.header.set_pts(7);
  frame.header.set_keyframe(true);
  frame.displacement.assign(300, 0xAB);
  frame.texture.assign(70000, 0x11);  // longer than a 2-byte length
  messages.push_back(MakeFrameEnvelope(frame));
  messages.emplace_back();  // an empty envelope: zero-length body
  proto::Envelope error;
  error.mutable_error()->set_code(proto::Error::CODE_TOO_SLOW);
  error.mutable_error()->set_message("slow");
  messages.push_back(error);
  proto::Envelope request;
  request.mutable_keyframe_request()->set_room("room-1");
  messages.push_back(request);
  return messages;
}

std::vector<uint8_t> Concatenate(const std::vector<proto::Envelope>& messages) {
  std::vector<uint8_t> stream;
  for (const proto::Envelope& m : messages) {
    const std::vector<uint8_t> framed = FrameMessage(m);
    stream.insert(stream.end(), framed.begin(), framed.end());
  }
  return stream;
}

TEST(CodecFraming, FrameMessageLayout) {
  proto::Envelope join;
  join.mutable_join()->set_room("r");
  const std::vector<uint8_t> framed = FrameMessage(join);
  const std::string body = join.SerializeAsString();
  ASSERT_EQ(framed.size(), 4 + body.size());
  EXPECT_EQ(framed[0], 0);
  EXPECT_EQ(framed[1], 0);
  EXPECT_EQ(framed[2], 0);
  EXPECT_EQ(framed[3], body.size());
  EXPECT_EQ(std::string(framed.begin() + 4, framed.end()), body);
  const uint8_t big[4] = {0x01, 0x02, 0x03, 0x04};
  Result<uint32_t> length = ReadFrameLength(big, 0xFFFFFFFFu);
  ASSERT_TRUE(length.ok());
  EXPECT_EQ(*length, 0x01020304u);
  EXPECT_FALSE(ReadFrameLength(big, 0x01020303u).ok());
  EXPECT_TRUE(ReadFrameLength(big, 0x01020304u).ok());
}

TEST(CodecFraming, RoundTripFedByteByByte) {
  const std::vector<proto::Envelope> messages = SampleMessages();
  const std::vector<uint8_t> stream = Concatenate(messages);
  EnvelopeParser parser;
  std::vector<proto::Envelope> parsed;
  for (uint8_t byte : stream) {
    parser.Feed(&byte, 1);
    for (;;) {
      proto::Envelope out;
      const Status s = parser.Next(&out);
      if (s.code() == StatusCode::kNeedMoreInput) break;
      ASSERT_TRUE(s.ok()) << s.message();
      parsed.push_back(std::move(out));
    }
  }
  ASSERT_EQ(parsed.size(), messages.size());
  for (size_t k = 0; k < messages.size(); ++k)
    EXPECT_EQ(parsed[k].SerializeAsString(), messages[k].SerializeAsString()) << k;
  EXPECT_EQ(parsed[3].body_case(), proto::Envelope::kFrame);
  const EncodedFrame frame = TakeEncodedFrame(parsed[3].mutable_frame());
  EXPECT_EQ(frame.header.pts(), 7);
  EXPECT_EQ(frame.displacement, std::vector<uint8_t>(300, 0xAB));
  EXPECT_EQ(frame.texture, std::vector<uint8_t>(70000, 0x11));
  EXPECT_EQ(parsed[4].body_case(), proto::Envelope::BODY_NOT_SET);
  proto::Envelope out;
  EXPECT_EQ(parser.Next(&out).code(), StatusCode::kNeedMoreInput);
}

TEST(CodecFraming, RoundTripInOddChunksAndAllAtOnce) {
  const std::vector<proto::Envelope> one = SampleMessages();
  std::vector<proto::Envelope> messages;
  for (int k = 0; k < 8; ++k) messages.insert(messages.end(), one.begin(), one.end());
  const std::vector<uint8_t> stream = Concatenate(messages);
  for (size_t chunk : {size_t{7}, size_t{4096}, size_t{65537}, stream.size()}) {
    EnvelopeParser parser;
    size_t count = 0;
    for (size_t at = 0; at < stream.size(); at += chunk) {
      parser.Feed(stream.data() + at, std::min(chunk, stream.size() - at));
      proto::Envelope out;
      Status s;
      while ((s = parser.Next(&out)).ok()) {
        ASSERT_LT(count, messages.size());
        ASSERT_EQ(out.SerializeAsString(), messages[count].SerializeAsString()) << count;
        ++count;
      }
      ASSERT_EQ(s.code(), StatusCode::kNeedMoreInput) << s.message();
    }
    EXPECT_EQ(count, messages.size()) << "chunk " << chunk;
  }
}

TEST(CodecFraming, PartialInputNeedsMoreInput) {
  proto::Envelope join;
  join.mutable_join()->set_room("a-room-name");
  const std::vector<uint8_t> framed = FrameMessage(join);
  EnvelopeParser parser;
  proto::Envelope out;
  EXPECT_EQ(parser.Next(&out).code(), StatusCode::kNeedMoreInput);
  parser.Feed(framed.data(), 3);  // part of the length
  EXPECT_EQ(parser.Next(&out).code(), StatusCode::kNeedMoreInput);
  parser.Feed(framed.data() + 3, 4);  // length and part of the body
  EXPECT_EQ(parser.Next(&out).code(), StatusCode::kNeedMoreInput);
  parser.Feed(framed.data() + 7, 0);
  EXPECT_EQ(parser.Next(&out).code(), StatusCode::kNeedMoreInput);
  parser.Feed(framed.data() + 7, framed.size() - 7);
  ASSERT_TRUE(parser.Next(&out).ok());
  EXPECT_EQ(out.join().room(), "a-room-name");
  EXPECT_EQ(parser.Next(&out).code(), StatusCode::kNeedMoreInput);
}

TEST(CodecFraming, OversizedLengthIsRefusedBeforeTheBodyArrives) {
  EnvelopeParser parser(1024);
  const uint8_t huge[4] = {0xFF, 0xFF, 0xFF, 0xFF};
  parser.Feed(huge, 4);
  proto::Envelope out;
  // Only the 4-byte prefix is there: the parser refuses at once instead of waiting for (and
  // buffering) four gigabytes.
  const Status s = parser.Next(&out);
  EXPECT_EQ(s.code(), StatusCode::kInvalidData);
  EXPECT_NE(s.message().find("4294967295"), std::string::npos) << s.message();
  EXPECT_NE(s.message().find("limit"), std::string::npos) << s.message();
  // The stream cannot be resynchronised: later input is refused too.
  proto::Envelope join;
  join.mutable_join()->set_room("r");
  const std::vector<uint8_t> valid = FrameMessage(join);
  parser.Feed(valid.data(), valid.size());
  EXPECT_EQ(parser.Next(&out).code(), StatusCode::kInvalidData);

  // Just above and at the limit.
  EnvelopeParser limited(10);
  const uint8_t eleven[4] = {0, 0, 0, 11};
  limited.Feed(eleven, 4);
  EXPECT_EQ(limited.Next(&out).code(), StatusCode::kInvalidData);
  EnvelopeParser exact(static_cast<uint32_t>(valid.size() - 4));
  exact.Feed(valid.data(), valid.size());
  EXPECT_TRUE(exact.Next(&out).ok());

  // The default limit is 16 MiB.
  EnvelopeParser defaults;
  const uint8_t seventeen_mib[4] = {0x01, 0x10, 0x00, 0x00};
  defaults.Feed(seventeen_mib, 4);
  EXPECT_EQ(defaults.Next(&out).code(), StatusCode::kInvalidData);
}

TEST(CodecFraming, GarbageBodyIsRefused) {
  for (const std::vector<uint8_t>& body :
       {std::vector<uint8_t>{0x0A, 0x7F},        // field 1, length 127 past the end
        std::vector<uint8_t>{0x0F, 0x00, 0x00},  // wire type 7 does not exist
        std::vector<uint8_t>{0x22, 0x05, 0x08},  // stream_header cut short
        std::vector<uint8_t>{0x08, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF,
                             0xFF}}) {  // over-long varint
    std::vector<uint8_t> framed = {0, 0, 0, static_cast<uint8_t>(body.size())};
    framed.insert(framed.end(), body.begin(), body.end());
    EnvelopeParser parser;
    parser.Feed(framed.data(), framed.size());
    proto::Envelope out;
    const Status s = parser.Next(&out);
    EXPECT_EQ(s.code(), StatusCode::kInvalidData) << static_cast<int>(body[0]);
    EXPECT_NE(s.message().find("malformed"), std::string::npos) << s.message();
    EXPECT_EQ(parser.Next(&out).code(), StatusCode::kInvalidData);
  }
}

TEST(CodecFraming, BufferStaysBoundedOverALongStream) {
  // Many messages through one parser: memory use must not grow with the stream (the parser
  // compacts consumed bytes); checked indirectly by parsing 40 MB through a 1 MiB limit.
  EncodedFrame frame;
  frame.displacement.assign(100000, 1);
  frame.texture.assign(100000, 2);
  const std::vector<uint8_t> framed = FrameMessage(MakeFrameEnvelope(frame));
  EnvelopeParser parser(1u << 20);
  size_t count = 0;
  for (int k = 0; k < 200; ++k) {
    // Feed in two parts, the split moving through the message.
    const size_t split = (static_cast<size_t>(k) * 997) % framed.size();
    parser.Feed(framed.data(), split);
    parser.Feed(framed.data() + split, framed.size() - split);
    proto::Envelope out;
    while (parser.Next(&out).ok()) {
      ASSERT_EQ(out.frame().texture().size(), 100000u);
      ++count;
    }
  }
  EXPECT_EQ(count, 200u);
}

}  // namespace
}  // namespace facecast
