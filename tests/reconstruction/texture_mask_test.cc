// Texture maps without holes and a temporally stable validity mask (thesis §4.3; issue 15):
// a short simulated capture of the procedural head at half rig resolution (64 x 64 map,
// 128 x 128 texture, the tool's 2x ratio), against the head's exact colour and surface.
#include <algorithm>
#include <cmath>
#include <memory>
#include <random>
#include <vector>

#include <gtest/gtest.h>

#include "facecast/capture/procedural_head.h"
#include "facecast/capture/reconstruction/capture_session.h"
#include "facecast/capture/reconstruction/reconstruction.h"
#include "facecast/capture/reconstruction/rig.h"
#include "facecast/model/metrics.h"

namespace facecast {
namespace {

constexpr int kMap = 64, kTexture = 128, kFrames = 6;

CaptureSessionOptions Options(bool stable_mask, bool fill) {
  CaptureSessionOptions options;
  options.reconstruction.map.width = options.reconstruction.map.height = kMap;
  options.reconstruction.texture.width = options.reconstruction.texture.height = kTexture;
  options.reconstruction.stereo.guided_radius = 6;
  options.reconstruction.mask_stability.enabled = stable_mask;
  options.reconstruction.texture.inpaint = options.reconstruction.texture.fill_outside = fill;
  return options;
}

// 1 for the texels whose nearest map pixel is valid in the frame's packed displacement (what
// a decoder sees).
std::vector<uint8_t> InsideTexels(const EllipsoidFrame& frame, const MapGeometry& map) {
  const DisplacementMap d = DisplacementQuantiser().Unpack(frame.displacement);
  MapGeometry tex = map;
  tex.width = frame.texture.width;
  tex.height = frame.texture.height;
  std::vector<uint8_t> inside(static_cast<size_t>(tex.width) * tex.height, 0);
  for (int y = 0; y < tex.height; ++y)
    for (int x = 0; x < tex.width; ++x) {
      const int i =
          std::clamp(static_cast<int>(std::lround(map.Column(tex.Theta(x)))), 0, map.width - 1);
      const int j =
          std::clamp(static_cast<int>(std::lround(map.Row(tex.Phi(y)))), 0, map.height - 1);
      inside[static_cast<size_t>(y) * tex.width + x] = d.mask[d.Index(i, j)];
    }
  return inside;
}

struct CaptureRun {
  std::vector<Reconstruction> frames;
};

class TextureMaskTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    RigOptions rig_options;
    rig_options.scale = 0.5;
    auto rig = RigSimulator::Create(rig_options);
    ASSERT_TRUE(rig.ok()) << rig.status().message();
    rig_ = std::move(rig.value()).release();
    ProceduralHeadOptions head_options;
    head_options.map = Options(true, true).reconstruction.map;
    head_options.texture_width = head_options.texture_height = kTexture;
    head_ = new ProceduralHead(head_options);
    images_ = new std::vector<RigFrame>();
    for (uint32_t k = 0; k < kFrames; ++k) {
      auto images = rig_->Render(MakeHeadMesh(*head_, k, 200));
      ASSERT_TRUE(images.ok()) << images.status().message();
      images_->push_back(std::move(images.value()));
    }
    for (int variant = 0; variant < 2; ++variant) {
      // 0: the defaults (stable mask, filled texture); 1: both off (the previous behaviour
      // for the mask and the outside, the camera sampling is the same).
      auto session =
          CaptureSession::CreateForRig(rig_->units(), Options(variant == 0, variant == 0));
      ASSERT_TRUE(session.ok()) << session.status().message();
      runs_[variant] = new CaptureRun();
      for (uint32_t k = 0; k < kFrames; ++k) {
        const Ellipsoid e = head_->FrameEllipsoid(k);
        auto rec = session->ProcessReconstruction((*images_)[k], &e);
        ASSERT_TRUE(rec.ok()) << rec.status().message();
        runs_[variant]->frames.push_back(std::move(rec.value()));
      }
    }
  }
  static void TearDownTestSuite() {
    delete runs_[0];
    delete runs_[1];
    delete images_;
    delete head_;
    delete rig_;
  }
  static const MapGeometry& Map() {
    static const MapGeometry map = Options(true, true).reconstruction.map;
    return map;
  }
  static RigSimulator* rig_;
  static ProceduralHead* head_;
  static std::vector<RigFrame>* images_;
  static CaptureRun* runs_[2];
};
RigSimulator* TextureMaskTest::rig_ = nullptr;
ProceduralHead* TextureMaskTest::head_ = nullptr;
std::vector<RigFrame>* TextureMaskTest::images_ = nullptr;
CaptureRun* TextureMaskTest::runs_[2] = {nullptr, nullptr};

TEST_F(TextureMaskTest, NoBlackTexelsInsideTheValidRegion) {
  for (int k = 0; k < kFrames; ++k) {
    const Reconstruction& rec = runs_[0]->frames[k];
    const std::vector<uint8_t> inside = InsideTexels(rec.frame, Map());
    int64_t n = 0, black = 0;
    for (size_t t = 0; t < inside.size(); ++t) {
      if (!inside[t]) continue;
      ++n;
      const uint8_t* p = &rec.frame.texture.pixels[t * 3];
      black += p[0] == 0 && p[1] == 0 && p[2] == 0;
    }
    ASSERT_GT(n, 2000) << "frame " << k;
    EXPECT_LE(static_cast<double>(black) / n, 0.005)
        << "frame " << k << ": " << black << " of " << n;
    // Most of the region is coloured by a camera, not inpainted; measured 89.2 % from the
    // cameras on frame 0 (the rest: the strips at the far sides of the map that the IR pairs
    // measured but no colour camera sees, and the silhouette rim).
    const TextureStats& ts = rec.stats.texture;
    EXPECT_EQ(ts.inside, n) << "frame " << k;
    EXPECT_GE(static_cast<double>(ts.from_camera) / ts.inside, 0.85) << "frame " << k;
    EXPECT_EQ(ts.from_camera + ts.inpainted, ts.inside) << "frame " << k;
  }
}

TEST_F(TextureMaskTest, TextureInsideTheRegionMatchesTheHeadsColour) {
  // The centre camera renders the head's colours with gain 0.92 (RigOptions::colour_gains);
  // the side cameras are corrected to it (eq. 4.13), so the texture should be 0.92 x the
  // head's colour.
  const double gain = RigOptions().colour_gains[1];
  for (int k = 0; k < kFrames; ++k) {
    const Reconstruction& rec = runs_[0]->frames[k];
    ImageRgb8 truth = head_->Frame(static_cast<uint32_t>(k)).texture;
    for (uint8_t& v : truth.pixels)
      v = static_cast<uint8_t>(std::clamp(std::lround(v * gain), 0L, 255L));
    const std::vector<uint8_t> inside = InsideTexels(rec.frame, Map());
    ImageError error;
    error.Add(rec.frame.texture, truth, inside);
    // Measured 34.9 dB on frame 0 (35.8 dB over the camera-coloured texels alone), > 31 dB on
    // frames 0-2, 28.5 / 27.4 / 27.9 dB on frames 3-5 as the mouth opens (its interior is
    // seen only partly); 21-23 dB while rim samples were blended with the black background.
    EXPECT_GT(error.psnr_db(), 26.0) << "frame " << k;
  }
}

TEST_F(TextureMaskTest, OutsideTheRegionIsFilledSmoothly) {
  for (int k = 0; k < kFrames; ++k) {
    const ImageRgb8& tex = runs_[0]->frames[k].frame.texture;
    const std::vector<uint8_t> inside = InsideTexels(runs_[0]->frames[k].frame, Map());
    // Mean squared horizontal + vertical difference of neighbouring texels, per region.
    double energy[2] = {0, 0};
    int64_t count[2] = {0, 0}, black_outside = 0;
    for (int y = 0; y + 1 < tex.height; ++y)
      for (int x = 0; x + 1 < tex.width; ++x) {
        const size_t t = static_cast<size_t>(y) * tex.width + x;
        const size_t r = t + 1, d = t + static_cast<size_t>(tex.width);
        const int region = inside[t] ? 1 : 0;
        if (inside[r] != inside[t] || inside[d] != inside[t]) continue;
        for (int c = 0; c < 3; ++c)
          energy[region] += std::pow(tex.pixels[t * 3 + c] - tex.pixels[r * 3 + c], 2) +
                            std::pow(tex.pixels[t * 3 + c] - tex.pixels[d * 3 + c], 2);
        ++count[region];
        if (!region) {
          const uint8_t* p = &tex.pixels[t * 3];
          black_outside += p[0] == 0 && p[1] == 0 && p[2] == 0;
        }
      }
    ASSERT_GT(count[0], 1000);
    ASSERT_GT(count[1], 1000);
    const double outside = energy[0] / count[0], in = energy[1] / count[1];
    EXPECT_LT(outside, 0.1 * in) << "frame " << k << ": outside " << outside << ", inside " << in;
    EXPECT_EQ(black_outside, 0) << "frame " << k;
    // Without the fill the outside is black.
    const ImageRgb8& unfilled = runs_[1]->frames[k].frame.texture;
    EXPECT_EQ(unfilled.pixels[0], 0);
  }
}

TEST_F(TextureMaskTest, StableMaskFlickersLessWithoutBiasingTheSurface) {
  int64_t flips[2] = {0, 0};
  double se[2] = {0, 0};
  int64_t compared[2] = {0, 0};
  for (int variant = 0; variant < 2; ++variant)
    for (int k = 0; k < kFrames; ++k) {
      const Reconstruction& rec = runs_[variant]->frames[k];
      if (k > 0) {
        const std::vector<uint8_t>& last = runs_[variant]->frames[k - 1].fused.mask;
        for (size_t q = 0; q < last.size(); ++q) flips[variant] += last[q] != rec.fused.mask[q];
      }
      MapError e;
      e.Accumulate(rec.fused, head_->GroundTruth(static_cast<uint32_t>(k)));
      e.Finish();
      se[variant] += e.rms_mm * e.rms_mm * static_cast<double>(e.compared);
      compared[variant] += e.compared;
    }
  const double per_frame[2] = {static_cast<double>(flips[0]) / (kFrames - 1),
                               static_cast<double>(flips[1]) / (kFrames - 1)};
  const double rms[2] = {std::sqrt(se[0] / compared[0]), std::sqrt(se[1] / compared[1])};
  // Measured: 51.6 pixels per frame stabilised against 150.6 as measured; surface RMS against
  // the ground truth 1.435 vs 1.457 mm over 16713 vs 16840 pixels (6 frames, 64 x 64 map).
  EXPECT_LT(per_frame[0], 0.5 * per_frame[1]) << per_frame[0] << " vs " << per_frame[1];
  EXPECT_LT(rms[0], rms[1] * 1.03 + 0.02) << rms[0] << " vs " << rms[1];
  EXPECT_GT(compared[0], compared[1] * 97 / 100);  // coverage kept
  // The session's own counts agree with the masks.
  int64_t reported = 0;
  for (int k = 1; k < kFrames; ++k) reported += runs_[0]->frames[k].stats.mask.flips;
  EXPECT_EQ(reported, flips[0]);
}

TEST(StabiliseMask, FlickeringRimIsHeldAndKeptPixelsLieOnTheSurface) {
  const int W = 48, H = 40;
  std::mt19937 rng(3);
  MaskStabilityOptions options;
  options.fill_radius = 3;  // enough samples everywhere for the plane, so exact on a plane
  MaskHistory history;
  int64_t raw_flips = 0, stable_flips = 0;
  std::vector<uint8_t> last_raw;
  for (int frame = 0; frame < 12; ++frame) {
    // A disk of radius 14 whose rim pixels (radius 13..15) flicker at random, on the plane
    // d = 100 + 0.5 x + 0.25 y.
    DisplacementMap map(W, H);
    for (int y = 0; y < H; ++y)
      for (int x = 0; x < W; ++x) {
        const double r = std::hypot(x - 24.0, y - 20.0);
        const bool on = r < 13 || (r < 15 && rng() % 2 == 0);
        if (!on) continue;
        map.mask[map.Index(x, y)] = 1;
        map.distance_mm[map.Index(x, y)] = 100 + 0.5 * x + 0.25 * y;
      }
    if (!last_raw.empty())
      for (size_t q = 0; q < last_raw.size(); ++q) raw_flips += last_raw[q] != map.mask[q];
    last_raw = map.mask;
    MaskStabilityStats stats;
    history = StabiliseMask(&map, history, options, &stats);
    stable_flips += stats.flips;
    for (size_t q = 0; q < map.mask.size(); ++q) {
      if (!map.mask[q]) continue;
      const int x = static_cast<int>(q % W), y = static_cast<int>(q / W);
      EXPECT_NEAR(map.distance_mm[q], 100 + 0.5 * x + 0.25 * y, 1e-9) << x << "," << y;
    }
    EXPECT_EQ(map.mask, history.stable);
  }
  EXPECT_GT(raw_flips, 200);
  EXPECT_LT(stable_flips * 4, raw_flips) << stable_flips << " vs " << raw_flips;
  // Bad options are refused.
  options.persistence_frames = 0;
  EXPECT_FALSE(options.Validate().ok());
}

TEST(PushPullFill, FillsEveryUnknownPixelSmoothlyAndKeepsTheKnownOnes) {
  const int W = 40, H = 30;
  ImageRgb8 image(W, H);
  std::vector<uint8_t> known(static_cast<size_t>(W) * H, 0);
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x) {
      if (x >= 12 || y % 5 == 0) continue;  // known: a left band with missing rows
      known[static_cast<size_t>(y) * W + x] = 1;
      uint8_t* p = image.At(x, y);
      p[0] = static_cast<uint8_t>(100 + 4 * x);
      p[1] = 50;
      p[2] = static_cast<uint8_t>(20 + 3 * y);
    }
  const ImageRgb8 before = image;
  PushPullFill(&image, known);
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x) {
      const uint8_t* p = image.At(x, y);
      if (known[static_cast<size_t>(y) * W + x]) {
        EXPECT_EQ(p[0], before.At(x, y)[0]);
        continue;
      }
      EXPECT_NEAR(p[1], 50, 1);  // a constant channel stays constant
      EXPECT_GE(p[0], 100);      // within the known range
      EXPECT_LE(p[0], 100 + 4 * 11);
      if (x < 12) {  // a missing row of the known band: from its neighbours
        EXPECT_NEAR(p[2], 20 + 3 * y, 8) << x << "," << y;
      }
    }
  // Restricted writing; nothing known: unchanged.
  ImageRgb8 blank(W, H);
  PushPullFill(&blank, std::vector<uint8_t>(known.size(), 0));
  EXPECT_EQ(blank.pixels, ImageRgb8(W, H).pixels);
}

}  // namespace
}  // namespace facecast
