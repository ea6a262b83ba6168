// libFuzzer target: the live-stream framing. The first input byte picks the chunk size the
// rest is fed to an EnvelopeParser in; every StreamHeader is validated and opens a decoder,
// every FramePacket after it is decoded, every other message must re-frame identically.
#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <memory>

#include "facecast/codec/decoder.h"
#include "facecast/codec/framing.h"
#include "facecast/codec/options.h"

namespace {
constexpr uint32_t kMaxMessageBytes = 1u << 20;
constexpr int kMaxDecodedFrames = 16;
}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace facecast;
  if (size < 1) return 0;
  const size_t chunk = 1 + data[0] % 64 * (data[0] >= 128 ? 37 : 1);
  EnvelopeParser parser(kMaxMessageBytes);
  std::unique_ptr<FrameDecoder> decoder;
  int decoded = 0;
  for (size_t at = 1; at < size; at += chunk) {
    parser.Feed(data + at, std::min(chunk, size - at));
    for (;;) {
      proto::Envelope envelope;
      const Status status = parser.Next(&envelope);
      if (status.code() == StatusCode::kNeedMoreInput) break;
      if (!status.ok()) {
        // The parser is now failed for good.
        if (parser.Next(&envelope).ok()) __builtin_trap();
        return 0;
      }
      switch (envelope.body_case()) {
        case proto::Envelope::kStreamHeader: {
          decoder.reset();
          if (!ValidateStreamHeader(envelope.stream_header()).ok()) break;
          Result<std::unique_ptr<FrameDecoder>> created =
              FrameDecoder::Create(envelope.stream_header());
          if (created.ok()) decoder = std::move(*created);
          break;
        }
        case proto::Envelope::kFrame: {
          if (!decoder || decoded >= kMaxDecodedFrames) break;
          ++decoded;
          const EncodedFrame frame = TakeEncodedFrame(envelope.mutable_frame());
          (void)decoder->SendFrame(frame);
          EllipsoidFrame out;
          for (int guard = 0; guard < 32 && decoder->ReceiveFrame(&out).ok(); ++guard) {
          }
          break;
        }
        default: {
          // Control messages survive a re-framing round trip.
          const std::vector<uint8_t> framed = FrameMessage(envelope);
          EnvelopeParser again(kMaxMessageBytes);
          again.Feed(framed.data(), framed.size());
          proto::Envelope copy;
          if (!again.Next(&copy).ok() || copy.SerializeAsString() != envelope.SerializeAsString())
            __builtin_trap();
          break;
        }
      }
    }
  }
  return 0;
}
