#include "yuv_to_rgb.h"

#include <algorithm>
#include <map>
#include <mutex>
#include <utility>

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

namespace facecast::av {
namespace {

struct SwsDeleter {
  void operator()(SwsContext* context) const { sws_freeContext(context); }
};
using SwsPtr = std::unique_ptr<SwsContext, SwsDeleter>;

SwsPtr Context(int src_w, int src_h, AVPixelFormat src, int dst_w, int dst_h, AVPixelFormat dst) {
  return SwsPtr(sws_getContext(src_w, src_h, src, dst_w, dst_h, dst, kColourSwsFlags, nullptr,
                               nullptr, nullptr));
}

// A YUV 4:2:0 picture in three tightly packed planes.
struct Planes {
  Planes(int w, int h)
      : width(w),
        height(h),
        y(static_cast<size_t>(w) * h),
        u(static_cast<size_t>(w / 2) * (h / 2)),
        v(u.size()) {}
  int width, height;
  std::vector<uint8_t> y, u, v;

  AVFrame Frame() {
    AVFrame frame{};
    frame.format = AV_PIX_FMT_YUV420P;
    frame.width = width;
    frame.height = height;
    frame.data[0] = y.data();
    frame.data[1] = u.data();
    frame.data[2] = v.data();
    frame.linesize[0] = width;
    frame.linesize[1] = frame.linesize[2] = width / 2;
    return frame;
  }
};

std::vector<uint8_t> SwsRgb(SwsContext* context, Planes& planes) {
  std::vector<uint8_t> rgb(static_cast<size_t>(planes.width) * planes.height * 3);
  const AVFrame frame = planes.Frame();
  uint8_t* destination[1] = {rgb.data()};
  const int stride[1] = {planes.width * 3};
  sws_scale(context, frame.data, frame.linesize, 0, planes.height, destination, stride);
  return rgb;
}

// One output row of vertically filtered chroma: clip(floor((2048 + sum w_t row_t[x]) / 4096)).
void FilterRow(const uint8_t* plane, ptrdiff_t stride, int first, const std::array<int16_t, 4>& w,
               int n, uint8_t* out) {
  const uint8_t* r0 = plane + first * stride;
  const uint8_t* r1 = r0 + stride;
  const uint8_t* r2 = r1 + stride;
  const uint8_t* r3 = r2 + stride;
  int x = 0;
#if defined(__SSE2__)
  // Pairs of rows times pairs of weights (pmaddwd), exact in 32 bits; the saturating packs
  // are the clip to 0..255.
  const __m128i w01 = _mm_set1_epi32(static_cast<int32_t>(
      static_cast<uint16_t>(w[0]) | (static_cast<uint32_t>(static_cast<uint16_t>(w[1])) << 16)));
  const __m128i w23 = _mm_set1_epi32(static_cast<int32_t>(
      static_cast<uint16_t>(w[2]) | (static_cast<uint32_t>(static_cast<uint16_t>(w[3])) << 16)));
  const __m128i zero = _mm_setzero_si128(), round = _mm_set1_epi32(2048);
  for (; x + 8 <= n; x += 8) {
    auto load = [&](const uint8_t* row) {
      return _mm_unpacklo_epi8(_mm_loadl_epi64(reinterpret_cast<const __m128i*>(row + x)), zero);
    };
    const __m128i a0 = load(r0), a1 = load(r1), a2 = load(r2), a3 = load(r3);
    const __m128i lo = _mm_add_epi32(_mm_madd_epi16(_mm_unpacklo_epi16(a0, a1), w01),
                                     _mm_madd_epi16(_mm_unpacklo_epi16(a2, a3), w23));
    const __m128i hi = _mm_add_epi32(_mm_madd_epi16(_mm_unpackhi_epi16(a0, a1), w01),
                                     _mm_madd_epi16(_mm_unpackhi_epi16(a2, a3), w23));
    const __m128i words = _mm_packs_epi32(_mm_srai_epi32(_mm_add_epi32(lo, round), 12),
                                          _mm_srai_epi32(_mm_add_epi32(hi, round), 12));
    _mm_storel_epi64(reinterpret_cast<__m128i*>(out + x), _mm_packus_epi16(words, words));
  }
#endif
  for (; x < n; ++x) {
    const int sum = 2048 + w[0] * r0[x] + w[1] * r1[x] + w[2] * r2[x] + w[3] * r3[x];
    out[x] = static_cast<uint8_t>(std::clamp(sum >> 12, 0, 255));
  }
}

}  // namespace

std::shared_ptr<const Yuv420ToRgb> Yuv420ToRgb::For(int width, int height) {
  static std::mutex mutex;
  static std::map<std::pair<int, int>, std::shared_ptr<const Yuv420ToRgb>> cache;
  const std::lock_guard<std::mutex> lock(mutex);
  auto [it, inserted] = cache.try_emplace({width, height});
  if (inserted) it->second = Measure(width, height);  // null (kept) when it does not match
  return it->second;
}

std::unique_ptr<Yuv420ToRgb> Yuv420ToRgb::Measure(int width, int height) {
  if (width % 2 || height % 2 || width < 64 || height < 8 || width > 16384 || height > 16384)
    return nullptr;
  auto converter = std::unique_ptr<Yuv420ToRgb>(new Yuv420ToRgb());
  converter->width_ = width;
  converter->height_ = height;
  if (!converter->MeasureFilter() || !converter->MeasureTables()) return nullptr;
  // The test: random luma and chroma in the upper half, hard chroma edges in the lower half
  // (the filter's overshoot beyond 0..255), against sws_scale at this size.
  SwsPtr reference = Context(width, height, AV_PIX_FMT_YUV420P, width, height, AV_PIX_FMT_RGB24);
  if (!reference) return nullptr;
  Planes test(width, height);
  uint32_t state = 2463534242u;
  auto next = [&] { return static_cast<uint8_t>((state = state * 1664525u + 1013904223u) >> 24); };
  for (uint8_t& y : test.y) y = next();
  const int cw = width / 2, ch = height / 2;
  for (int r = 0; r < ch; ++r)
    for (int x = 0; x < cw; ++x) {
      const size_t k = static_cast<size_t>(r) * cw + x;
      const bool edges = r >= ch / 2;
      test.u[k] = edges ? ((r / (1 + x % 3)) % 2 ? 255 : 0) : next();
      test.v[k] = edges ? ((x / (1 + r % 3)) % 2 ? 0 : 255) : next();
    }
  const std::vector<uint8_t> expected = SwsRgb(reference.get(), test);
  std::vector<uint8_t> got(expected.size());
  const AVFrame frame = test.Frame();
  converter->Convert(&frame, got.data(), width * 3);
  if (got != expected) return nullptr;
  return converter;
}

bool Yuv420ToRgb::MeasureFilter() {
  // Gray pictures of the chroma plane's size scaled to the output height take the same
  // vertical filter (same sizes, positions and flags) and show it at 16-bit precision:
  // out = floor((8 + sum w_t in_t) / 16). A picture of 128 plus impulses of +32 (column x:
  // rows r = x mod 32) gives 2 w per impulse against the flat picture.
  constexpr int kPeriod = 32, kReach = 8;  // taps are sought within kReach rows of the centre
  const int cw = width_ / 2, ch = height_ / 2;
  SwsPtr scale = Context(cw, ch, AV_PIX_FMT_GRAY8, cw, height_, AV_PIX_FMT_GRAY16LE);
  if (!scale) return false;
  auto run = [&](const std::vector<uint8_t>& in) {
    std::vector<uint16_t> out(static_cast<size_t>(cw) * height_);
    const uint8_t* source[1] = {in.data()};
    const int source_stride[1] = {cw};
    uint8_t* destination[1] = {reinterpret_cast<uint8_t*>(out.data())};
    const int destination_stride[1] = {cw * 2};
    sws_scale(scale.get(), source, source_stride, 0, ch, destination, destination_stride);
    return out;
  };
  std::vector<uint8_t> flat(static_cast<size_t>(cw) * ch, 128), pulses = flat;
  for (int r = 0; r < ch; ++r)
    for (int x = 0; x < cw; ++x)
      if (r % kPeriod == x % kPeriod) pulses[static_cast<size_t>(r) * cw + x] = 128 + 32;
  const std::vector<uint16_t> base = run(flat), response = run(pulses);
  rows_.resize(static_cast<size_t>(height_));
  for (int y = 0; y < height_; ++y) {
    const int centre = y * ch / height_;
    int first = -1, last = -1;
    int weights[2 * kReach + 1] = {};
    for (int r = std::max(0, centre - kReach); r <= std::min(ch - 1, centre + kReach); ++r) {
      const size_t k = static_cast<size_t>(y) * cw + r % kPeriod;
      const int diff = static_cast<int>(response[k]) - static_cast<int>(base[k]);
      if (diff % 2 != 0) return false;  // not the 16-bit scaler assumed
      if (diff == 0) continue;
      weights[r - centre + kReach] = diff / 2;
      if (first < 0) first = r;
      last = r;
    }
    if (first < 0 || last - first >= 4) return false;
    Taps& taps = rows_[static_cast<size_t>(y)];
    taps.first = std::clamp(first, 0, ch - 4);
    taps.weights.fill(0);
    for (int r = first; r <= last; ++r)
      taps.weights[static_cast<size_t>(r - taps.first)] =
          static_cast<int16_t>(weights[r - centre + kReach]);
  }
  return true;
}

bool Yuv420ToRgb::MeasureTables() {
  // Chroma constant down every column is exact through any filter whose taps sum to 4096, so
  // a 512 x 256 picture with Y = row and U or V = chroma column shows R(Y, V), B(Y, U) and
  // the green profiles G(Y, 128, V), G(Y, U, 128) for every value.
  SwsPtr probe = Context(512, 256, AV_PIX_FMT_YUV420P, 512, 256, AV_PIX_FMT_RGB24);
  if (!probe) return false;
  Planes planes(512, 256);
  for (int y = 0; y < 256; ++y)
    std::fill_n(&planes.y[static_cast<size_t>(y) * 512], 512, static_cast<uint8_t>(y));
  auto sweep = [&](std::vector<uint8_t>* varying, std::vector<uint8_t>* fixed) {
    for (int r = 0; r < 128; ++r)
      for (int x = 0; x < 256; ++x) {
        (*varying)[static_cast<size_t>(r) * 256 + x] = static_cast<uint8_t>(x);
        (*fixed)[static_cast<size_t>(r) * 256 + x] = 128;
      }
    return SwsRgb(probe.get(), planes);
  };
  const std::vector<uint8_t> by_v = sweep(&planes.v, &planes.u), by_u = sweep(&planes.u, &planes.v);
  red_.resize(256 * 256);
  blue_.resize(256 * 256);
  std::vector<uint8_t> green_v(256 * 256), green_u(256 * 256);  // [chroma * 256 + Y]
  for (int c = 0; c < 256; ++c)
    for (int y = 0; y < 256; ++y) {
      const size_t pixel = (static_cast<size_t>(y) * 512 + 2 * c) * 3,
                   k = static_cast<size_t>(c) * 256 + y;
      red_[k] = by_v[pixel];
      green_v[k] = by_v[pixel + 1];
      blue_[k] = by_u[pixel + 2];
      green_u[k] = by_u[pixel + 1];
    }
  // G(Y, U, V) = T[Y + a(U) + b(V)] for one increasing table T: each profile is the U = V =
  // 128 profile shifted by a whole number of entries, found from one unclipped value (T
  // rises by one or two per entry there, so a value occurs at most once) and checked on all.
  const uint8_t* reference = &green_u[128 * 256];
  int position[256];
  std::fill(std::begin(position), std::end(position), -1);
  for (int y = 0; y < 256; ++y) position[reference[y]] = position[reference[y]] < 0 ? y : -2;
  auto shift_of = [&](const uint8_t* profile, int* shift) {
    for (int y = 0; y < 256; ++y) {
      const int value = profile[y];
      if (value == 0 || value == 255 || position[value] < 0) continue;
      const int s = position[value] - y;
      for (int t = std::max(0, -s); t < std::min(256, 256 - s); ++t)
        if (profile[t] != reference[t + s]) return false;
      *shift = s;
      return true;
    }
    return false;
  };
  for (int c = 0; c < 256; ++c)
    if (!shift_of(&green_u[static_cast<size_t>(c) * 256], &green_u_[static_cast<size_t>(c)]) ||
        !shift_of(&green_v[static_cast<size_t>(c) * 256], &green_v_[static_cast<size_t>(c)]))
      return false;
  const auto [u_min, u_max] = std::minmax_element(green_u_.begin(), green_u_.end());
  const auto [v_min, v_max] = std::minmax_element(green_v_.begin(), green_v_.end());
  const int low = *u_min + *v_min, high = *u_max + *v_max;
  const int u_base = -*u_min, v_base = -*v_min;
  const int size = 256 + high - low;
  std::vector<int> table(static_cast<size_t>(size), -1);
  auto put = [&](int index, int value) {
    int& entry = table[static_cast<size_t>(index)];
    if (entry >= 0 && entry != value) return false;
    entry = value;
    return true;
  };
  for (int c = 0; c < 256; ++c)
    for (int y = 0; y < 256; ++y) {
      const size_t k = static_cast<size_t>(c) * 256 + y;
      if (!put(y + green_u_[static_cast<size_t>(c)] + u_base + green_v_[128] + v_base,
               green_u[k]) ||
          !put(y + green_u_[128] + u_base + green_v_[static_cast<size_t>(c)] + v_base, green_v[k]))
        return false;
    }
  // Beyond the measured entries T is clipped (constant); inside it must be complete.
  const auto known = [&](int v) { return v >= 0; };
  const auto first = std::find_if(table.begin(), table.end(), known);
  const auto last = std::find_if(table.rbegin(), table.rend(), known);
  if (first == table.end()) return false;
  std::fill(table.begin(), first, *first);
  std::fill(table.rbegin(), last, *last);
  if (std::find(table.begin(), table.end(), -1) != table.end()) return false;
  green_.assign(table.begin(), table.end());
  for (int& s : green_u_) s += u_base;
  for (int& s : green_v_) s += v_base;
  return true;
}

void Yuv420ToRgb::Convert(const AVFrame* frame, uint8_t* rgb, int stride) const {
  const int cw = width_ / 2;
  thread_local std::vector<uint8_t> chroma;
  chroma.resize(static_cast<size_t>(cw) * 2);
  uint8_t* u = chroma.data();
  uint8_t* v = u + cw;
  for (int y = 0; y < height_; ++y) {
    const Taps& taps = rows_[static_cast<size_t>(y)];
    FilterRow(frame->data[1], frame->linesize[1], taps.first, taps.weights, cw, u);
    FilterRow(frame->data[2], frame->linesize[2], taps.first, taps.weights, cw, v);
    const uint8_t* luma = frame->data[0] + static_cast<ptrdiff_t>(y) * frame->linesize[0];
    uint8_t* out = rgb + static_cast<ptrdiff_t>(y) * stride;
    for (int i = 0; i < cw; ++i, out += 6) {
      const uint8_t* r = &red_[static_cast<size_t>(v[i]) * 256];
      const uint8_t* g = &green_[static_cast<size_t>(green_u_[u[i]] + green_v_[v[i]])];
      const uint8_t* b = &blue_[static_cast<size_t>(u[i]) * 256];
      const uint8_t y0 = luma[2 * i], y1 = luma[2 * i + 1];
      out[0] = r[y0];
      out[1] = g[y0];
      out[2] = b[y0];
      out[3] = r[y1];
      out[4] = g[y1];
      out[5] = b[y1];
    }
  }
}

}  // namespace facecast::av
