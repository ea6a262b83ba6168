// Visual speech synthesis (thesis §6.2): eq. 6.1 weights, eq. 6.2-6.4 flow-aligned blending,
// the cross-fade baseline, and the viseme-mode packet format.
#include "facecast/capture/synthesis/speech_synthesis.h"

#include <algorithm>
#include <cmath>
#include <string>

namespace facecast {
namespace {

// Bilinear sample of a float grid at continuous pixel coordinates, clamped at the border.
inline float SampleGrid(const float* grid, int w, int h, float x, float y) {
  x = std::clamp(x, 0.f, static_cast<float>(w - 1));
  y = std::clamp(y, 0.f, static_cast<float>(h - 1));
  const int x0 = std::min(static_cast<int>(x), w - 2 < 0 ? 0 : w - 2);
  const int y0 = std::min(static_cast<int>(y), h - 2 < 0 ? 0 : h - 2);
  const int x1 = std::min(x0 + 1, w - 1), y1 = std::min(y0 + 1, h - 1);
  const float fx = x - x0, fy = y - y0;
  const float* r0 = grid + static_cast<size_t>(y0) * w;
  const float* r1 = grid + static_cast<size_t>(y1) * w;
  const float top = r0[x0] + (r0[x1] - r0[x0]) * fx;
  const float bottom = r1[x0] + (r1[x1] - r1[x0]) * fx;
  return top + (bottom - top) * fy;
}

// Bilinear RGB sample into out[3] (floats), clamped at the border.
inline void SampleRgb(const TextureMap& t, float x, float y, float out[3]) {
  x = std::clamp(x, 0.f, static_cast<float>(t.width - 1));
  y = std::clamp(y, 0.f, static_cast<float>(t.height - 1));
  const int x0 = std::min(static_cast<int>(x), t.width - 2);
  const int y0 = std::min(static_cast<int>(y), t.height - 2);
  const float fx = x - x0, fy = y - y0;
  const uint8_t* a = t.At(x0, y0);
  const uint8_t* b = t.At(x0 + 1, y0);
  const uint8_t* c = t.At(x0, y0 + 1);
  const uint8_t* d = t.At(x0 + 1, y0 + 1);
  for (int ch = 0; ch < 3; ++ch) {
    const float top = a[ch] + (b[ch] - a[ch]) * fx;
    const float bottom = c[ch] + (d[ch] - c[ch]) * fx;
    out[ch] = top + (bottom - top) * fy;
  }
}

// Displacement sample: bilinear where all four neighbours are measured, else the nearest
// measured neighbour; false where the nearest pixel has no measurement.
inline bool SampleDisplacement(const DisplacementMap& m, float x, float y, double* out) {
  x = std::clamp(x, 0.f, static_cast<float>(m.width - 1));
  y = std::clamp(y, 0.f, static_cast<float>(m.height - 1));
  const int x0 = std::min(static_cast<int>(x), m.width - 2);
  const int y0 = std::min(static_cast<int>(y), m.height - 2);
  const float fx = x - x0, fy = y - y0;
  const size_t i00 = m.Index(x0, y0), i10 = i00 + 1, i01 = i00 + m.width, i11 = i01 + 1;
  if (m.mask[i00] && m.mask[i10] && m.mask[i01] && m.mask[i11]) {
    const double top = m.distance_mm[i00] + (m.distance_mm[i10] - m.distance_mm[i00]) * fx;
    const double bottom = m.distance_mm[i01] + (m.distance_mm[i11] - m.distance_mm[i01]) * fx;
    *out = top + (bottom - top) * fy;
    return true;
  }
  const size_t nearest = m.Index(fx < 0.5f ? x0 : x0 + 1, fy < 0.5f ? y0 : y0 + 1);
  if (!m.mask[nearest]) return false;
  *out = m.distance_mm[nearest];
  return true;
}

}  // namespace

double VisemeWeight(double t, double t_j, double start_k, double t_k) {
  double w;
  if (t <= start_k)
    w = start_k > t_j ? (t - t_j) / (2 * (start_k - t_j)) : 0.5;
  else
    w = t_k > start_k ? 0.5 + (t - start_k) / (2 * (t_k - start_k)) : 1.0;
  return std::clamp(w, 0.0, 1.0);
}

Status SynthesisOptions::Validate() const {
  if (!(frame_rate >= 1 && frame_rate <= 240)) return InvalidArgument("frame rate outside 1..240");
  if (inverse_iterations < 0 || inverse_iterations > 10)
    return InvalidArgument("inverse iterations outside 0..10");
  return Status::Ok();
}

VisemeSynthesiser::VisemeSynthesiser(VisemeLibrary library, const SynthesisOptions& options)
    : library_(std::move(library)), options_(options) {}

Result<VisemeSynthesiser> VisemeSynthesiser::Create(VisemeLibrary library,
                                                    const SynthesisOptions& options) {
  FACECAST_RETURN_IF_ERROR(options.Validate());
  FACECAST_RETURN_IF_ERROR(library.Validate());
  return VisemeSynthesiser(std::move(library), options);
}

int VisemeSynthesiser::FrameCount(const VisemeTimeline& timeline) const {
  if (timeline.empty()) return 0;
  return std::max(1,
                  static_cast<int>(std::ceil(timeline.back().end_s * options_.frame_rate - 1e-9)));
}

SynthesisSample VisemeSynthesiser::Sample(const VisemeTimeline& timeline, double t) const {
  SynthesisSample s;
  if (timeline.empty()) return s;
  if (t <= timeline.front().Middle()) {
    s.from = s.to = timeline.front().viseme;
    return s;
  }
  if (t >= timeline.back().Middle()) {
    s.from = s.to = timeline.back().viseme;
    return s;
  }
  // First k with t_k > t; then t_j <= t < t_k with j = k - 1.
  const auto it =
      std::upper_bound(timeline.begin(), timeline.end(), t,
                       [](double time, const TimedViseme& v) { return time < v.Middle(); });
  const TimedViseme& k = *it;
  const TimedViseme& j = *(it - 1);
  s.from = j.viseme;
  s.to = k.viseme;
  s.weight = VisemeWeight(t, j.Middle(), k.start_s, k.Middle());
  return s;
}

const VisemeEntry& VisemeSynthesiser::Entry(Viseme viseme) {
  if (const VisemeEntry* e = library_.Find(viseme)) return *e;
  ++fallbacks_;
  return *library_.Find(Viseme::kSilence);  // Validate() guarantees V_0
}

Status VisemeSynthesiser::Synthesise(const VisemeTimeline& timeline, double t_s,
                                     DisplacementMap* displacement, TextureMap* texture) {
  return Synthesise(Sample(timeline, t_s), displacement, texture);
}

Status VisemeSynthesiser::Synthesise(const SynthesisSample& sample, DisplacementMap* displacement,
                                     TextureMap* texture) {
  if (!displacement || !texture) return InvalidArgument("synthesis: null output");
  if (!(sample.weight >= 0 && sample.weight <= 1))
    return InvalidArgument("synthesis: W outside [0, 1]");
  const VisemeEntry& vj = Entry(sample.from);
  const VisemeEntry& vk = Entry(sample.to);
  const float w = static_cast<float>(sample.weight);
  const int tw = library_.texture_width, th = library_.texture_height;
  const size_t tex_pixels = static_cast<size_t>(tw) * th;
  align_j_x_.assign(tex_pixels, 0.f);
  align_j_y_.assign(tex_pixels, 0.f);
  align_k_x_.assign(tex_pixels, 0.f);
  align_k_y_.assign(tex_pixels, 0.f);
  if (options_.mode == BlendMode::kFlowAligned && &vj != &vk) {
    // F_t = (1 - W) F_j,0 + W F_k,0 (neutral-frame coordinates). A pixel y of V_t is the
    // neutral point x with x + F_t(x) = y; V_j and V_k hold it at y + (F_j - F_t)(x) and
    // y + (F_k - F_t)(x): the aligning fields of eq. 6.2-6.3, W (F_j - F_k) and
    // (1 - W)(F_k - F_j).
    const float* fjx = vj.flow_to_neutral.dx.data();
    const float* fjy = vj.flow_to_neutral.dy.data();
    const float* fkx = vk.flow_to_neutral.dx.data();
    const float* fky = vk.flow_to_neutral.dy.data();
    for (int y = 0; y < th; ++y) {
      for (int x = 0; x < tw; ++x) {
        float px = static_cast<float>(x), py = static_cast<float>(y);
        for (int it = 0; it < options_.inverse_iterations; ++it) {
          const float ftx =
              (1 - w) * SampleGrid(fjx, tw, th, px, py) + w * SampleGrid(fkx, tw, th, px, py);
          const float fty =
              (1 - w) * SampleGrid(fjy, tw, th, px, py) + w * SampleGrid(fky, tw, th, px, py);
          px = x - ftx;
          py = y - fty;
        }
        const float dx = SampleGrid(fjx, tw, th, px, py) - SampleGrid(fkx, tw, th, px, py);
        const float dy = SampleGrid(fjy, tw, th, px, py) - SampleGrid(fky, tw, th, px, py);
        const size_t n = static_cast<size_t>(y) * tw + x;
        align_j_x_[n] = w * dx;
        align_j_y_[n] = w * dy;
        align_k_x_[n] = -(1 - w) * dx;
        align_k_y_[n] = -(1 - w) * dy;
      }
    }
  }
  // Eq. 6.4 with W weighting V_k (W = 0 at t_j must give V_j; see docs/synthesis.md).
  if (texture->width != tw || texture->height != th) *texture = TextureMap(tw, th);
  for (int y = 0; y < th; ++y) {
    for (int x = 0; x < tw; ++x) {
      const size_t n = static_cast<size_t>(y) * tw + x;
      float a[3], b[3];
      SampleRgb(vj.texture, x + align_j_x_[n], y + align_j_y_[n], a);
      SampleRgb(vk.texture, x + align_k_x_[n], y + align_k_y_[n], b);
      uint8_t* out = texture->At(x, y);
      for (int ch = 0; ch < 3; ++ch)
        out[ch] = static_cast<uint8_t>(std::clamp((1 - w) * a[ch] + w * b[ch] + 0.5f, 0.f, 255.f));
    }
  }
  const int mw = library_.map.width, mh = library_.map.height;
  if (displacement->width != mw || displacement->height != mh)
    *displacement = DisplacementMap(mw, mh);
  const float sx = static_cast<float>(tw) / mw, sy = static_cast<float>(th) / mh;
  for (int j = 0; j < mh; ++j) {
    const float v = (j + 0.5f) * sy - 0.5f;
    for (int i = 0; i < mw; ++i) {
      const float u = (i + 0.5f) * sx - 0.5f;
      const float ajx = SampleGrid(align_j_x_.data(), tw, th, u, v) / sx;
      const float ajy = SampleGrid(align_j_y_.data(), tw, th, u, v) / sy;
      const float akx = SampleGrid(align_k_x_.data(), tw, th, u, v) / sx;
      const float aky = SampleGrid(align_k_y_.data(), tw, th, u, v) / sy;
      double dj = 0, dk = 0;
      const bool ok = SampleDisplacement(vj.displacement, i + ajx, j + ajy, &dj) &&
                      SampleDisplacement(vk.displacement, i + akx, j + aky, &dk);
      const size_t n = displacement->Index(i, j);
      displacement->mask[n] = ok;
      displacement->distance_mm[n] = ok ? (1 - sample.weight) * dj + sample.weight * dk : 0.0;
    }
  }
  return Status::Ok();
}

Result<EllipsoidFrame> VisemeSynthesiser::Frame(const VisemeTimeline& timeline, uint32_t index,
                                                const Ellipsoid& ellipsoid, const Pose& pose) {
  DisplacementMap displacement;
  EllipsoidFrame frame;
  FACECAST_RETURN_IF_ERROR(
      Synthesise(timeline, index / options_.frame_rate, &displacement, &frame.texture));
  frame.displacement = DisplacementQuantiser(library_.range_mm).Pack(displacement);
  frame.ellipsoid = ellipsoid;
  frame.pose = pose;
  frame.index = index;
  frame.timestamp_us = static_cast<int64_t>(std::llround(index * 1e6 / options_.frame_rate));
  return frame;
}

// ---------------------------------------------------------------------------------------
// Viseme-mode packets.
namespace {

constexpr double kRotationStep = 1e-4;     // rad
constexpr double kTranslationStep = 0.05;  // mm
constexpr int kMaxEvents = 64;
constexpr int64_t kMaxTimeMs = 10'000'000;

void PutVarint(std::vector<uint8_t>* out, uint64_t v) {
  while (v >= 0x80) {
    out->push_back(static_cast<uint8_t>(v | 0x80));
    v >>= 7;
  }
  out->push_back(static_cast<uint8_t>(v));
}
void PutSigned(std::vector<uint8_t>* out, int64_t v) {
  PutVarint(out, (static_cast<uint64_t>(v) << 1) ^ static_cast<uint64_t>(v >> 63));
}
bool GetVarint(const uint8_t* data, size_t size, size_t* pos, uint64_t* v) {
  *v = 0;
  for (int shift = 0; shift < 64; shift += 7) {
    if (*pos >= size) return false;
    const uint8_t b = data[(*pos)++];
    *v |= static_cast<uint64_t>(b & 0x7f) << shift;
    if (!(b & 0x80)) return true;
  }
  return false;
}
bool GetSigned(const uint8_t* data, size_t size, size_t* pos, int64_t* v) {
  uint64_t u;
  if (!GetVarint(data, size, pos, &u)) return false;
  *v = static_cast<int64_t>(u >> 1) ^ -static_cast<int64_t>(u & 1);
  return true;
}
int64_t Quantise(double v, double step) {
  return static_cast<int64_t>(std::llround(std::clamp(v / step, -1e12, 1e12)));
}
double PoseComponent(const Pose& p, int k) {
  return k < 3 ? p.rotation[k] : p.translation_mm[k - 3];
}

}  // namespace

std::vector<uint8_t> EncodeVisemePacket(const VisemeStreamPacket& packet, const Pose& previous) {
  std::vector<uint8_t> out;
  PutVarint(&out, static_cast<uint64_t>(std::clamp<int64_t>(packet.time_ms, 0, kMaxTimeMs)));
  PutVarint(&out, std::min<size_t>(packet.events.size(), kMaxEvents));
  int written = 0;
  for (const TimedViseme& e : packet.events) {
    if (written++ == kMaxEvents) break;
    const int64_t start = std::llround(e.start_s * 1000);
    const int64_t end = std::llround(e.end_s * 1000);
    out.push_back(static_cast<uint8_t>(e.viseme));
    PutSigned(&out, start - packet.time_ms);
    PutVarint(&out, static_cast<uint64_t>(std::max<int64_t>(end - start, 0)));
  }
  for (int k = 0; k < 6; ++k) {
    const double step = k < 3 ? kRotationStep : kTranslationStep;
    PutSigned(&out, Quantise(PoseComponent(packet.pose, k), step) -
                        Quantise(PoseComponent(previous, k), step));
  }
  return out;
}

Result<VisemeStreamPacket> DecodeVisemePacket(const uint8_t* data, size_t size,
                                              const Pose& previous) {
  size_t pos = 0;
  uint64_t time = 0, count = 0;
  if (!GetVarint(data, size, &pos, &time) || time > static_cast<uint64_t>(kMaxTimeMs))
    return InvalidData("viseme packet: bad time");
  if (!GetVarint(data, size, &pos, &count) || count > kMaxEvents)
    return InvalidData("viseme packet: bad event count");
  VisemeStreamPacket packet;
  packet.time_ms = static_cast<int64_t>(time);
  for (uint64_t n = 0; n < count; ++n) {
    if (pos >= size) return InvalidData("viseme packet: truncated event");
    const uint8_t id = data[pos++];
    int64_t offset = 0;
    uint64_t duration = 0;
    if (id >= kVisemeCount) return InvalidData("viseme packet: viseme id outside 0..16");
    if (!GetSigned(data, size, &pos, &offset) || !GetVarint(data, size, &pos, &duration) ||
        std::abs(offset) > kMaxTimeMs || duration > static_cast<uint64_t>(kMaxTimeMs))
      return InvalidData("viseme packet: bad event times");
    const int64_t start = packet.time_ms + offset;
    packet.events.push_back({static_cast<Viseme>(id), start / 1000.0,
                             (start + static_cast<int64_t>(duration)) / 1000.0});
  }
  for (int k = 0; k < 6; ++k) {
    int64_t delta = 0;
    if (!GetSigned(data, size, &pos, &delta) || std::abs(delta) > (int64_t{1} << 40))
      return InvalidData("viseme packet: bad pose");
    const double step = k < 3 ? kRotationStep : kTranslationStep;
    const double value = (Quantise(PoseComponent(previous, k), step) + delta) * step;
    if (k < 3)
      packet.pose.rotation[k] = value;
    else
      packet.pose.translation_mm[k - 3] = value;
  }
  if (pos != size) return InvalidData("viseme packet: trailing bytes");
  return packet;
}

}  // namespace facecast
