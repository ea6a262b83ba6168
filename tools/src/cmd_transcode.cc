// facecast transcode: re-codes an archive with other encoder settings (e.g. a lossless capture
// into a lossy distribution stream) and measures what the new coding costs and loses.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <iostream>
#include <string>
#include <vector>

#include "args.h"
#include "commands.h"
#include "encoder_flags.h"
#include "facecast/capture/analysis/denoise.h"
#include "facecast/codec/archive.h"
#include "facecast/codec/encoder.h"
#include "facecast/codec/options.h"
#include "facecast/model/metrics.h"
#include "pipeline.h"

namespace facecast::tools {
namespace {

// Frames held in memory (about 1 MB each at 256² maps and 512² textures).
constexpr int kMaxTranscodeFrames = 1500;

struct ArchiveContents {
  proto::StreamHeader header;
  std::vector<EllipsoidFrame> frames;
  AudioSource audio;
  bool has_audio = false;
};

Result<ArchiveContents> ReadArchive(const std::string& path) {
  ArchiveContents contents;
  Status status = DecodeArchive(
      path,
      [&](const proto::StreamHeader& header, EllipsoidFrame&& frame) -> Status {
        if (contents.frames.empty()) contents.header = header;
        if (contents.frames.size() >= static_cast<size_t>(kMaxTranscodeFrames))
          return ResourceExhausted(path + " has more than " + std::to_string(kMaxTranscodeFrames) +
                                   " frames; transcode it in parts");
        contents.frames.push_back(std::move(frame));
        return Status::Ok();
      },
      nullptr, nullptr);
  if (!status.ok()) return status.WithContext(path);
  if (contents.frames.empty()) return InvalidData(path + " holds no complete frame");
  // The audio packets travel on unchanged (re-coding Opus would lose quality for nothing).
  Result<std::unique_ptr<ArchiveReader>> reader = ArchiveReader::Open(path);
  if (!reader.ok()) return reader.status();
  if ((*reader)->header().has_audio()) {
    contents.has_audio = true;
    contents.audio.track = (*reader)->header().audio();
    EncodedFrame frame;
    while ((*reader)->Read(&frame).ok())
      for (AudioPacket& packet : frame.audio) contents.audio.packets.push_back(std::move(packet));
  }
  return contents;
}

/// Texture PSNR (dB) over all pixels of all frames; 99 when identical.
double TexturePsnr(const std::vector<EllipsoidFrame>& decoded,
                   const std::vector<EllipsoidFrame>& reference) {
  ImageError error;
  for (size_t t = 0; t < decoded.size() && t < reference.size(); ++t)
    error.Add(decoded[t].texture, reference[t].texture);
  return error.samples() ? error.psnr_db() : 99;
}

}  // namespace

int RunTranscode(int argc, char** argv) {
  std::vector<FlagSpec> flags = {
      {"output", "ARCHIVE", "archive to write (also -o)", ""},
      {"json", "", "print the figures as JSON", ""},
      {"denoise", "", "denoise before coding (motion-adaptive filter of maps and textures)", ""},
  };
  AppendEncoderFlags(&flags);
  Args args("transcode", "IN.mkv -o OUT.mkv [coder options]",
            "Decodes an archive and codes its frames again with the given encoder settings (for\n"
            "example a lossless capture into a lossy stream at --bitrate 300k), audio packets\n"
            "unchanged. Then decodes the new archive and prints its rate per track (kbit/s at the\n"
            "stream's frame rate), the displacement coding error against the input (RMS and max\n"
            "over pixels valid in both, mm), the pixels whose validity changed, and the texture\n"
            "PSNR against the input (dB). --denoise filters the decoded frames first\n"
            "(DenoiseSequence: the motion-adaptive spatio-temporal filter of the maps and the\n"
            "temporal texture filter; the input should be registered, e.g. by facecast register);\n"
            "the errors are then measured against the input before denoising.",
            flags);
  bool done = false;
  const int code = ParseOrExit(&args, argc, argv, &done);
  if (done) return code;
  if (args.positionals().size() != 1 || args.Get("output").empty())
    return Fail("transcode", InvalidArgument("expected one input archive and -o OUT.mkv"));
  const std::string in = args.positionals()[0], out = args.Get("output");
  if (in == out)
    return Fail("transcode", InvalidArgument("the output must not overwrite the input"));
  // Encoder settings are checked before any decoding work.
  Result<EncoderOptions> options = EncoderOptionsFromArgs(args);
  if (!options.ok()) return Fail("transcode", options.status());
  Result<ArchiveContents> input = ReadArchive(in);
  if (!input.ok()) return Fail("transcode", input.status());
  const StreamParams params = StreamParamsFromHeader(input->header);
  std::vector<EllipsoidFrame> to_code = input->frames;
  if (args.Has("denoise")) {
    const DisplacementQuantiser q(params.range_mm);
    std::vector<DenoiseFrame> frames;
    for (const EllipsoidFrame& f : to_code) frames.push_back({q.Unpack(f.displacement), f.texture});
    Result<std::vector<DenoiseFrame>> clean = DenoiseSequence(frames, DenoiseOptions{});
    if (!clean.ok()) return Fail("transcode", clean.status().WithContext("denoising"));
    for (size_t t = 0; t < to_code.size(); ++t) {
      to_code[t].displacement = q.Pack((*clean)[t].map);
      to_code[t].texture = std::move((*clean)[t].texture);
    }
  }
  EncodeStats stats;
  const double start = ThreadCpuSeconds();
  Status written = EncodeToArchive(
      params, *options, static_cast<int>(input->frames.size()),
      [&](int k) -> Result<EllipsoidFrame> { return to_code[k]; }, out, &stats,
      input->has_audio ? &input->audio : nullptr);
  const double encode_cpu = ThreadCpuSeconds() - start;
  if (!written.ok()) return Fail("transcode", written);
  if (const std::string note =
          QualityShortfallNote(*options, stats.final,
                               params.frame_rate_num / static_cast<double>(params.frame_rate_den));
      !note.empty())
    std::fprintf(stderr, "facecast transcode: %s\n", note.c_str());
  Result<ArchiveContents> output = ReadArchive(out);
  if (!output.ok()) return Fail("transcode", output.status().WithContext("reading back"));
  if (output->frames.size() != input->frames.size())
    return Fail("transcode",
                Internal("wrote " + std::to_string(input->frames.size()) + " frames, read back " +
                         std::to_string(output->frames.size())));
  const DisplacementQuantiser in_q(params.range_mm);
  const DisplacementQuantiser out_q(StreamParamsFromHeader(output->header).range_mm);
  MapError error;
  for (size_t t = 0; t < input->frames.size(); ++t)
    error.Accumulate(out_q.Unpack(output->frames[t].displacement),
                     in_q.Unpack(input->frames[t].displacement));
  error.Finish();
  const double psnr = TexturePsnr(output->frames, input->frames);
  const double fps = params.frame_rate_num / static_cast<double>(params.frame_rate_den);
  const double seconds = input->frames.size() / fps;
  auto kbps = [seconds](int64_t bytes) { return bytes * 8 / seconds / 1000; };
  const int64_t total = stats.displacement_bytes + stats.mask_bytes + stats.texture_bytes +
                        stats.metadata_bytes + stats.audio_bytes;
  if (args.Has("json")) {
    std::cout << JsonObject()
                     .Add("frames", static_cast<int>(input->frames.size()))
                     .Add("displacement_kbps", kbps(stats.displacement_bytes))
                     .Add("mask_kbps", kbps(stats.mask_bytes))
                     .Add("texture_kbps", kbps(stats.texture_bytes))
                     .Add("metadata_kbps", kbps(stats.metadata_bytes))
                     .Add("audio_kbps", kbps(stats.audio_bytes))
                     .Add("total_kbps", kbps(total))
                     .Add("max_2s_kbps", MaxWindowBitRate(stats.frame_bits, fps, 2) / 1000)
                     .Add("displacement_rms_mm", error.rms_mm)
                     .Add("displacement_max_mm", error.max_mm)
                     .Add("mask_mismatches", error.mask_mismatches)
                     .Add("texture_psnr_db", psnr)
                     .Add("encode_fps", input->frames.size() / std::max(encode_cpu, 1e-9))
                     .str()
              << "\n";
    return 0;
  }
  std::printf("transcode: %zu frames %s -> %s (%.1f frames/s encoding, process CPU)\n",
              input->frames.size(), in.c_str(), out.c_str(),
              input->frames.size() / std::max(encode_cpu, 1e-9));
  std::printf(
      "kbit/s: displacement %.1f, mask %.1f, texture %.1f, headers %.1f, audio %.1f, total %.1f "
      "(worst 2 s window, video and headers: %.1f)\n",
      kbps(stats.displacement_bytes), kbps(stats.mask_bytes), kbps(stats.texture_bytes),
      kbps(stats.metadata_bytes), kbps(stats.audio_bytes), kbps(total),
      MaxWindowBitRate(stats.frame_bits, fps, 2) / 1000);
  std::printf(
      "displacement error vs input: RMS %.4f mm, max %.3f mm, %lld pixels changed validity\n",
      error.rms_mm, error.max_mm, static_cast<long long>(error.mask_mismatches));
  std::printf("texture PSNR vs input: %.2f dB\n", psnr);
  return 0;
}

}  // namespace facecast::tools
