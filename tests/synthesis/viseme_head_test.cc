// The viseme-driven procedural head: 17 measurably distinct mouth shapes, lip closure for
// p, b, m, smooth coarticulated transitions, and validation of the timeline.
#include <gtest/gtest.h>

#include <cmath>

#include "facecast/capture/procedural_head.h"

namespace facecast {
namespace {

ProceduralHeadOptions SmallOptions() {
  ProceduralHeadOptions options;
  options.map.width = 128;
  options.map.height = 128;
  options.texture_width = 128;
  options.texture_height = 128;
  return options;
}

// RMS of displacement (mm) and texture (grey levels) differences over the mouth region.
struct MouthDifference {
  double displacement_mm = 0;
  double texture = 0;
};
MouthDifference Compare(const ProceduralHeadOptions& o, const DisplacementMap& a,
                        const DisplacementMap& b, const TextureMap& ta, const TextureMap& tb) {
  const std::vector<uint8_t> map_region = ProceduralHead::MouthRegion(o.map, a.width, a.height);
  const std::vector<uint8_t> tex_region = ProceduralHead::MouthRegion(o.map, ta.width, ta.height);
  double sd = 0, st = 0;
  int nd = 0, nt = 0;
  for (size_t n = 0; n < map_region.size(); ++n) {
    if (!map_region[n] || !a.mask[n] || !b.mask[n]) continue;
    const double e = a.distance_mm[n] - b.distance_mm[n];
    sd += e * e;
    ++nd;
  }
  for (size_t n = 0; n < tex_region.size(); ++n) {
    if (!tex_region[n]) continue;
    for (int c = 0; c < 3; ++c) {
      const double e = static_cast<double>(ta.pixels[3 * n + c]) - tb.pixels[3 * n + c];
      st += e * e;
      ++nt;
    }
  }
  return {std::sqrt(sd / std::max(nd, 1)), std::sqrt(st / std::max(nt, 1))};
}

// Count of mouth-region texture pixels showing the dark interior, teeth or tongue.
int OpeningPixels(const ProceduralHeadOptions& o, const TextureMap& t) {
  const std::vector<uint8_t> region = ProceduralHead::MouthRegion(o.map, t.width, t.height);
  int count = 0;
  for (size_t n = 0; n < region.size(); ++n) {
    const uint8_t* p = &t.pixels[3 * n];
    const bool dark = p[0] < 110 && p[1] < 50;
    const bool white = p[0] > 225 && p[1] > 215 && p[2] > 200;
    if (region[n] && (dark || white)) ++count;
  }
  return count;
}

TEST(SynthesisVisemeHead, SeventeenShapesDifferMeasurably) {
  const ProceduralHeadOptions o = SmallOptions();
  const ProceduralHead head(o);
  std::vector<DisplacementMap> maps(kVisemeCount);
  std::vector<TextureMap> textures(kVisemeCount);
  for (int v = 0; v < kVisemeCount; ++v) {
    EllipsoidFrame f = head.FrameWithMouth(0, VisemeMouthShape(static_cast<Viseme>(v)), &maps[v]);
    textures[v] = f.texture;
  }
  double smallest_mm = 1e9, smallest_texture = 1e9;
  for (int a = 0; a < kVisemeCount; ++a) {
    for (int b = a + 1; b < kVisemeCount; ++b) {
      const MouthDifference d = Compare(o, maps[a], maps[b], textures[a], textures[b]);
      // Each pair differs in shape by at least 0.25 mm RMS and in colour by 3 grey levels
      // RMS over the mouth region.
      EXPECT_TRUE(d.displacement_mm > 0.25 && d.texture > 3.0)
          << VisemeName(static_cast<Viseme>(a)) << " vs " << VisemeName(static_cast<Viseme>(b))
          << ": " << d.displacement_mm << " mm, " << d.texture << " grey";
      smallest_mm = std::min(smallest_mm, d.displacement_mm);
      smallest_texture = std::min(smallest_texture, d.texture);
    }
  }
  std::printf("smallest pairwise mouth difference: %.3f mm, %.2f grey levels\n", smallest_mm,
              smallest_texture);
  // The wide-open /A/ shows the mouth interior; the silence mouth is closed.
  EXPECT_GT(OpeningPixels(o, textures[static_cast<int>(Viseme::kA)]), 20);
  EXPECT_EQ(OpeningPixels(o, textures[0]), 0);
}

TEST(SynthesisVisemeHead, LipsCloseForPBMInContext) {
  ProceduralHeadOptions o = SmallOptions();
  // "a ba ma pa" between wide-open vowels: the lips still close at each p, b, m middle.
  double t = 0;
  auto add = [&](Viseme v, double d) {
    o.visemes.push_back({v, t, t + d});
    t += d;
  };
  add(Viseme::kSilence, 0.2);
  for (int k = 0; k < 3; ++k) {
    add(Viseme::kA, 0.16);
    add(Viseme::kPBM, 0.08);
  }
  add(Viseme::kA, 0.16);
  add(Viseme::kSilence, 0.2);
  ASSERT_TRUE(o.Validate().ok());
  const ProceduralHead head(o);
  for (const TimedViseme& v : o.visemes) {
    const auto index = static_cast<uint32_t>(std::lround(v.Middle() * o.frame_rate));
    const double gap = head.MouthOpening(index);
    const EllipsoidFrame frame = head.Frame(index);
    if (v.viseme == Viseme::kPBM) {
      EXPECT_LT(gap, 0.02) << "at " << v.Middle() << " s";
      EXPECT_EQ(OpeningPixels(o, frame.texture), 0) << "at " << v.Middle() << " s";
    } else if (v.viseme == Viseme::kA) {
      EXPECT_GT(gap, 0.5) << "at " << v.Middle() << " s";
      EXPECT_GT(OpeningPixels(o, frame.texture), 10);
    }
  }
}

TEST(SynthesisVisemeHead, CoarticulationIsSmoothAndReachesTargets) {
  VisemeTimeline timeline = {{Viseme::kSilence, 0.0, 0.3},
                             {Viseme::kU, 0.3, 0.5},
                             {Viseme::kI, 0.5, 0.7},
                             {Viseme::kSilence, 0.7, 1.0}};
  // Sampled at 1 ms, no parameter jumps by more than 0.03 per ms (smooth transitions).
  MouthShape previous = CoarticulatedMouthShape(timeline, 0);
  for (int ms = 1; ms <= 1000; ++ms) {
    const MouthShape m = CoarticulatedMouthShape(timeline, ms / 1000.0);
    EXPECT_LT(std::abs(m.rounding - previous.rounding), 0.03) << ms;
    EXPECT_LT(std::abs(m.spreading - previous.spreading), 0.03) << ms;
    EXPECT_LT(std::abs(m.jaw - previous.jaw), 0.03) << ms;
    previous = m;
  }
  // At the viseme middles the targets are nearly reached (within 15%).
  EXPECT_GT(CoarticulatedMouthShape(timeline, 0.4).rounding,
            0.85 * VisemeMouthShape(Viseme::kU).rounding);
  EXPECT_GT(CoarticulatedMouthShape(timeline, 0.6).spreading,
            0.85 * VisemeMouthShape(Viseme::kI).spreading);
  EXPECT_LT(CoarticulatedMouthShape(timeline, 0.05).Gap(), 0.01);
}

TEST(SynthesisVisemeHead, ValidateRejectsBadTimelines) {
  ProceduralHeadOptions o = SmallOptions();
  o.visemes = {{Viseme::kA, 0.5, 0.4}};
  EXPECT_FALSE(o.Validate().ok());
  o.visemes = {{Viseme::kA, 0.0, 0.4}, {Viseme::kE, 0.2, 0.6}};
  EXPECT_FALSE(o.Validate().ok());
  o.visemes = {{static_cast<Viseme>(17), 0.0, 0.4}};
  EXPECT_FALSE(o.Validate().ok());
  o.visemes = {{Viseme::kA, std::nan(""), 0.4}};
  EXPECT_FALSE(o.Validate().ok());
  o.visemes = {{Viseme::kA, 0.0, 0.4}, {Viseme::kE, 0.4, 0.6}};
  EXPECT_TRUE(o.Validate().ok());
}

TEST(SynthesisVisemeHead, DefaultModeIgnoresVisemeCode) {
  // Without a timeline the head is the syllable-driven head: same frames as the jaw-only
  // mouth shape (the conformance vectors pin the exact bytes).
  const ProceduralHeadOptions o = SmallOptions();
  const ProceduralHead head(o);
  for (uint32_t index : {0u, 5u, 11u}) {
    MouthShape jaw_only;
    jaw_only.jaw = head.MouthOpening(index);
    const EllipsoidFrame a = head.Frame(index);
    const EllipsoidFrame b = head.FrameWithMouth(index, jaw_only, nullptr);
    EXPECT_EQ(a.displacement.pixels, b.displacement.pixels);
    EXPECT_EQ(a.texture.pixels, b.texture.pixels);
  }
}

}  // namespace
}  // namespace facecast
