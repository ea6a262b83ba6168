// The viseme library of §6.2: V_i picked at t_i, flow to V_0, and its file format.
#include <gtest/gtest.h>

#include <cmath>

#include "facecast/capture/synthesis/viseme_library.h"
#include "synthesis_test_util.h"

namespace facecast {
namespace {

using testing::Render;
using testing::SmallTalkingHead;
using testing::TimelineOf;

class SynthesisLibrary : public ::testing::Test {
 protected:
  void SetUp() override {
    timeline_ = TimelineOf({Viseme::kPBM, Viseme::kA, Viseme::kU, Viseme::kI, Viseme::kA});
    options_ = SmallTalkingHead(timeline_);
    const ProceduralHead head(options_);
    frames_ = Render(head, static_cast<int>(timeline_.back().end_s * 25) + 1);
    Result<VisemeLibrary> library =
        BuildVisemeLibrary(frames_, timeline_, options_.range_mm, options_.map);
    ASSERT_TRUE(library.ok()) << library.status().message();
    library_ = std::move(*library);
  }
  VisemeTimeline timeline_;
  ProceduralHeadOptions options_;
  std::vector<EllipsoidFrame> frames_;
  VisemeLibrary library_;
};

TEST_F(SynthesisLibrary, PicksEachVisemeAtItsMiddle) {
  ASSERT_EQ(library_.entries.size(), 5u);  // sil, p/b/m, A, U, I
  for (const VisemeEntry& e : library_.entries) {
    // The longest occurrence; for /A/ (twice, same length) the first.
    const TimedViseme* source = nullptr;
    for (const TimedViseme& v : timeline_)
      if (v.viseme == e.viseme &&
          (!source || v.end_s - v.start_s > source->end_s - source->start_s))
        source = &v;
    ASSERT_NE(source, nullptr);
    EXPECT_DOUBLE_EQ(e.source_time_s, source->Middle());
    const EllipsoidFrame& frame = frames_[std::lround(source->Middle() * 25)];
    EXPECT_EQ(e.texture.pixels, frame.texture.pixels);
    EXPECT_EQ(DisplacementQuantiser(options_.range_mm).Pack(e.displacement).pixels,
              frame.displacement.pixels);
  }
  EXPECT_EQ(library_.Find(Viseme::kW), nullptr);
}

TEST_F(SynthesisLibrary, FlowToNeutralAlignsTheMouth) {
  // Warping V_A with F_A,0 brings it closer to V_0 than V_A itself is (texture, mouth).
  const VisemeEntry* neutral = library_.Find(Viseme::kSilence);
  const VisemeEntry* open = library_.Find(Viseme::kU);
  ASSERT_TRUE(neutral && open);
  double max_flow = 0, before = 0, after = 0;
  const VisemeFlow& f = open->flow_to_neutral;
  const auto region = ProceduralHead::MouthRegion(options_.map, f.width, f.height);
  for (int y = 0; y < f.height; ++y) {
    for (int x = 0; x < f.width; ++x) {
      const size_t n = static_cast<size_t>(y) * f.width + x;
      max_flow = std::max(max_flow, std::hypot(double(f.dx[n]), double(f.dy[n])));
      if (!region[n]) continue;
      const int sx = std::clamp(static_cast<int>(std::lround(x + f.dx[n])), 0, f.width - 1);
      const int sy = std::clamp(static_cast<int>(std::lround(y + f.dy[n])), 0, f.height - 1);
      for (int c = 0; c < 3; ++c) {
        const double v0 = neutral->texture.At(x, y)[c];
        before += std::pow(v0 - open->texture.At(x, y)[c], 2);
        after += std::pow(v0 - open->texture.At(sx, sy)[c], 2);
      }
    }
  }
  EXPECT_GT(max_flow, 0.5);
  EXPECT_LT(after, before);
  for (float v : neutral->flow_to_neutral.dx) EXPECT_EQ(v, 0.f);
}

TEST_F(SynthesisLibrary, FileRoundTrip) {
  Result<std::vector<uint8_t>> bytes = EncodeVisemeLibrary(library_);
  ASSERT_TRUE(bytes.ok());
  Result<VisemeLibrary> back = DecodeVisemeLibrary(bytes->data(), bytes->size());
  ASSERT_TRUE(back.ok()) << back.status().message();
  ASSERT_EQ(back->entries.size(), library_.entries.size());
  EXPECT_EQ(back->map.width, library_.map.width);
  EXPECT_DOUBLE_EQ(back->map.alpha, library_.map.alpha);
  const DisplacementQuantiser q(library_.range_mm);
  for (size_t k = 0; k < library_.entries.size(); ++k) {
    const VisemeEntry& a = library_.entries[k];
    const VisemeEntry& b = back->entries[k];
    EXPECT_EQ(a.viseme, b.viseme);
    EXPECT_EQ(a.texture.pixels, b.texture.pixels);
    EXPECT_EQ(q.Pack(a.displacement).pixels, q.Pack(b.displacement).pixels);
    for (size_t n = 0; n < a.flow_to_neutral.dx.size(); ++n) {
      ASSERT_NEAR(a.flow_to_neutral.dx[n], b.flow_to_neutral.dx[n], 1.0 / 64);
      ASSERT_NEAR(a.flow_to_neutral.dy[n], b.flow_to_neutral.dy[n], 1.0 / 64);
    }
  }
}

TEST_F(SynthesisLibrary, RejectsBadBytes) {
  Result<std::vector<uint8_t>> bytes = EncodeVisemeLibrary(library_);
  ASSERT_TRUE(bytes.ok());
  const std::vector<uint8_t>& good = *bytes;
  // Every truncation fails cleanly.
  for (size_t cut :
       {size_t{0}, size_t{3}, size_t{10}, size_t{70}, good.size() / 2, good.size() - 1}) {
    EXPECT_FALSE(DecodeVisemeLibrary(good.data(), cut).ok()) << cut;
  }
  auto with = [&](size_t offset, uint8_t value) {
    std::vector<uint8_t> b = good;
    b[offset] = value;
    return DecodeVisemeLibrary(b.data(), b.size());
  };
  EXPECT_EQ(with(0, 'X').status().code(), StatusCode::kInvalidData);       // magic
  EXPECT_EQ(with(4, 9).status().code(), StatusCode::kUnsupported);         // version
  EXPECT_FALSE(with(6, 200).ok());                                         // entry count
  EXPECT_FALSE(with(11, 0x7f).ok());                                       // huge width
  EXPECT_FALSE(with(good.size() - 5, good[good.size() - 5] ^ 0x55).ok());  // deflate data
  std::vector<uint8_t> longer = good;
  longer.push_back(0);
  EXPECT_FALSE(DecodeVisemeLibrary(longer.data(), longer.size()).ok());
  EXPECT_FALSE(LoadVisemeLibrary("/nonexistent/library.fcvl").ok());
}

TEST_F(SynthesisLibrary, BuildRejectsBadInput) {
  EXPECT_FALSE(BuildVisemeLibrary({}, timeline_, options_.range_mm, options_.map).ok());
  EXPECT_FALSE(BuildVisemeLibrary(frames_, {}, options_.range_mm, options_.map).ok());
  VisemeTimeline no_silence = {{Viseme::kA, 0.0, 0.2}};
  EXPECT_FALSE(BuildVisemeLibrary(frames_, no_silence, options_.range_mm, options_.map).ok());
  MapGeometry other = options_.map;
  other.width = 64;
  EXPECT_FALSE(BuildVisemeLibrary(frames_, timeline_, options_.range_mm, other).ok());
}

}  // namespace
}  // namespace facecast
