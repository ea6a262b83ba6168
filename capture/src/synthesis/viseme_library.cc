// The viseme library (thesis §6.2): selection of V_i at t_i, DIS flow to V_0, file format.
#include "facecast/capture/synthesis/viseme_library.h"

#include "facecast/capture/analysis/alignment.h"

#include <zlib.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <fstream>
#include <memory>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/video/tracking.hpp>

namespace facecast {
namespace {

constexpr char kMagic[4] = {'F', 'C', 'V', 'L'};
constexpr uint16_t kVersion = 2;
constexpr double kFlowScale = 32.0;  // flow stored in 1/32 px

// Texture luminance (8 bit) as an OpenCV matrix.
cv::Mat Luma(const TextureMap& texture) {
  cv::Mat gray(texture.height, texture.width, CV_8UC1);
  for (int y = 0; y < texture.height; ++y) {
    uint8_t* row = gray.ptr<uint8_t>(y);
    for (int x = 0; x < texture.width; ++x) {
      const uint8_t* p = texture.At(x, y);
      row[x] = static_cast<uint8_t>((77 * p[0] + 150 * p[1] + 29 * p[2] + 128) >> 8);
    }
  }
  return gray;
}

// Little-endian writer / bounded reader.
class Writer {
 public:
  void U8(uint8_t v) { bytes_.push_back(v); }
  void U16(uint16_t v) { Raw(&v, 2); }
  void U32(uint32_t v) { Raw(&v, 4); }
  void F64(double v) { Raw(&v, 8); }
  void Raw(const void* data, size_t size) {
    const auto* p = static_cast<const uint8_t*>(data);
    bytes_.insert(bytes_.end(), p, p + size);
  }
  std::vector<uint8_t>& bytes() { return bytes_; }

 private:
  std::vector<uint8_t> bytes_;
};
static_assert(std::endian::native == std::endian::little, "the library format is little-endian");

class Reader {
 public:
  Reader(const uint8_t* data, size_t size) : data_(data), size_(size) {}
  bool Raw(void* out, size_t n) {
    if (n > size_ - pos_) return false;
    std::memcpy(out, data_ + pos_, n);
    pos_ += n;
    return true;
  }
  bool U8(uint8_t* v) { return Raw(v, 1); }
  bool U16(uint16_t* v) { return Raw(v, 2); }
  bool U32(uint32_t* v) { return Raw(v, 4); }
  bool F64(double* v) { return Raw(v, 8); }
  const uint8_t* Take(size_t n) {
    if (n > size_ - pos_) return nullptr;
    const uint8_t* p = data_ + pos_;
    pos_ += n;
    return p;
  }
  size_t remaining() const { return size_ - pos_; }

 private:
  const uint8_t* data_;
  size_t size_;
  size_t pos_ = 0;
};

size_t EntryBytes(const VisemeLibrary& library) {
  const size_t map = static_cast<size_t>(library.map.width) * library.map.height;
  const size_t tex = static_cast<size_t>(library.texture_width) * library.texture_height;
  return map * 3 + tex * 3 + tex * 4;
}

}  // namespace

FlowEstimator DisFlowEstimator() {
  return [](const EllipsoidFrame& neutral, const EllipsoidFrame& viseme) -> Result<VisemeFlow> {
    const TextureMap& a = neutral.texture;
    const TextureMap& b = viseme.texture;
    if (a.width != b.width || a.height != b.height || a.empty())
      return InvalidArgument("flow: texture sizes differ or are empty");
    if (a.width < 8 || a.height < 8) return InvalidArgument("flow: texture smaller than 8x8");
    // Fast preset, then a Gaussian of sigma = 6 px per 256 px of texture: chosen by
    // facecast eval speech (docs/synthesis.md) over the medium preset without smoothing,
    // whose patchy vectors distort the skin around the mouth.
    cv::Ptr<cv::DISOpticalFlow> dis = cv::DISOpticalFlow::create(cv::DISOpticalFlow::PRESET_FAST);
    cv::Mat flow;
    // DIS: I0(x) ~ I1(x + flow(x)), with I0 the neutral viseme: exactly F_i,0.
    dis->calc(Luma(a), Luma(b), flow);
    cv::GaussianBlur(flow, flow, cv::Size(0, 0), 6.0 * a.width / 256.0);
    VisemeFlow out(a.width, a.height);
    for (int y = 0; y < a.height; ++y) {
      const cv::Vec2f* row = flow.ptr<cv::Vec2f>(y);
      for (int x = 0; x < a.width; ++x) {
        out.dx[static_cast<size_t>(y) * a.width + x] = row[x][0];
        out.dy[static_cast<size_t>(y) * a.width + x] = row[x][1];
      }
    }
    return out;
  };
}

FlowEstimator AlignmentFlowEstimator(double range_mm) {
  return [range_mm](const EllipsoidFrame& neutral,
                    const EllipsoidFrame& viseme) -> Result<VisemeFlow> {
    // The frames carry packed displacement; the alignment compares millimetres.
    const DisplacementQuantiser quantiser(range_mm);
    FACECAST_RETURN_IF_ERROR(quantiser.Validate());
    return EstimateFlow(neutral.texture, quantiser.Unpack(neutral.displacement), viseme.texture,
                        quantiser.Unpack(viseme.displacement));
  };
}

const VisemeEntry* VisemeLibrary::Find(Viseme viseme) const {
  for (const VisemeEntry& e : entries)
    if (e.viseme == viseme) return &e;
  return nullptr;
}

Status VisemeLibrary::Validate() const {
  FACECAST_RETURN_IF_ERROR(map.Validate());
  FACECAST_RETURN_IF_ERROR(DisplacementQuantiser(range_mm).Validate());
  FACECAST_RETURN_IF_ERROR(ellipsoid.Validate());
  const int cap = VisemeLibraryLimits::kMaxDimension;
  if (map.width > cap || map.height > cap || texture_width < 8 || texture_height < 8 ||
      texture_width > cap || texture_height > cap)
    return InvalidArgument("viseme library: map or texture size outside 8.." + std::to_string(cap));
  if (entries.empty() || entries.size() > kVisemeCount)
    return InvalidArgument("viseme library: needs 1..17 entries");
  bool seen[kVisemeCount] = {};
  const size_t tex = static_cast<size_t>(texture_width) * texture_height;
  for (const VisemeEntry& e : entries) {
    const auto id = static_cast<size_t>(e.viseme);
    if (id >= kVisemeCount || seen[id])
      return InvalidArgument("viseme library: bad or repeated id");
    seen[id] = true;
    if (e.displacement.width != map.width || e.displacement.height != map.height ||
        e.displacement.distance_mm.size() != static_cast<size_t>(map.width) * map.height ||
        e.displacement.mask.size() != e.displacement.distance_mm.size())
      return InvalidArgument("viseme library: displacement map size differs from the geometry");
    if (e.texture.width != texture_width || e.texture.height != texture_height ||
        e.texture.pixels.size() != tex * 3)
      return InvalidArgument("viseme library: texture size differs");
    if (e.flow_to_neutral.width != texture_width || e.flow_to_neutral.height != texture_height ||
        e.flow_to_neutral.dx.size() != tex || e.flow_to_neutral.dy.size() != tex)
      return InvalidArgument("viseme library: flow size differs from the texture");
    if (!std::isfinite(e.source_time_s)) return InvalidArgument("viseme library: bad time");
  }
  if (!seen[0]) return InvalidArgument("viseme library: no neutral viseme V_0");
  return Status::Ok();
}

Status VisemeLibraryOptions::Validate() const {
  if (!(frame_rate >= 1 && frame_rate <= 240)) return InvalidArgument("frame rate outside 1..240");
  return Status::Ok();
}

Result<VisemeLibrary> BuildVisemeLibrary(const std::vector<EllipsoidFrame>& frames,
                                         const VisemeTimeline& timeline, double range_mm,
                                         const MapGeometry& map,
                                         const VisemeLibraryOptions& options) {
  FACECAST_RETURN_IF_ERROR(options.Validate());
  FACECAST_RETURN_IF_ERROR(map.Validate());
  if (frames.empty()) return InvalidArgument("viseme library: no frames");
  if (timeline.empty()) return InvalidArgument("viseme library: empty viseme timeline");
  // The longest occurrence of every viseme.
  const TimedViseme* chosen[kVisemeCount] = {};
  for (const TimedViseme& v : timeline) {
    const auto id = static_cast<size_t>(v.viseme);
    if (id >= kVisemeCount) return InvalidArgument("viseme library: viseme id outside 0..16");
    if (!chosen[id] || v.end_s - v.start_s > chosen[id]->end_s - chosen[id]->start_s)
      chosen[id] = &v;
  }
  if (!chosen[0]) return InvalidArgument("viseme library: the timeline has no silence (V_0)");
  auto frame_at = [&](double t) -> const EllipsoidFrame& {
    const long k = std::lround(t * options.frame_rate);
    return frames[static_cast<size_t>(
        std::clamp<long>(k, 0, static_cast<long>(frames.size()) - 1))];
  };
  const FlowEstimator flow = options.flow ? options.flow : DisFlowEstimator();
  const DisplacementQuantiser quantiser(range_mm);
  VisemeLibrary library;
  library.map = map;
  library.range_mm = range_mm;
  const EllipsoidFrame& neutral = frame_at(chosen[0]->Middle());
  library.texture_width = neutral.texture.width;
  library.texture_height = neutral.texture.height;
  library.ellipsoid = neutral.ellipsoid.Transformed(neutral.pose.ToIsometry().inverse());
  for (int id = 0; id < kVisemeCount; ++id) {
    if (!chosen[id]) continue;
    const double t = chosen[id]->Middle();
    const EllipsoidFrame& frame = frame_at(t);
    if (frame.displacement.width != map.width || frame.displacement.height != map.height)
      return InvalidArgument("viseme library: frame size differs from the map geometry");
    VisemeEntry entry;
    entry.viseme = static_cast<Viseme>(id);
    entry.source_time_s = t;
    entry.displacement = quantiser.Unpack(frame.displacement);
    entry.texture = frame.texture;
    if (id == 0) {
      entry.flow_to_neutral = VisemeFlow(frame.texture.width, frame.texture.height);
    } else {
      Result<VisemeFlow> f = flow(neutral, frame);
      if (!f.ok()) return f.status().WithContext("viseme " + std::string(VisemeName(entry.viseme)));
      entry.flow_to_neutral = std::move(*f);
    }
    library.entries.push_back(std::move(entry));
  }
  FACECAST_RETURN_IF_ERROR(library.Validate());
  return library;
}

Result<std::vector<uint8_t>> EncodeVisemeLibrary(const VisemeLibrary& library) {
  FACECAST_RETURN_IF_ERROR(library.Validate());
  Writer w;
  w.Raw(kMagic, 4);
  w.U16(kVersion);
  w.U16(static_cast<uint16_t>(library.entries.size()));
  w.U32(static_cast<uint32_t>(library.map.width));
  w.U32(static_cast<uint32_t>(library.map.height));
  w.F64(library.map.theta_min);
  w.F64(library.map.theta_max);
  w.F64(library.map.phi_min);
  w.F64(library.map.phi_max);
  w.F64(library.map.alpha);
  w.F64(library.range_mm);
  w.U32(static_cast<uint32_t>(library.texture_width));
  w.U32(static_cast<uint32_t>(library.texture_height));
  for (const Eigen::Vector3d* v : {&library.ellipsoid.centre, &library.ellipsoid.axis1,
                                   &library.ellipsoid.axis2, &library.ellipsoid.axis3})
    for (int k = 0; k < 3; ++k) w.F64((*v)[k]);
  const DisplacementQuantiser quantiser(library.range_mm);
  std::vector<const VisemeEntry*> order;  // V_0 first: the others are stored relative to it
  for (const VisemeEntry& e : library.entries) order.push_back(&e);
  std::sort(order.begin(), order.end(),
            [](const VisemeEntry* a, const VisemeEntry* b) { return a->viseme < b->viseme; });
  std::vector<uint8_t> raw, neutral_raw;
  for (const VisemeEntry* entry : order) {
    const VisemeEntry& e = *entry;
    raw.clear();
    raw.reserve(EntryBytes(library));
    const ImageRgb8 packed = quantiser.Pack(e.displacement);
    raw.insert(raw.end(), packed.pixels.begin(), packed.pixels.end());
    raw.insert(raw.end(), e.texture.pixels.begin(), e.texture.pixels.end());
    for (const std::vector<float>* component : {&e.flow_to_neutral.dx, &e.flow_to_neutral.dy}) {
      for (float v : *component) {
        const auto q =
            static_cast<int16_t>(std::clamp(std::lround(v * kFlowScale), -32767L, 32767L));
        raw.push_back(static_cast<uint8_t>(q & 0xff));
        raw.push_back(static_cast<uint8_t>((static_cast<uint16_t>(q) >> 8) & 0xff));
      }
    }
    // Entries after V_0 are stored as byte differences (mod 256) from V_0: outside the
    // mouth they are zero and deflate to almost nothing.
    if (e.viseme == Viseme::kSilence) {
      neutral_raw = raw;
    } else {
      for (size_t n = 0; n < raw.size(); ++n)
        raw[n] = static_cast<uint8_t>(raw[n] - neutral_raw[n]);
    }
    uLongf compressed_size = compressBound(raw.size());
    std::vector<uint8_t> compressed(compressed_size);
    if (compress2(compressed.data(), &compressed_size, raw.data(), raw.size(), 6) != Z_OK)
      return Internal("viseme library: zlib compression failed");
    w.U8(static_cast<uint8_t>(e.viseme));
    w.F64(e.source_time_s);
    w.U32(static_cast<uint32_t>(compressed_size));
    w.Raw(compressed.data(), compressed_size);
  }
  return std::move(w.bytes());
}

Result<VisemeLibrary> DecodeVisemeLibrary(const uint8_t* data, size_t size) {
  if (size > VisemeLibraryLimits::kMaxFileBytes)
    return InvalidData("viseme library: file too large");
  Reader r(data, size);
  char magic[4];
  if (!r.Raw(magic, 4) || std::memcmp(magic, kMagic, 4) != 0)
    return InvalidData("not a viseme library (bad magic)");
  uint16_t version = 0, count = 0;
  if (!r.U16(&version) || !r.U16(&count)) return InvalidData("viseme library: truncated header");
  if (version != kVersion)
    return Unsupported("viseme library version " + std::to_string(version) + " (expected 2)");
  if (count == 0 || count > kVisemeCount)
    return InvalidData("viseme library: entry count outside 1..17");
  VisemeLibrary library;
  uint32_t mw = 0, mh = 0, tw = 0, th = 0;
  bool ok = r.U32(&mw) && r.U32(&mh) && r.F64(&library.map.theta_min) &&
            r.F64(&library.map.theta_max) && r.F64(&library.map.phi_min) &&
            r.F64(&library.map.phi_max) && r.F64(&library.map.alpha) && r.F64(&library.range_mm) &&
            r.U32(&tw) && r.U32(&th);
  for (Eigen::Vector3d* v : {&library.ellipsoid.centre, &library.ellipsoid.axis1,
                             &library.ellipsoid.axis2, &library.ellipsoid.axis3})
    for (int k = 0; k < 3; ++k) ok = ok && r.F64(&(*v)[k]);
  if (!ok) return InvalidData("viseme library: truncated header");
  if (!library.ellipsoid.Validate().ok()) return InvalidData("viseme library: bad ellipsoid");
  const uint32_t cap = VisemeLibraryLimits::kMaxDimension;
  if (mw < 2 || mh < 2 || mw > cap || mh > cap || tw < 8 || th < 8 || tw > cap || th > cap)
    return InvalidData("viseme library: map or texture size outside the caps");
  library.map.width = static_cast<int>(mw);
  library.map.height = static_cast<int>(mh);
  library.texture_width = static_cast<int>(tw);
  library.texture_height = static_cast<int>(th);
  Status geometry = library.map.Validate();
  if (!geometry.ok()) return InvalidData("viseme library: " + geometry.message());
  if (!DisplacementQuantiser(library.range_mm).Validate().ok())
    return InvalidData("viseme library: bad displacement range");
  const size_t map_pixels = static_cast<size_t>(mw) * mh;
  const size_t tex_pixels = static_cast<size_t>(tw) * th;
  const size_t expected = EntryBytes(library);
  const DisplacementQuantiser quantiser(library.range_mm);
  std::vector<uint8_t> raw, neutral_raw;
  for (int n = 0; n < count; ++n) {
    uint8_t id = 0;
    double time = 0;
    uint32_t compressed_size = 0;
    if (!r.U8(&id) || !r.F64(&time) || !r.U32(&compressed_size))
      return InvalidData("viseme library: truncated entry header");
    if (id >= kVisemeCount) return InvalidData("viseme library: viseme id outside 0..16");
    if ((n == 0) != (id == 0)) return InvalidData("viseme library: V_0 must be the first entry");
    const uint8_t* compressed = r.Take(compressed_size);
    if (!compressed) return InvalidData("viseme library: truncated entry");
    // A deflate stream expands at most ~1032x: refuse claims the input cannot back before
    // allocating the (capped) output.
    if (expected / 1032 > compressed_size) return InvalidData("viseme library: entry too short");
    raw.assign(expected, 0);
    uLongf out_size = expected;
    if (uncompress(raw.data(), &out_size, compressed, compressed_size) != Z_OK ||
        out_size != expected)
      return InvalidData("viseme library: corrupt entry data");
    if (n == 0) {
      neutral_raw = raw;
    } else {
      for (size_t k = 0; k < raw.size(); ++k)
        raw[k] = static_cast<uint8_t>(raw[k] + neutral_raw[k]);
    }
    VisemeEntry e;
    e.viseme = static_cast<Viseme>(id);
    e.source_time_s = time;
    ImageRgb8 packed(static_cast<int>(mw), static_cast<int>(mh));
    std::memcpy(packed.pixels.data(), raw.data(), map_pixels * 3);
    e.displacement = quantiser.Unpack(packed);
    e.texture = TextureMap(static_cast<int>(tw), static_cast<int>(th));
    std::memcpy(e.texture.pixels.data(), raw.data() + map_pixels * 3, tex_pixels * 3);
    e.flow_to_neutral = VisemeFlow(static_cast<int>(tw), static_cast<int>(th));
    const uint8_t* f = raw.data() + map_pixels * 3 + tex_pixels * 3;
    for (size_t k = 0; k < 2 * tex_pixels; ++k) {
      const auto q = static_cast<int16_t>(static_cast<uint16_t>(f[2 * k] | (f[2 * k + 1] << 8)));
      (k < tex_pixels ? e.flow_to_neutral.dx[k] : e.flow_to_neutral.dy[k - tex_pixels]) =
          static_cast<float>(q / kFlowScale);
    }
    library.entries.push_back(std::move(e));
  }
  if (r.remaining() != 0) return InvalidData("viseme library: trailing bytes");
  std::sort(library.entries.begin(), library.entries.end(),
            [](const VisemeEntry& a, const VisemeEntry& b) { return a.viseme < b.viseme; });
  Status valid = library.Validate();
  if (!valid.ok()) return InvalidData(valid.message());
  return library;
}

Status SaveVisemeLibrary(const std::string& path, const VisemeLibrary& library) {
  Result<std::vector<uint8_t>> bytes = EncodeVisemeLibrary(library);
  if (!bytes.ok()) return bytes.status();
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  if (!out) return IoError("cannot create " + path);
  out.write(reinterpret_cast<const char*>(bytes->data()),
            static_cast<std::streamsize>(bytes->size()));
  if (!out.flush()) return IoError("cannot write " + path);
  return Status::Ok();
}

Result<VisemeLibrary> LoadVisemeLibrary(const std::string& path) {
  std::ifstream in(path, std::ios::binary | std::ios::ate);
  if (!in) return IoError("cannot open " + path);
  const std::streamoff size = in.tellg();
  if (size < 0) return IoError("cannot read " + path);
  if (static_cast<uint64_t>(size) > VisemeLibraryLimits::kMaxFileBytes)
    return InvalidData(path + ": larger than a viseme library may be");
  std::vector<uint8_t> bytes(static_cast<size_t>(size));
  in.seekg(0);
  if (!in.read(reinterpret_cast<char*>(bytes.data()), size)) return IoError("cannot read " + path);
  Result<VisemeLibrary> library = DecodeVisemeLibrary(bytes.data(), bytes.size());
  if (!library.ok()) return library.status().WithContext(path);
  return library;
}

}  // namespace facecast
