#include "facecast/capture/analysis/denoise.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <string>

#include "facecast/model/geometry.h"

namespace facecast {
namespace {

constexpr size_t kMaxFrames = 100000;
constexpr int kMaxTextureDimension = 16384;

Status CheckTextures(const std::vector<TextureMap>& textures) {
  if (textures.empty()) return InvalidArgument("no texture to filter");
  if (textures.size() > kMaxFrames) return ResourceExhausted("sequence longer than 100000 frames");
  const int w = textures[0].width, h = textures[0].height;
  if (w <= 0 || h <= 0 || w > kMaxTextureDimension || h > kMaxTextureDimension)
    return InvalidArgument("texture size out of range");
  const size_t bytes = static_cast<size_t>(w) * h * 3;
  for (size_t t = 0; t < textures.size(); ++t)
    if (textures[t].width != w || textures[t].height != h || textures[t].pixels.size() != bytes)
      return InvalidArgument("texture " + std::to_string(t) + " has a different size");
  return Status::Ok();
}

/// The guide of one channel: its (2 r + 1)^2 box mean (cut at the edges).
std::vector<float> Guide(const TextureMap& t, int channel, int r) {
  const int w = t.width, h = t.height;
  const size_t n = static_cast<size_t>(w) * h;
  std::vector<float> value(n), rows(n), out(n);
  for (size_t k = 0; k < n; ++k) value[k] = t.pixels[3 * k + static_cast<size_t>(channel)];
  if (r == 0) return value;
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      float s = 0;
      const int a = std::max(0, x - r), b = std::min(w - 1, x + r);
      for (int i = a; i <= b; ++i) s += value[static_cast<size_t>(y) * w + i];
      rows[static_cast<size_t>(y) * w + x] = s / static_cast<float>(b - a + 1);
    }
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      float s = 0;
      const int a = std::max(0, y - r), b = std::min(h - 1, y + r);
      for (int j = a; j <= b; ++j) s += rows[static_cast<size_t>(j) * w + x];
      out[static_cast<size_t>(y) * w + x] = s / static_cast<float>(b - a + 1);
    }
  return out;
}

/// The box means of the three channels of a texture.
TextureGuide MakeGuide(const TextureMap& t, int radius) {
  TextureGuide g;
  for (int c = 0; c < 3; ++c) g[c] = Guide(t, c, radius);
  return g;
}

/// Frames [first, last] of the filtered texture sequence; guide[t] = MakeGuide(in[t]).
std::vector<TextureMap> FilterTextureFrames(const std::vector<const TextureMap*>& in,
                                            const std::vector<const TextureGuide*>& guide,
                                            const TextureFilterOptions& o, int first, int last) {
  const int frames = static_cast<int>(in.size());
  const int w = in[0]->width, h = in[0]->height;
  const size_t n = static_cast<size_t>(w) * h;
  double sigma = o.guide_noise;
  if (sigma <= 0 && frames > 1) {
    // Up to 16 frame pairs and about 2^20 differences.
    std::vector<float> diffs;
    const size_t step = std::max<size_t>(1, (in.size() - 1) / 16);
    const size_t pairs = (in.size() - 2) / step + 1;
    const size_t stride = std::max<size_t>(1, pairs * 3 * n / (1u << 20));
    for (size_t t = 1; t < in.size(); t += step)
      for (int c = 0; c < 3; ++c)
        for (size_t k = t % stride; k < n; k += stride)
          diffs.push_back(std::abs((*guide[t])[c][k] - (*guide[t - 1])[c][k]));
    sigma = RobustNoiseSigma(&diffs);
  }
  const double s = o.range_sigmas * std::max(sigma, 1e-3);
  const double inv_two_s2 = 1.0 / (2 * s * s);
  const int half = o.temporal_size / 2;
  std::vector<double> ft(2 * 64 + 1);
  for (int d = -64; d <= 64; ++d)
    ft[d + 64] = std::exp(-d * d / (2 * o.sigma_temporal_frames * o.sigma_temporal_frames));

  std::vector<TextureMap> out;
  for (int t = first; t <= last; ++t) {
    int lo = t - half, hi = t + half;
    if (o.full_window_at_ends) {
      if (lo < 0) {
        hi -= lo;
        lo = 0;
      }
      if (hi > frames - 1) {
        lo -= hi - (frames - 1);
        hi = frames - 1;
      }
    }
    lo = std::max(0, lo);
    hi = std::min(frames - 1, hi);
    TextureMap result(w, h);
    for (size_t k = 0; k < n; ++k) {
      double acc[3] = {0, 0, 0}, sum = 0;
      for (int tau = lo; tau <= hi; ++tau) {
        double d = 0;  // the largest channel difference of the guide
        for (int c = 0; c < 3; ++c)
          d = std::max(d, std::abs(double{(*guide[tau])[c][k]} - double{(*guide[t])[c][k]}));
        const double wt = ft[tau - t + 64] * std::exp(-d * d * inv_two_s2);
        const uint8_t* p = &in[tau]->pixels[3 * k];
        acc[0] += wt * p[0];
        acc[1] += wt * p[1];
        acc[2] += wt * p[2];
        sum += wt;
      }
      for (int c = 0; c < 3; ++c)
        result.pixels[3 * k + c] =
            static_cast<uint8_t>(std::clamp(std::lround(acc[c] / sum), 0L, 255L));
    }
    out.push_back(std::move(result));
  }
  return out;
}

bool HasMaps(const std::vector<DenoiseFrame>& f) { return f[0].map.width > 0; }
bool HasTextures(const std::vector<DenoiseFrame>& f) { return !f[0].texture.empty(); }

}  // namespace

Status TextureFilterOptions::Validate() const {
  if (temporal_size < 0 || temporal_size > 64)
    return InvalidArgument("texture temporal window " + std::to_string(temporal_size) +
                           " outside 0..64");
  if (!(sigma_temporal_frames > 0 && sigma_temporal_frames < 1e4))
    return InvalidArgument("texture temporal sigma must be positive");
  if (!(range_sigmas >= 0.5 && range_sigmas <= 20))
    return InvalidArgument("texture range_sigmas outside 0.5..20");
  if (guide_radius < 0 || guide_radius > 4) return InvalidArgument("guide radius outside 0..4");
  if (!(guide_noise >= 0 && guide_noise < 256))
    return InvalidArgument("guide noise outside 0..256");
  return Status::Ok();
}

Result<std::vector<TextureMap>> FilterTextureSequence(const std::vector<TextureMap>& registered,
                                                      const TextureFilterOptions& options) {
  FACECAST_RETURN_IF_ERROR(options.Validate());
  FACECAST_RETURN_IF_ERROR(CheckTextures(registered));
  std::vector<TextureGuide> guides;
  std::vector<const TextureMap*> in;
  std::vector<const TextureGuide*> guide;
  for (const TextureMap& t : registered) guides.push_back(MakeGuide(t, options.guide_radius));
  for (size_t t = 0; t < registered.size(); ++t) {
    in.push_back(&registered[t]);
    guide.push_back(&guides[t]);
  }
  return FilterTextureFrames(in, guide, options, 0, static_cast<int>(registered.size()) - 1);
}

Status DenoiseOptions::Validate() const {
  FACECAST_RETURN_IF_ERROR(shape.Validate());
  FACECAST_RETURN_IF_ERROR(texture.Validate());
  const int g = std::max(shape.temporal_size, texture.temporal_size);
  if (lookahead_frames < 0 || lookahead_frames > g / 2)
    return InvalidArgument("lookahead " + std::to_string(lookahead_frames) + " outside 0.." +
                           std::to_string(g / 2));
  return Status::Ok();
}

Result<std::vector<DenoiseFrame>> DenoiseSequence(const std::vector<DenoiseFrame>& frames,
                                                  const DenoiseOptions& options) {
  FACECAST_RETURN_IF_ERROR(options.Validate());
  if (frames.empty()) return InvalidArgument("no frame to denoise");
  std::vector<DenoiseFrame> out(frames.size());
  if (HasMaps(frames)) {
    std::vector<DisplacementMap> maps;
    for (const DenoiseFrame& f : frames) maps.push_back(f.map);
    Result<std::vector<DisplacementMap>> filtered = FilterSequence(maps, options.shape);
    if (!filtered.ok()) return filtered.status();
    for (size_t t = 0; t < frames.size(); ++t) out[t].map = std::move((*filtered)[t]);
  }
  if (HasTextures(frames)) {
    std::vector<TextureMap> textures;
    for (const DenoiseFrame& f : frames) textures.push_back(f.texture);
    Result<std::vector<TextureMap>> filtered = FilterTextureSequence(textures, options.texture);
    if (!filtered.ok()) return filtered.status();
    for (size_t t = 0; t < frames.size(); ++t) out[t].texture = std::move((*filtered)[t]);
  }
  return out;
}

Denoiser::Denoiser(const DenoiseOptions& options) : options_(options) {}

Status Denoiser::Init() {
  FACECAST_RETURN_IF_ERROR(options_.Validate());
  capacity_ =
      static_cast<size_t>(std::max(options_.shape.temporal_size, options_.texture.temporal_size)) +
      1;
  // The window of the emitted frame is the whole buffer: shifted inside it.
  options_.shape.full_window_at_ends = true;
  options_.texture.full_window_at_ends = true;
  initialised_ = true;
  return Status::Ok();
}

Result<DenoiseFrame> Denoiser::Emit(size_t index) const {
  DenoiseFrame out;
  if (buffer_.front().map.width > 0) {
    std::vector<DisplacementMap> maps;
    for (const DenoiseFrame& f : buffer_) maps.push_back(f.map);
    Result<std::vector<DisplacementMap>> filtered = FilterSequence(maps, options_.shape);
    if (!filtered.ok()) return filtered.status();
    out.map = std::move((*filtered)[index]);
  }
  if (!buffer_.front().texture.empty()) {
    std::vector<const TextureMap*> in;
    std::vector<const TextureGuide*> guide;
    for (size_t t = 0; t < buffer_.size(); ++t) {
      in.push_back(&buffer_[t].texture);
      guide.push_back(&guides_[t]);
    }
    std::vector<TextureMap> one = FilterTextureFrames(
        in, guide, options_.texture, static_cast<int>(index), static_cast<int>(index));
    out.texture = std::move(one[0]);
  }
  return out;
}

Result<std::vector<DenoiseFrame>> Denoiser::Push(DenoiseFrame frame) {
  if (!initialised_) return Internal("Denoiser::Init was not called");
  if (!buffer_.empty()) {
    const DenoiseFrame& first = buffer_.front();
    if (frame.map.width != first.map.width || frame.map.height != first.map.height ||
        frame.texture.width != first.texture.width || frame.texture.height != first.texture.height)
      return InvalidArgument("frame sizes differ from the first frame's");
  }
  if (frame.map.width > 0) {
    const DisplacementMap& m = frame.map;
    if (m.width > MapGeometry::kMaxDimension || m.height <= 0 ||
        m.height > MapGeometry::kMaxDimension ||
        m.distance_mm.size() != static_cast<size_t>(m.width) * m.height ||
        m.mask.size() != m.distance_mm.size())
      return InvalidArgument("inconsistent displacement map");
  }
  if (!frame.texture.empty()) FACECAST_RETURN_IF_ERROR(CheckTextures({frame.texture}));
  guides_.push_back(frame.texture.empty()
                        ? TextureGuide{}
                        : MakeGuide(frame.texture, options_.texture.guide_radius));
  buffer_.push_back(std::move(frame));
  ++pending_;
  if (buffer_.size() > capacity_) {
    buffer_.pop_front();
    guides_.pop_front();
  }
  std::vector<DenoiseFrame> ready;
  if (pending_ > static_cast<size_t>(options_.lookahead_frames)) {
    Result<DenoiseFrame> f =
        Emit(buffer_.size() - 1 - static_cast<size_t>(options_.lookahead_frames));
    if (!f.ok()) return f.status();
    ready.push_back(std::move(*f));
    --pending_;
  }
  return ready;
}

Result<std::vector<DenoiseFrame>> Denoiser::Flush() {
  std::vector<DenoiseFrame> ready;
  while (pending_ > 0) {
    Result<DenoiseFrame> f = Emit(buffer_.size() - pending_);
    if (!f.ok()) return f.status();
    ready.push_back(std::move(*f));
    --pending_;
  }
  return ready;
}

}  // namespace facecast
