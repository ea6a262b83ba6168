// facecast conformance: checks this decoder build against the committed test vectors
// (tests/conformance/vectors), or regenerates them with --generate.
//
// vectors.txt lists one vector per line:
//   vector FILE format_version=V frames=N displacement_md5=H texture_md5=H mesh_md5=H
// where the md5s cover the decoded displacement maps (packed RGB bytes, all frames in order),
// the decoded texture maps, and the reference meshes as binary PLY (EncodePly), all frames.
// Lossy vectors instead record the md5 of the decoded validity mask (which is exact) and
// bounds on the displacement RMS and peak error (mm) and the texture PSNR (dB) against the
// procedural-head frames they were coded from, which the checker regenerates.
#include <openssl/evp.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <memory>
#include <sstream>

#include "args.h"
#include "commands.h"
#include "facecast/capture/procedural_head.h"
#include "facecast/codec/options.h"
#include "pipeline.h"

namespace facecast::tools {
namespace {

class Md5 {
 public:
  Md5() : context_(EVP_MD_CTX_new()) { EVP_DigestInit_ex(context_.get(), EVP_md5(), nullptr); }
  void Update(const void* data, size_t size) { EVP_DigestUpdate(context_.get(), data, size); }
  std::string Hex() {
    unsigned char digest[EVP_MAX_MD_SIZE];
    unsigned int size = 0;
    EVP_DigestFinal_ex(context_.get(), digest, &size);
    std::string hex;
    char byte[3];
    for (unsigned k = 0; k < size; ++k) {
      std::snprintf(byte, sizeof(byte), "%02x", digest[k]);
      hex += byte;
    }
    return hex;
  }

 private:
  struct Deleter {
    void operator()(EVP_MD_CTX* c) const { EVP_MD_CTX_free(c); }
  };
  std::unique_ptr<EVP_MD_CTX, Deleter> context_;
};

struct Digest {
  int format_version = 0;
  int frames = 0;
  std::string displacement_md5, texture_md5, mesh_md5;
  // Lossy vectors: the exact mask and the errors against the regenerated source frames.
  std::string mask_md5;
  double rms_mm = 0, peak_mm = 0, psnr_db = 0;
};

// The vectors are coded from this procedural head; lossy vectors are checked against it.
ProceduralHeadOptions VectorHead() {
  ProceduralHeadOptions options;
  options.map.width = options.map.height = 64;
  options.texture_width = options.texture_height = 128;
  options.seed = 7;
  return options;
}

Result<Digest> DigestArchive(const std::string& path) {
  Md5 displacement, texture, mesh_md5, mask;
  Digest digest;
  const ProceduralHead head(VectorHead());
  MapError error;
  double squared = 0;
  int64_t samples = 0;
  Status status = DecodeArchive(
      path,
      [&](const proto::StreamHeader& header, EllipsoidFrame&& frame) -> Status {
        digest.format_version = static_cast<int>(header.format_version());
        displacement.Update(frame.displacement.pixels.data(), frame.displacement.pixels.size());
        texture.Update(frame.texture.pixels.data(), frame.texture.pixels.size());
        const StreamParams params = StreamParamsFromHeader(header);
        const DisplacementQuantiser quantiser(params.range_mm);
        const DisplacementMap decoded = quantiser.Unpack(frame.displacement);
        mask.Update(decoded.mask.data(), decoded.mask.size());
        if (frame.index < 100000 && frame.displacement.width == head.options().map.width &&
            frame.texture.width == head.options().texture_width) {
          const EllipsoidFrame source = head.Frame(frame.index);
          error.Accumulate(decoded, quantiser.Unpack(source.displacement));
          for (size_t n = 0; n < frame.texture.pixels.size(); ++n) {
            const double e =
                static_cast<double>(frame.texture.pixels[n]) - source.texture.pixels[n];
            squared += e * e;
          }
          samples += static_cast<int64_t>(frame.texture.pixels.size());
        }
        TriangulationOptions options;
        options.max_edge_mm = header.mesh().max_edge_mm();
        Result<Mesh> mesh =
            TriangulateFrame(frame, params.map, DisplacementQuantiser(params.range_mm), options);
        if (!mesh.ok()) return mesh.status();
        Result<std::string> ply = EncodePly(*mesh);
        if (!ply.ok()) return ply.status();
        mesh_md5.Update(ply->data(), ply->size());
        return Status::Ok();
      },
      &digest.frames, nullptr);
  if (!status.ok()) return status;
  digest.displacement_md5 = displacement.Hex();
  digest.texture_md5 = texture.Hex();
  digest.mesh_md5 = mesh_md5.Hex();
  digest.mask_md5 = mask.Hex();
  error.Finish();
  digest.rms_mm = error.rms_mm;
  digest.peak_mm = error.max_mm;
  const double mse = squared / std::max<int64_t>(samples, 1);
  digest.psnr_db = mse > 0 ? 10 * std::log10(255.0 * 255.0 / mse) : 99;
  return digest;
}

struct VectorSpec {
  const char* name;
  VideoCodec displacement, texture;
  int gop;
  bool lossless = true;
  int64_t bitrate_bps = 0;
  int bits = 10;
  // The vectors written before issue 15 keep their lossless H.264 mask track.
  MaskCodec mask = MaskCodec::kH264;
};

constexpr VectorSpec kVectors[] = {
    {"x264rgb_x264rgb_gop4", VideoCodec::kH264Rgb, VideoCodec::kH264Rgb, 4},
    {"ffv1_ffv1_intra", VideoCodec::kFfv1, VideoCodec::kFfv1, 1},
    {"x265_x265_gop4", VideoCodec::kHevc, VideoCodec::kHevc, 4},
    {"ffv1_x264rgb_gop8", VideoCodec::kFfv1, VideoCodec::kH264Rgb, 8},
    {"lossy_x264_crf_gop4", VideoCodec::kH264, VideoCodec::kH264, 4, false, 0, 10},
    {"lossy_x264_150k_gop8", VideoCodec::kH264, VideoCodec::kH264, 8, false, 150000, 10},
    {"lossy_x265_12bit_gop4", VideoCodec::kHevc, VideoCodec::kHevc, 4, false, 0, 12},
    {"lossy_x264_crf_gop4_bilevel_mask", VideoCodec::kH264, VideoCodec::kH264, 4, false, 0, 10,
     MaskCodec::kBilevel},
};

// Lossy decoders may differ between builds: a lossy vector passes within these factors of
// the errors the reference decoder measured when the vector was written.
constexpr double kLossyErrorMargin = 1.25;
constexpr double kLossyPsnrMarginDb = 0.5;

int Generate(const std::string& dir) {
  std::error_code error;
  std::filesystem::create_directories(dir, error);
  if (error) return Fail("conformance", IoError("cannot create " + dir));
  const ProceduralHeadOptions head_options = VectorHead();
  ProceduralHead head(head_options);
  StreamParams params;
  params.map = head_options.map;
  params.texture_width = params.texture_height = 128;
  std::ostringstream manifest;
  manifest << "# facecast conformance vectors, written by facecast 0.1.0 (format version "
           << proto::FORMAT_VERSION_CURRENT << ")\n";
  constexpr int kFrames = 8;
  for (const VectorSpec& spec : kVectors) {
    EncoderOptions options;
    options.displacement_codec = spec.displacement;
    options.texture_codec = spec.texture;
    options.gop_size = spec.gop;
    options.lossless = spec.lossless;
    options.bitrate_bps = spec.bitrate_bps;
    options.displacement_bits = spec.bits;
    options.mask_codec = spec.mask;
    const std::string file =
        "v" + std::to_string(proto::FORMAT_VERSION_CURRENT) + "_" + spec.name + ".mkv";
    EncodeStats stats;
    Status status = EncodeToArchive(
        params, options, kFrames,
        [&](int k) -> Result<EllipsoidFrame> { return head.Frame(static_cast<uint32_t>(k) * 3); },
        dir + "/" + file, &stats);
    if (!status.ok()) return Fail("conformance", status.WithContext(file));
    Result<Digest> digest = DigestArchive(dir + "/" + file);
    if (!digest.ok()) return Fail("conformance", digest.status().WithContext(file));
    manifest << "vector " << file << " format_version=" << digest->format_version
             << " frames=" << digest->frames;
    if (spec.lossless) {
      manifest << " displacement_md5=" << digest->displacement_md5
               << " texture_md5=" << digest->texture_md5 << " mesh_md5=" << digest->mesh_md5;
    } else {
      char bounds[160];
      std::snprintf(bounds, sizeof(bounds), " max_rms_mm=%.4f max_peak_mm=%.4f min_psnr_db=%.2f",
                    digest->rms_mm * kLossyErrorMargin, digest->peak_mm * kLossyErrorMargin,
                    digest->psnr_db - kLossyPsnrMarginDb);
      manifest << " mask_md5=" << digest->mask_md5 << bounds;
    }
    manifest << "\n";
    std::printf("wrote %s (%d frames)\n", file.c_str(), digest->frames);
  }
  std::ofstream(dir + "/vectors.txt") << manifest.str();
  return 0;
}

}  // namespace

int RunConformance(int argc, char** argv) {
  Args args("conformance", "DIR [--json] [--generate]",
            "Decodes every test vector listed in DIR/vectors.txt with this build's reference\n"
            "decoder and compares the md5 of the decoded displacement maps, texture maps and\n"
            "meshes (binary PLY) with the recorded ones. Exits non-zero on any mismatch.\n"
            "--generate writes a fresh set of vectors and vectors.txt into DIR instead.",
            {{"json", "", "print the results as JSON", ""},
             {"generate", "", "write new vectors with this build's encoder", ""}});
  bool done = false;
  const int code = ParseOrExit(&args, argc, argv, &done);
  if (done) return code;
  if (args.positionals().size() != 1)
    return Fail("conformance", InvalidArgument("expected the vectors folder"));
  const std::string dir = args.positionals()[0];
  if (args.Has("generate")) return Generate(dir);
  std::ifstream in(dir + "/vectors.txt");
  if (!in) return Fail("conformance", IoError("cannot read " + dir + "/vectors.txt"));
  std::string line;
  int checked = 0, failed = 0;
  std::vector<std::string> results;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream fields(line);
    std::string keyword, file, field;
    fields >> keyword >> file;
    if (keyword != "vector" || file.empty() || file.find('/') != std::string::npos)
      return Fail("conformance", InvalidData("malformed line in vectors.txt: " + line));
    std::map<std::string, std::string> expected;
    while (fields >> field) {
      const size_t eq = field.find('=');
      if (eq == std::string::npos)
        return Fail("conformance", InvalidData("malformed field in vectors.txt: " + field));
      expected[field.substr(0, eq)] = field.substr(eq + 1);
    }
    ++checked;
    Result<Digest> digest = DigestArchive(dir + "/" + file);
    std::string verdict = "PASS", detail;
    if (!digest.ok()) {
      verdict = "FAIL";
      detail = digest.status().message();
    } else {
      const std::pair<const char*, std::string> checks[] = {
          {"format_version", std::to_string(digest->format_version)},
          {"frames", std::to_string(digest->frames)},
          {"displacement_md5", digest->displacement_md5},
          {"texture_md5", digest->texture_md5},
          {"mesh_md5", digest->mesh_md5},
          {"mask_md5", digest->mask_md5}};
      const bool lossy = expected.count("max_rms_mm") > 0;
      auto bound = [&](const char* key, double value, bool upper) {
        const double limit = std::strtod(expected[key].c_str(), nullptr);
        if (upper ? value <= limit : value >= limit) return;
        verdict = "FAIL";
        detail += std::string(detail.empty() ? "" : "; ") + key + " " + std::to_string(value) +
                  " outside bound " + expected[key];
      };
      if (lossy) {
        bound("max_rms_mm", digest->rms_mm, true);
        bound("max_peak_mm", digest->peak_mm, true);
        bound("min_psnr_db", digest->psnr_db, false);
      }
      for (const auto& [key, value] : checks) {
        if (!expected.count(key)) continue;  // lossy vectors have no picture md5s
        if (expected[key] != value) {
          verdict = "FAIL";
          detail += std::string(detail.empty() ? "" : "; ") + key + " " + value + " != expected " +
                    expected[key];
        }
      }
    }
    if (verdict != "PASS") ++failed;
    if (!args.Has("json"))
      std::printf("%s %s%s%s\n", verdict.c_str(), file.c_str(), detail.empty() ? "" : ": ",
                  detail.c_str());
    results.push_back(JsonObject()
                          .Add("vector", file)
                          .Add("pass", verdict == "PASS")
                          .Add("detail", detail)
                          .str());
  }
  if (checked == 0) return Fail("conformance", InvalidData(dir + "/vectors.txt lists no vector"));
  if (args.Has("json"))
    std::cout << JsonObject()
                     .Add("checked", checked)
                     .Add("failed", failed)
                     .AddRaw("vectors", JsonArray(results))
                     .str()
              << "\n";
  else
    std::printf("%d of %d vectors pass\n", checked - failed, checked);
  return failed == 0 ? 0 : 1;
}

}  // namespace facecast::tools
