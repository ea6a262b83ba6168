// facecast bench mask: the validity-mask codecs of lossy streams side by side on the masks
// of an archive (docs/mask-coding.md): kbit/s and encode/decode CPU time per frame.
#include <algorithm>
#include <cstdio>
#include <iostream>

#include "args.h"
#include "commands.h"
#include "facecast/codec/archive.h"
#include "facecast/codec/decoder.h"
#include "facecast/codec/experiments.h"

namespace facecast::tools {

int RunBenchMask(int argc, char** argv) {
  std::vector<FlagSpec> flags = {{"gop", "N", "frames from one keyframe to the next", "25"},
                                 {"frames", "N", "masks to code at most", "100000"},
                                 {"stabilise", "N",
                                  "first replace each mask by the majority of the masks "
                                  "N frames either side (a temporally stable mask)",
                                  "0"},
                                 {"json", "", "print the figures as JSON", ""}};
  Args args("bench mask", "ARCHIVE.mkv [--gop N] [--json]",
            "Decodes the archive, takes every frame's validity mask (packed code != 0) and\n"
            "codes the sequence with each mask codec: lossless H.264 (x264 qp 0, gray), FFV1\n"
            "(gray) and the bi-level coder intra only or with temporal context, each with and\n"
            "without typical-row prediction. Every decoded mask is checked against its input.\n"
            "Times are CPU time of this single thread, per frame.",
            flags);
  bool done = false;
  const int code = ParseOrExit(&args, argc, argv, &done);
  if (done) return code;
  if (args.positionals().size() != 1)
    return Fail("bench mask", InvalidArgument("expected one archive"));
  Result<int> gop = args.GetInt("gop", 1, 10000);
  if (!gop.ok()) return Fail("bench mask", gop.status());
  Result<int> limit = args.GetInt("frames", 1, 100000);
  if (!limit.ok()) return Fail("bench mask", limit.status());
  Result<int> stabilise = args.GetInt("stabilise", 0, 50);
  if (!stabilise.ok()) return Fail("bench mask", stabilise.status());
  Result<std::unique_ptr<ArchiveReader>> reader = ArchiveReader::Open(args.positionals()[0]);
  if (!reader.ok()) return Fail("bench mask", reader.status());
  const proto::StreamHeader& header = (*reader)->header();
  Result<std::unique_ptr<FrameDecoder>> decoder = FrameDecoder::Create(header);
  if (!decoder.ok()) return Fail("bench mask", decoder.status());
  std::vector<std::vector<uint8_t>> masks;
  int width = 0, height = 0;
  auto collect = [&]() -> Status {
    for (;;) {
      EllipsoidFrame frame;
      const Status s = (*decoder)->ReceiveFrame(&frame);
      if (s.code() == StatusCode::kNeedMoreInput) return Status::Ok();
      FACECAST_RETURN_IF_ERROR(s);
      width = frame.displacement.width;
      height = frame.displacement.height;
      std::vector<uint8_t> m(frame.displacement.pixels.size() / 3);
      for (size_t k = 0; k < m.size(); ++k) {
        const uint8_t* p = &frame.displacement.pixels[3 * k];
        m[k] = (p[0] | p[1] | p[2]) ? 1 : 0;
      }
      masks.push_back(std::move(m));
    }
  };
  while (static_cast<int>(masks.size()) < *limit) {
    EncodedFrame coded;
    const Status s = (*reader)->Read(&coded);
    if (s.code() == StatusCode::kEndOfStream) break;
    if (!s.ok()) return Fail("bench mask", s);
    if (Status d = (*decoder)->SendFrame(coded); !d.ok()) return Fail("bench mask", d);
    if (Status c = collect(); !c.ok()) return Fail("bench mask", c);
  }
  if (masks.empty()) return Fail("bench mask", InvalidData("the archive has no frames"));
  if (static_cast<int>(masks.size()) > *limit) masks.resize(static_cast<size_t>(*limit));
  if (*stabilise > 0) {
    const std::vector<std::vector<uint8_t>> source = masks;
    const int count = static_cast<int>(source.size());
    for (int k = 0; k < count; ++k) {
      const int first = std::max(0, k - *stabilise), last = std::min(count - 1, k + *stabilise);
      for (size_t i = 0; i < masks[static_cast<size_t>(k)].size(); ++i) {
        int votes = 0;
        for (int j = first; j <= last; ++j) votes += source[static_cast<size_t>(j)][i];
        masks[static_cast<size_t>(k)][i] = 2 * votes > last - first + 1 ? 1 : 0;
      }
    }
  }
  const int fps_num = header.frame_rate().num(), fps_den = header.frame_rate().den();
  const double seconds = static_cast<double>(masks.size()) * fps_den / fps_num;
  double valid = 0;
  for (const auto& m : masks)
    for (uint8_t v : m) valid += v;
  struct Method {
    const char* name;
    MaskCodec codec;
    bool temporal, tp;
  };
  const Method methods[] = {{"x264 lossless (gray)", MaskCodec::kH264, false, false},
                            {"ffv1 (gray)", MaskCodec::kFfv1, false, false},
                            {"bilevel intra", MaskCodec::kBilevel, false, false},
                            {"bilevel intra + tp", MaskCodec::kBilevel, false, true},
                            {"bilevel temporal", MaskCodec::kBilevel, true, false},
                            {"bilevel temporal + tp", MaskCodec::kBilevel, true, true}};
  JsonObject json;
  json.Add("frames", static_cast<int64_t>(masks.size()))
      .Add("width", width)
      .Add("height", height)
      .Add("gop", *gop)
      .Add("stabilise", *stabilise);
  if (!args.Has("json"))
    std::printf("%zu masks of %dx%d (%.1f%% valid), GOP %d, %.2f s at %d/%d fps\n", masks.size(),
                width, height, 100 * valid / (static_cast<double>(masks.size()) * width * height),
                *gop, seconds, fps_num, fps_den);
  if (!args.Has("json") && *stabilise > 0)
    std::printf("masks stabilised: majority over %d frames either side\n", *stabilise);
  if (!args.Has("json"))
    std::printf("%-24s %10s %12s %11s %11s %6s\n", "codec", "kbit/s", "key bytes", "enc ms/fr",
                "dec ms/fr", "exact");
  bool all_exact = true;
  for (const Method& m : methods) {
    Result<MaskCodingResult> r = MeasureMaskCoding(masks, width, height, m.codec, m.temporal, m.tp,
                                                   *gop, (fps_num + fps_den / 2) / fps_den);
    if (!r.ok()) return Fail("bench mask", r.status().WithContext(m.name));
    all_exact &= r->exact;
    const double kbps = static_cast<double>(r->bytes) * 8 / seconds / 1000;
    if (args.Has("json"))
      json.AddRaw(m.name, JsonObject()
                              .Add("kbit_per_s", kbps)
                              .Add("keyframe_bytes", r->keyframe_bytes)
                              .Add("encode_ms_per_frame", r->encode_ms)
                              .Add("decode_ms_per_frame", r->decode_ms)
                              .Add("exact", r->exact)
                              .str());
    else
      std::printf("%-24s %10.1f %12lld %11.2f %11.2f %6s\n", m.name, kbps,
                  static_cast<long long>(r->keyframe_bytes), r->encode_ms, r->decode_ms,
                  r->exact ? "yes" : "NO");
  }
  if (args.Has("json")) std::cout << json.str() << "\n";
  return all_exact ? 0 : 1;
}

}  // namespace facecast::tools
