// facecast bench rd: rate-distortion of the lossy modes on the procedural head, side by side
// with Draco compressing the same meshes frame by frame, at matched geometric error.
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <opencv2/imgproc.hpp>
#include <unordered_map>

#include "args.h"
#include "commands.h"
#include "facecast/capture/procedural_head.h"
#include "facecast/capture/sequence.h"
#include "facecast/codec/decoder.h"
#include "facecast/codec/encoder.h"
#include "facecast/codec/experiments.h"
#include "facecast/codec/mesh.h"
#include "head_options.h"
#include "pipeline.h"

namespace facecast::tools {
namespace {

struct Sequence {
  std::vector<EllipsoidFrame> frames;
  std::vector<DisplacementMap> truth;
  StreamParams params;
  double fps = 25;
};

// SSIM of the luma (BT.601) of two RGB images, Gaussian 11x11 window, sigma 1.5.
double Ssim(const ImageRgb8& a, const ImageRgb8& b) {
  auto luma = [](const ImageRgb8& image) {
    cv::Mat y(image.height, image.width, CV_64F);
    for (int r = 0; r < image.height; ++r)
      for (int c = 0; c < image.width; ++c) {
        const uint8_t* p = image.At(c, r);
        y.at<double>(r, c) = 0.299 * p[0] + 0.587 * p[1] + 0.114 * p[2];
      }
    return y;
  };
  const cv::Mat x = luma(a), y = luma(b);
  const double c1 = 6.5025, c2 = 58.5225;
  cv::Mat mx, my, sxx, syy, sxy;
  const cv::Size window(11, 11);
  cv::GaussianBlur(x, mx, window, 1.5);
  cv::GaussianBlur(y, my, window, 1.5);
  cv::GaussianBlur(x.mul(x), sxx, window, 1.5);
  cv::GaussianBlur(y.mul(y), syy, window, 1.5);
  cv::GaussianBlur(x.mul(y), sxy, window, 1.5);
  sxx -= mx.mul(mx);
  syy -= my.mul(my);
  sxy -= mx.mul(my);
  cv::Mat numerator = (2 * mx.mul(my) + c1).mul(2 * sxy + c2);
  cv::Mat denominator = (mx.mul(mx) + my.mul(my) + c1).mul(sxx + syy + c2);
  cv::Mat map;
  cv::divide(numerator, denominator, map);
  return cv::mean(map)[0];
}

struct RdRow {
  std::string name;
  double displacement_kbps = 0, texture_kbps = 0, mask_kbps = 0, metadata_kbps = 0;
  double total_kbps = 0;
  double rms_vs_input = 0, max_vs_input = 0, rms_vs_truth = 0, max_vs_truth = 0;
  double psnr = 0, ssim = 0, encode_fps = 0, decode_fps = 0, latency_ms = 0;
  int64_t mask_mismatches = 0;
  double frames_over_bound = 0;
};

Result<RdRow> RunSetting(const Sequence& seq, const std::string& name,
                         const EncoderOptions& options) {
  Result<std::unique_ptr<FrameEncoder>> encoder = FrameEncoder::Create(seq.params, options);
  if (!encoder.ok()) return encoder.status();
  std::vector<EncodedFrame> coded;
  double encode_seconds = 0, latency = 0;
  for (size_t k = 0; k <= seq.frames.size(); ++k) {
    const double start = ThreadCpuSeconds();
    FACECAST_RETURN_IF_ERROR((*encoder)->SendFrame(k < seq.frames.size() ? &seq.frames[k] : nullptr));
    EncodedFrame out;
    while ((*encoder)->ReceiveFrame(&out).ok()) coded.push_back(std::move(out));
    const double elapsed = ThreadCpuSeconds() - start;
    encode_seconds += elapsed;
    if (k < seq.frames.size()) latency += elapsed;
  }
  if (coded.size() != seq.frames.size()) return Internal("encoder lost frames");
  RdRow row;
  row.name = name;
  row.encode_fps = seq.frames.size() / encode_seconds;
  row.latency_ms = latency * 1000 / seq.frames.size();
  row.frames_over_bound = (*encoder)->stats().frames_over_bound;
  const double seconds = seq.frames.size() / seq.fps;
  int64_t d = 0, t = 0, m = 0, h = 0;
  for (const EncodedFrame& f : coded) {
    d += static_cast<int64_t>(f.displacement.size());
    t += static_cast<int64_t>(f.texture.size());
    m += static_cast<int64_t>(f.mask.size());
    h += static_cast<int64_t>(f.header.ByteSizeLong());
  }
  row.displacement_kbps = d * 8 / seconds / 1000;
  row.texture_kbps = t * 8 / seconds / 1000;
  row.mask_kbps = m * 8 / seconds / 1000;
  row.metadata_kbps = h * 8 / seconds / 1000;
  row.total_kbps = row.displacement_kbps + row.texture_kbps + row.mask_kbps + row.metadata_kbps;

  Result<std::unique_ptr<FrameDecoder>> decoder = FrameDecoder::Create((*encoder)->header());
  if (!decoder.ok()) return decoder.status();
  const DisplacementQuantiser quantiser(seq.params.range_mm);
  std::vector<EllipsoidFrame> decoded;
  Mesh mesh;
  EllipsoidFrame frame;
  double decode_seconds = 0;
  for (const EncodedFrame& f : coded) {
    const double start = ThreadCpuSeconds();
    FACECAST_RETURN_IF_ERROR((*decoder)->SendFrame(f));
    FACECAST_RETURN_IF_ERROR((*decoder)->ReceiveFrame(&frame));
    FACECAST_RETURN_IF_ERROR(
        TriangulateFrame(frame, seq.params.map, quantiser, TriangulationOptions{}, &mesh));
    decode_seconds += ThreadCpuSeconds() - start;
    decoded.push_back(frame);  // kept for the error figures, outside the timed region
  }
  row.decode_fps = coded.size() / decode_seconds;
  MapError vs_input, vs_truth;
  double squared = 0, ssim = 0;
  int64_t samples = 0;
  for (size_t k = 0; k < decoded.size(); ++k) {
    const DisplacementMap map = quantiser.Unpack(decoded[k].displacement);
    vs_input.Accumulate(map, quantiser.Unpack(seq.frames[k].displacement));
    vs_truth.Accumulate(map, seq.truth[k]);
    const auto& a = decoded[k].texture.pixels;
    const auto& b = seq.frames[k].texture.pixels;
    for (size_t n = 0; n < a.size(); ++n) {
      const double e = static_cast<double>(a[n]) - b[n];
      squared += e * e;
    }
    samples += static_cast<int64_t>(a.size());
    if (k % 10 == 0) ssim += Ssim(decoded[k].texture, seq.frames[k].texture);
  }
  vs_input.Finish();
  vs_truth.Finish();
  row.rms_vs_input = vs_input.rms_mm;
  row.max_vs_input = vs_input.max_mm;
  row.rms_vs_truth = vs_truth.rms_mm;
  row.max_vs_truth = vs_truth.max_mm;
  row.mask_mismatches = vs_input.mask_mismatches;
  const double mse = squared / std::max<int64_t>(samples, 1);
  row.psnr = mse > 0 ? 10 * std::log10(255.0 * 255.0 / mse) : 99;
  row.ssim = ssim / ((decoded.size() + 9) / 10);
  return row;
}

// RMS distance from each Draco vertex to the nearest input vertex, through a uniform grid.
double NearestRms(const Mesh& original, const Mesh& decoded) {
  const double cell = 2.0;
  auto key = [&](const std::array<float, 3>& p, int dx, int dy, int dz) {
    const int64_t x = static_cast<int64_t>(std::floor(p[0] / cell)) + dx;
    const int64_t y = static_cast<int64_t>(std::floor(p[1] / cell)) + dy;
    const int64_t z = static_cast<int64_t>(std::floor(p[2] / cell)) + dz;
    return (x * 73856093) ^ (y * 19349663) ^ (z * 83492791);
  };
  std::unordered_multimap<int64_t, uint32_t> grid;
  grid.reserve(original.positions.size());
  for (uint32_t k = 0; k < original.positions.size(); ++k)
    grid.emplace(key(original.positions[k], 0, 0, 0), k);
  double sum = 0;
  for (const auto& p : decoded.positions) {
    double best = 1e30;
    for (int dx = -1; dx <= 1; ++dx)
      for (int dy = -1; dy <= 1; ++dy)
        for (int dz = -1; dz <= 1; ++dz) {
          auto range = grid.equal_range(key(p, dx, dy, dz));
          for (auto it = range.first; it != range.second; ++it) {
            const auto& q = original.positions[it->second];
            const double e = std::pow(p[0] - q[0], 2) + std::pow(p[1] - q[1], 2) + std::pow(p[2] - q[2], 2);
            best = std::min(best, e);
          }
        }
    sum += std::min(best, cell * cell * 4);
  }
  return std::sqrt(sum / std::max<size_t>(decoded.positions.size(), 1));
}

struct DracoPoint {
  int bits = 0;
  double kbps = 0, rms = 0;
};

// Draco's geometry rate at a given RMS, interpolated in log-rate between measured points.
double DracoRateAt(const std::vector<DracoPoint>& points, double rms) {
  for (size_t k = 0; k + 1 < points.size(); ++k) {
    const DracoPoint &a = points[k], &b = points[k + 1];  // increasing bits: rms falls
    if (rms <= a.rms && rms >= b.rms) {
      const double t = (std::log(a.rms) - std::log(rms)) / (std::log(a.rms) - std::log(b.rms));
      return std::exp(std::log(a.kbps) + t * (std::log(b.kbps) - std::log(a.kbps)));
    }
  }
  return NAN;
}

void Plot(const std::vector<RdRow>& rows, const std::vector<DracoPoint>& draco, const std::string& path) {
  const int w = 900, h = 600, left = 90, bottom = 70, top = 40, right = 30;
  cv::Mat image(h, w, CV_8UC3, cv::Scalar(255, 255, 255));
  const double x0 = std::log10(30), x1 = std::log10(100000), y0 = std::log10(0.005), y1 = std::log10(5);
  auto px = [&](double kbps, double rms) {
    const double x = (std::log10(std::max(kbps, 1.0)) - x0) / (x1 - x0);
    const double y = (std::log10(std::max(rms, 1e-4)) - y0) / (y1 - y0);
    return cv::Point(left + static_cast<int>(x * (w - left - right)),
                     h - bottom - static_cast<int>(y * (h - top - bottom)));
  };
  cv::rectangle(image, cv::Point(left, top), cv::Point(w - right, h - bottom), cv::Scalar(0, 0, 0));
  for (double k : {100.0, 1000.0, 10000.0, 100000.0}) {
    cv::line(image, px(k, 0.005), px(k, 5), cv::Scalar(220, 220, 220));
    cv::putText(image, std::to_string(static_cast<int>(k)), px(k, 0.005) + cv::Point(-20, 20),
                cv::FONT_HERSHEY_SIMPLEX, 0.45, cv::Scalar(0, 0, 0));
  }
  for (double r : {0.01, 0.1, 1.0}) {
    cv::line(image, px(30, r), px(100000, r), cv::Scalar(220, 220, 220));
    char label[16];
    std::snprintf(label, sizeof(label), "%g", r);
    cv::putText(image, label, px(30, r) + cv::Point(-50, 5), cv::FONT_HERSHEY_SIMPLEX, 0.45,
                cv::Scalar(0, 0, 0));
  }
  cv::putText(image, "geometry kbit/s at 25 fps (log)", cv::Point(w / 2 - 120, h - 25),
              cv::FONT_HERSHEY_SIMPLEX, 0.55, cv::Scalar(0, 0, 0));
  cv::putText(image, "RMS mm", cv::Point(10, top + 10), cv::FONT_HERSHEY_SIMPLEX, 0.55, cv::Scalar(0, 0, 0));
  for (size_t k = 0; k + 1 < draco.size(); ++k)
    cv::line(image, px(draco[k].kbps, draco[k].rms), px(draco[k + 1].kbps, draco[k + 1].rms),
             cv::Scalar(40, 40, 220), 2);
  for (const DracoPoint& p : draco) cv::circle(image, px(p.kbps, p.rms), 4, cv::Scalar(40, 40, 220), -1);
  for (const RdRow& r : rows)
    cv::circle(image, px(r.displacement_kbps + r.mask_kbps, r.rms_vs_input), 5, cv::Scalar(200, 90, 20), -1);
  cv::putText(image, "facecast lossy displacement + mask", cv::Point(left + 20, top + 25),
              cv::FONT_HERSHEY_SIMPLEX, 0.55, cv::Scalar(200, 90, 20), 2);
  cv::putText(image, "Draco per frame (qp 8..16)", cv::Point(left + 20, top + 50),
              cv::FONT_HERSHEY_SIMPLEX, 0.55, cv::Scalar(40, 40, 220), 2);
  ImageRgb8 rgb(w, h);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const cv::Vec3b bgr = image.at<cv::Vec3b>(y, x);
      uint8_t* p = rgb.At(x, y);
      p[0] = bgr[2];
      p[1] = bgr[1];
      p[2] = bgr[0];
    }
  (void)WritePng(path, rgb);
}

}  // namespace

int RunBenchRd(int argc, char** argv) {
  std::vector<FlagSpec> flags = {{"out", "FILE.json", "write the table as JSON", ""},
                                 {"plot", "FILE.png", "write the rate-distortion plot", ""},
                                 {"frames", "N", "frames per setting", "100"},
                                 {"gop", "N", "keyframe interval of the lossy settings", "100"},
                                 {"preset", "NAME", "x264/x265 preset of the lossy settings", "veryfast"}};
  AppendHeadFlags(&flags);
  Args args("bench", "rd --out FILE.json [--plot FILE.png] [options]",
            "Rate-distortion benchmark of the lossy modes on the procedural head: per setting\n"
            "kbit/s per track and in total, geometric RMS and max error in mm against the\n"
            "uncompressed maps and against the exact geometry, texture PSNR and SSIM, encode and\n"
            "decode+triangulate fps (one thread); the naive 24-bit packing through lossy H.264;\n"
            "and Draco on the same meshes frame by frame, compared at matched RMS error.",
            flags);
  bool done = false;
  const int code = ParseOrExit(&args, argc, argv, &done);
  if (done) return code;
  Result<int> count = args.GetInt("frames", 2, 10000);
  if (!count.ok()) return Fail("bench", count.status());
  Result<int> gop = args.GetInt("gop", 1, 10000);
  if (!gop.ok()) return Fail("bench", gop.status());
  Result<ProceduralHeadOptions> head_options = HeadOptionsFromArgs(args);
  if (!head_options.ok()) return Fail("bench", head_options.status());
  Sequence seq;
  ProceduralHead head(*head_options);
  for (int k = 0; k < *count; ++k) {
    DisplacementMap truth;
    seq.frames.push_back(head.Frame(static_cast<uint32_t>(k), &truth));
    seq.truth.push_back(std::move(truth));
  }
  seq.params.map = head_options->map;
  seq.params.range_mm = head_options->range_mm;
  seq.params.texture_width = head_options->texture_width;
  seq.params.texture_height = head_options->texture_height;
  seq.params.frame_rate_num = static_cast<int>(head_options->frame_rate);
  seq.fps = head_options->frame_rate;

  std::vector<std::pair<std::string, EncoderOptions>> settings;
  auto lossy = [&](int64_t rate, VideoCodec codec, double bound) {
    EncoderOptions o;
    o.lossless = false;
    o.displacement_codec = o.texture_codec = codec;
    if (codec == VideoCodec::kHevc) o.displacement_bits = 12;
    o.bitrate_bps = rate;
    o.max_error_mm = bound;
    o.gop_size = *gop;
    o.preset = args.Get("preset");
    return o;
  };
  for (int64_t rate : {100000, 200000, 300000, 500000, 1000000})
    settings.emplace_back("x264 " + std::to_string(rate / 1000) + "k", lossy(rate, VideoCodec::kH264, 0));
  settings.emplace_back("x265 300k", lossy(300000, VideoCodec::kHevc, 0));
  settings.emplace_back("x264 300k max-error 0.1", lossy(300000, VideoCodec::kH264, 0.1));
  settings.emplace_back("x264 300k max-error 0.05", lossy(300000, VideoCodec::kH264, 0.05));
  std::vector<RdRow> rows;
  for (const auto& [name, options] : settings) {
    std::fprintf(stderr, "bench rd: %s ...\n", name.c_str());
    Result<RdRow> row = RunSetting(seq, name, options);
    if (!row.ok()) return Fail("bench", row.status().WithContext(name));
    rows.push_back(*row);
  }

  // The naive path: 24-bit packing straight through lossy H.264 RGB.
  std::vector<std::string> naive_json;
  std::printf("naive 24-bit RGB packing through lossy H.264 (libx264rgb, 4:4:4):\n");
  std::vector<ImageRgb8> packed;
  for (const EllipsoidFrame& f : seq.frames) packed.push_back(f.displacement);
  const DisplacementQuantiser quantiser(seq.params.range_mm);
  for (double crf : {0.0, 10.0, 20.0}) {
    int64_t bytes = 0;
    Result<std::vector<ImageRgb8>> decoded = CodeNaivePacked(packed, static_cast<int>(seq.fps), crf, &bytes);
    if (!decoded.ok()) return Fail("bench", decoded.status());
    MapError error;
    for (size_t k = 0; k < decoded->size(); ++k)
      error.Accumulate(quantiser.Unpack((*decoded)[k]), quantiser.Unpack(packed[k]));
    error.Finish();
    const double kbps = bytes * 8 * seq.fps / packed.size() / 1000;
    std::printf("  crf %4.0f: %8.0f kbit/s, RMS %9.3f mm, max %9.3f mm, %lld holes appear/vanish\n",
                crf, kbps, error.rms_mm, error.max_mm, static_cast<long long>(error.mask_mismatches));
    naive_json.push_back(JsonObject().Add("crf", crf).Add("kbit_per_s", kbps).Add("rms_mm", error.rms_mm)
                             .Add("max_mm", error.max_mm).Add("mask_mismatches", error.mask_mismatches).str());
  }

  // Draco on the uncompressed meshes, geometry only.
  std::vector<DracoPoint> draco;
  std::vector<Mesh> meshes;
  const int draco_frames = std::min(*count, 10);
  for (int k = 0; k < draco_frames; ++k) {
    Result<Mesh> mesh = TriangulateFrame(seq.frames[k], seq.params.map, quantiser, TriangulationOptions{});
    if (!mesh.ok()) return Fail("bench", mesh.status());
    mesh->uvs.clear();
    mesh->texture = TextureMap();
    meshes.push_back(std::move(*mesh));
  }
  for (int bits : {8, 9, 10, 11, 12, 14, 16}) {
    DracoOptions options;
    options.position_bits = bits;
    double bytes = 0, rms = 0;
    for (const Mesh& mesh : meshes) {
      Result<std::vector<uint8_t>> buffer = EncodeDraco(mesh, options);
      if (!buffer.ok()) return Fail("bench", buffer.status());
      Result<Mesh> back = DecodeDraco(buffer->data(), buffer->size());
      if (!back.ok()) return Fail("bench", back.status());
      bytes += static_cast<double>(buffer->size());
      rms += std::pow(NearestRms(mesh, *back), 2);
    }
    draco.push_back({bits, bytes / meshes.size() * 8 * seq.fps / 1000, std::sqrt(rms / meshes.size())});
  }

  std::printf("\n%-26s %8s %8s %6s %6s %8s %8s %8s %8s %7s %6s %7s %7s %6s %8s\n", "setting", "disp",
              "texture", "mask", "hdrs", "total", "RMS in", "max in", "RMS gt", "PSNR", "SSIM", "enc fps",
              "dec fps", "lat ms", "Draco/us");
  std::vector<std::string> row_json;
  for (const RdRow& r : rows) {
    const double geometry = r.displacement_kbps + r.mask_kbps;
    const double draco_rate = DracoRateAt(draco, r.rms_vs_input);
    std::printf("%-26s %8.0f %8.0f %6.1f %6.1f %8.0f %8.3f %8.2f %8.3f %7.2f %6.3f %7.0f %7.0f %6.2f %8.1f\n",
                r.name.c_str(), r.displacement_kbps, r.texture_kbps, r.mask_kbps, r.metadata_kbps,
                r.total_kbps, r.rms_vs_input, r.max_vs_input, r.rms_vs_truth, r.psnr, r.ssim,
                r.encode_fps, r.decode_fps, r.latency_ms, draco_rate / geometry);
    row_json.push_back(JsonObject()
                           .Add("setting", r.name)
                           .Add("displacement_kbit_per_s", r.displacement_kbps)
                           .Add("texture_kbit_per_s", r.texture_kbps)
                           .Add("mask_kbit_per_s", r.mask_kbps)
                           .Add("metadata_kbit_per_s", r.metadata_kbps)
                           .Add("total_kbit_per_s", r.total_kbps)
                           .Add("rms_vs_input_mm", r.rms_vs_input)
                           .Add("max_vs_input_mm", r.max_vs_input)
                           .Add("rms_vs_truth_mm", r.rms_vs_truth)
                           .Add("max_vs_truth_mm", r.max_vs_truth)
                           .Add("mask_mismatches", r.mask_mismatches)
                           .Add("texture_psnr_db", r.psnr)
                           .Add("texture_ssim", r.ssim)
                           .Add("encode_fps", r.encode_fps)
                           .Add("decode_triangulate_fps", r.decode_fps)
                           .Add("encoder_latency_ms", r.latency_ms)
                           .Add("frames_over_error_bound", r.frames_over_bound)
                           .Add("draco_kbit_per_s_at_equal_rms", draco_rate)
                           .Add("draco_to_facecast_geometry_rate", draco_rate / geometry)
                           .str());
  }
  std::printf("\nDraco, same meshes, geometry only (RMS to the nearest input vertex):\n");
  std::vector<std::string> draco_json;
  for (const DracoPoint& p : draco) {
    std::printf("  qp %2d: %9.0f kbit/s, RMS %.4f mm\n", p.bits, p.kbps, p.rms);
    draco_json.push_back(JsonObject().Add("position_bits", p.bits).Add("kbit_per_s", p.kbps)
                             .Add("rms_mm", p.rms).str());
  }
  std::printf("targets: total <= 300 kbit/s with RMS <= 0.3 mm and PSNR >= 38 dB; geometry <= 1/20 of "
              "Draco's rate at equal RMS (Draco/us >= 20); encode >= 100 fps, decode+triangulate >= 200 fps\n");
  if (args.Has("out")) {
    std::ofstream out(args.Get("out"));
    out << JsonObject()
               .Add("benchmark", "rd")
               .Add("frames", *count)
               .Add("map_size", seq.params.map.width)
               .Add("texture_size", seq.params.texture_width)
               .Add("fps", seq.fps)
               .Add("gop", *gop)
               .Add("preset", args.Get("preset"))
               .AddRaw("settings", JsonArray(row_json))
               .AddRaw("naive_packing", JsonArray(naive_json))
               .AddRaw("draco", JsonArray(draco_json))
               .str()
        << "\n";
    if (!out) return Fail("bench", IoError("cannot write " + args.Get("out")));
  }
  if (args.Has("plot")) Plot(rows, draco, args.Get("plot"));
  return 0;
}

}  // namespace facecast::tools
