#include "facecast/codec/decoder.h"

#include <zlib.h>

#include <algorithm>
#include <deque>
#include <map>
#include <optional>

#include "bilevel_mask.h"
#include "facecast/codec/frame_header.h"
#include "facecast/codec/options.h"
#include "facecast/model/proto_geometry.h"
#include "pictures.h"
#include "video_track.h"

namespace facecast {
namespace {

// Frames decoded but not yet received are bounded: intra/low-delay streams have at most
// one in flight; a hostile stream cannot make the decoder hoard pictures.
constexpr size_t kMaxQueuedFrames = 16;

struct Picture {
  int64_t pts = 0;
  ImageRgb8 image;             // RGB tracks
  std::vector<uint8_t> plane;  // windowed displacement (16-bit LE or 8-bit) or mask samples
  int width = 0, height = 0, format = 0;
};

class FrameDecoderImpl final : public FrameDecoder {
 public:
  Status Init(const proto::StreamHeader& header) {
    windowed_ = header.quantisation().packing() == proto::DISPLACEMENT_PACKING_WINDOWED;
    const DisplacementQuantiser quantiser(header.quantisation().range_mm());
    const av::DisplacementWindow window = {header.quantisation().window_min_mm(),
                                           header.quantisation().window_max_mm(),
                                           static_cast<int>(header.quantisation().bits())};
    if (windowed_) codes_ = av::WindowedCodeTable(quantiser, window);
    auto open = [](const proto::VideoTrack& track, const char* name,
                   std::optional<av::TrackDecoder>* out) -> Status {
      Result<av::TrackDecoder> decoder = av::TrackDecoder::Open(track);
      if (!decoder.ok()) return decoder.status().WithContext(std::string(name) + " track");
      *out = std::move(*decoder);
      return Status::Ok();
    };
    FACECAST_RETURN_IF_ERROR(open(header.displacement(), "displacement", &displacement_));
    FACECAST_RETURN_IF_ERROR(open(header.texture(), "texture", &texture_));
    if (header.texture().pixel_format() == "yuv420p")
      FACECAST_RETURN_IF_ERROR(colour_.PrepareFrameToRgb(
          static_cast<int>(header.texture().width()), static_cast<int>(header.texture().height())));
    if (windowed_) {
      has_mask_ = true;
      if (header.mask().codec() == proto::CODEC_BILEVEL_MASK)
        bilevel_.emplace(static_cast<int>(header.mask().width()),
                         static_cast<int>(header.mask().height()));
      else
        FACECAST_RETURN_IF_ERROR(open(header.mask(), "mask", &mask_));
    }
    return Status::Ok();
  }

  Status SendFrame(const EncodedFrame& frame) override {
    EllipsoidFrame meta;
    FACECAST_RETURN_IF_ERROR(ApplyFrameHeader(frame.header, &meta));
    const int64_t pts = frame.header.pts();
    const bool key = frame.header.keyframe();
    if (frame.displacement.empty() || frame.texture.empty() || (has_mask_ && frame.mask.empty()))
      return InvalidData("frame " + std::to_string(pts) + " has an empty video packet");
    if (awaiting_keyframe_ && !key)
      return InvalidData("frame " + std::to_string(pts) +
                         " skipped: waiting for a keyframe after corruption");
    awaiting_keyframe_ = false;
    if (headers_.size() >= kMaxQueuedFrames) headers_.erase(headers_.begin());
    headers_[pts] = Pending{std::move(meta), frame.header.has_crc32(),
                            frame.header.displacement_crc32(), frame.header.texture_crc32()};
    Status d = displacement_->Send(frame.displacement, pts, key);
    Status t = texture_->Send(frame.texture, pts, key);
    Status m = mask_      ? mask_->Send(frame.mask, pts, key)
               : bilevel_ ? DecodeBilevelMask(frame.mask, pts)
                          : Status::Ok();
    Status collected = Collect();
    Status status = !d.ok()   ? d.WithContext("displacement track")
                    : !t.ok() ? t.WithContext("texture track")
                    : !m.ok() ? m.WithContext("mask track")
                              : collected;
    if (!status.ok()) Resynchronise();
    return status;
  }

  Status ReceiveFrame(EllipsoidFrame* out) override {
    while (!displacements_.empty() && !textures_.empty() && (!has_mask_ || !masks_.empty())) {
      const int64_t dpts = displacements_.front().pts, tpts = textures_.front().pts;
      const int64_t mpts = has_mask_ ? masks_.front().pts : dpts;
      // A picture lost to corruption on one track leaves its partners unmatched: drop the
      // oldest until the fronts agree.
      const int64_t newest = std::max({dpts, tpts, mpts});
      if (dpts != newest || tpts != newest || mpts != newest) {
        if (dpts < newest) displacements_.pop_front();
        if (tpts < newest) textures_.pop_front();
        if (has_mask_ && mpts < newest) masks_.pop_front();
        continue;
      }
      auto header = headers_.find(dpts);
      Picture d = std::move(displacements_.front());
      Picture t = std::move(textures_.front());
      displacements_.pop_front();
      textures_.pop_front();
      std::optional<Picture> m;
      if (has_mask_) {
        m = std::move(masks_.front());
        masks_.pop_front();
      }
      if (header == headers_.end()) continue;
      Pending pending = std::move(header->second);
      headers_.erase(headers_.begin(), std::next(header));
      if (pending.has_crc32 && (PictureCrc32(d.image) != pending.displacement_crc32 ||
                                PictureCrc32(t.image) != pending.texture_crc32)) {
        Resynchronise();
        return InvalidData("frame " + std::to_string(d.pts) +
                           ": decoded pictures fail their CRC-32 (corrupted stream)");
      }
      // Swap pixel buffers with the caller's frame so that a caller reusing `out` makes the
      // decoder allocation-free in steady state.
      ImageRgb8 texture_buffer = std::move(out->texture),
                displacement_buffer = std::move(out->displacement);
      *out = std::move(pending.meta);
      out->texture = std::move(t.image);
      Recycle(std::move(texture_buffer));
      if (!windowed_) {
        out->displacement = std::move(d.image);
        Recycle(std::move(displacement_buffer));
      } else {
        out->displacement = std::move(displacement_buffer);
        FACECAST_RETURN_IF_ERROR(Repack(d, *m, &out->displacement));
        if (spare_planes_.size() < 8) {
          spare_planes_.push_back(std::move(d.plane));
          spare_planes_.push_back(std::move(m->plane));
        }
      }
      return Status::Ok();
    }
    return {StatusCode::kNeedMoreInput, "decoder needs more input"};
  }

 private:
  // Keeps a decoded picture: RGB tracks become images, gray ones keep their samples.
  Status Keep(const AVFrame* frame, int64_t pts, bool rgb, std::deque<Picture>* queue) {
    Picture picture;
    picture.pts = pts;
    picture.width = frame->width;
    picture.height = frame->height;
    picture.format = frame->format;
    if (rgb) {
      picture.image = TakeSpareImage(frame->width, frame->height);
      FACECAST_RETURN_IF_ERROR(colour_.FrameToRgb(frame, &picture.image));
    } else {
      const int bits = av::LumaBits(frame->format);
      if (bits == 0) return InvalidData("decoded picture has an unexpected pixel format");
      const int bytes = bits == 8 ? 1 : 2;
      const size_t row = static_cast<size_t>(frame->width) * bytes;
      if (!spare_planes_.empty()) {
        picture.plane = std::move(spare_planes_.back());
        spare_planes_.pop_back();
      }
      picture.plane.resize(row * frame->height);
      for (int y = 0; y < frame->height; ++y)
        std::copy(frame->data[0] + static_cast<ptrdiff_t>(y) * frame->linesize[0],
                  frame->data[0] + static_cast<ptrdiff_t>(y) * frame->linesize[0] + row,
                  picture.plane.begin() + static_cast<ptrdiff_t>(y * row));
    }
    if (queue->size() >= kMaxQueuedFrames) queue->pop_front();
    queue->push_back(std::move(picture));
    return Status::Ok();
  }

  // After corruption: forget every reference and queued picture, and accept nothing but a
  // keyframe next.
  void Resynchronise() {
    // A decoder that cannot be reopened stays as it is; the next keyframe still resets
    // the output queues below.
    (void)displacement_->Reset();
    (void)texture_->Reset();
    if (mask_) (void)mask_->Reset();
    if (bilevel_) bilevel_->Reset();
    displacements_.clear();
    textures_.clear();
    masks_.clear();
    headers_.clear();
    awaiting_keyframe_ = true;
  }

  void Recycle(ImageRgb8&& image) {
    if (!image.pixels.empty() && spare_images_.size() < 4)
      spare_images_.push_back(std::move(image));
  }
  ImageRgb8 TakeSpareImage(int width, int height) {
    for (size_t k = 0; k < spare_images_.size(); ++k) {
      if (spare_images_[k].width == width && spare_images_[k].height == height) {
        ImageRgb8 image = std::move(spare_images_[k]);
        spare_images_.erase(spare_images_.begin() + static_cast<ptrdiff_t>(k));
        return image;
      }
    }
    return ImageRgb8(width, height);
  }

  Status Repack(const Picture& d, const Picture& m, ImageRgb8* packed) {
    // Wrap the kept planes as frames for the converter.
    AVFrame df{}, mf{};
    df.width = d.width;
    df.height = d.height;
    df.format = d.format;
    df.data[0] = const_cast<uint8_t*>(d.plane.data());
    df.linesize[0] = d.width * (av::LumaBits(d.format) == 8 ? 1 : 2);
    mf.width = m.width;
    mf.height = m.height;
    mf.format = m.format;
    mf.data[0] = const_cast<uint8_t*>(m.plane.data());
    mf.linesize[0] = m.width;
    return av::PackWindowedDisplacement(&df, &mf, codes_, packed);
  }

  // Bi-level masks decode at once into a gray picture (0 or 255) like the video mask track's.
  Status DecodeBilevelMask(const std::vector<uint8_t>& packet, int64_t pts) {
    Picture picture;
    picture.pts = pts;
    if (!spare_planes_.empty()) {
      picture.plane = std::move(spare_planes_.back());
      spare_planes_.pop_back();
    }
    FACECAST_RETURN_IF_ERROR(bilevel_->Decode(packet.data(), packet.size(), &picture.plane,
                                              &picture.width, &picture.height));
    for (uint8_t& v : picture.plane) v = v ? 255 : 0;
    picture.format = AV_PIX_FMT_GRAY8;
    if (masks_.size() >= kMaxQueuedFrames) masks_.pop_front();
    masks_.push_back(std::move(picture));
    return Status::Ok();
  }

  static Status CollectTrack(FrameDecoderImpl* self, av::TrackDecoder* decoder, bool rgb,
                             std::deque<Picture>* queue) {
    for (;;) {
      const AVFrame* frame = nullptr;
      int64_t pts = 0;
      Status status = decoder->Receive(&frame, &pts);
      if (status.code() == StatusCode::kNeedMoreInput) return Status::Ok();
      if (!status.ok()) return status;
      FACECAST_RETURN_IF_ERROR(self->Keep(frame, pts, rgb, queue));
    }
  }
  Status Collect() {
    Status d = CollectTrack(this, &*displacement_, !windowed_, &displacements_);
    Status t = CollectTrack(this, &*texture_, true, &textures_);
    Status m = mask_ ? CollectTrack(this, &*mask_, false, &masks_) : Status::Ok();
    if (!d.ok()) return d.WithContext("displacement track");
    if (!t.ok()) return t.WithContext("texture track");
    return m.WithContext("mask track");
  }

  bool windowed_ = false;
  av::WindowedCodeTable codes_;  // windowed streams
  std::optional<av::TrackDecoder> displacement_, texture_, mask_;
  bool has_mask_ = false;                        // windowed streams, any mask codec
  std::optional<bilevel::MaskDecoder> bilevel_;  // CODEC_BILEVEL_MASK
  av::ColourConverter colour_;
  struct Pending {
    EllipsoidFrame meta;
    bool has_crc32 = false;
    uint32_t displacement_crc32 = 0, texture_crc32 = 0;
  };
  std::map<int64_t, Pending> headers_;
  bool awaiting_keyframe_ = false;
  std::deque<Picture> displacements_, textures_, masks_;
  std::vector<ImageRgb8> spare_images_;
  std::vector<std::vector<uint8_t>> spare_planes_;
};

}  // namespace

uint32_t PictureCrc32(const ImageRgb8& image) {
  uLong crc = crc32(0L, Z_NULL, 0);
  const uint8_t* data = image.pixels.data();
  size_t left = image.pixels.size();
  while (left > 0) {  // zlib takes 32-bit lengths
    const uInt chunk = static_cast<uInt>(std::min<size_t>(left, 1u << 30));
    crc = crc32(crc, data, chunk);
    data += chunk;
    left -= chunk;
  }
  return static_cast<uint32_t>(crc);
}

Result<std::unique_ptr<FrameDecoder>> FrameDecoder::Create(const proto::StreamHeader& header) {
  FACECAST_RETURN_IF_ERROR(ValidateStreamHeader(header));
  auto decoder = std::make_unique<FrameDecoderImpl>();
  FACECAST_RETURN_IF_ERROR(decoder->Init(header));
  return std::unique_ptr<FrameDecoder>(std::move(decoder));
}

}  // namespace facecast
