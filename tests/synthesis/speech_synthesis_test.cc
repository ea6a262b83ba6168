// Synthesis of §6.2: W(t) of eq. 6.1, eq. 6.2-6.4 blending against the cross-fade baseline,
// frame timing, and the viseme-mode packets.
#include <gtest/gtest.h>

#include <cmath>

#include "facecast/capture/synthesis/speech_synthesis.h"
#include "synthesis_test_util.h"

namespace facecast {
namespace {

using testing::Render;
using testing::SmallTalkingHead;
using testing::TimelineOf;

TEST(SynthesisWeight, Equation61) {
  // t_j = 1.0, t^s_k = 1.2, t_k = 1.6.
  EXPECT_DOUBLE_EQ(VisemeWeight(1.0, 1.0, 1.2, 1.6), 0.0);
  EXPECT_NEAR(VisemeWeight(1.1, 1.0, 1.2, 1.6), 0.25, 1e-12);
  EXPECT_DOUBLE_EQ(VisemeWeight(1.2, 1.0, 1.2, 1.6), 0.5);
  EXPECT_NEAR(VisemeWeight(1.4, 1.0, 1.2, 1.6), 0.75, 1e-12);
  EXPECT_DOUBLE_EQ(VisemeWeight(1.6, 1.0, 1.2, 1.6), 1.0);
  EXPECT_DOUBLE_EQ(VisemeWeight(0.5, 1.0, 1.2, 1.6), 0.0);  // clamped
  EXPECT_DOUBLE_EQ(VisemeWeight(2.0, 1.0, 1.2, 1.6), 1.0);
  // Piecewise linear and monotone.
  double previous = 0;
  for (int k = 0; k <= 600; ++k) {
    const double w = VisemeWeight(1.0 + k / 1000.0, 1.0, 1.2, 1.6);
    EXPECT_GE(w, previous);
    previous = w;
  }
}

class SynthesisBlend : public ::testing::Test {
 protected:
  void SetUp() override {
    // Training: every viseme used below, like the thesis sentence (long segments).
    training_ = TimelineOf({Viseme::kPBM, Viseme::kA, Viseme::kU, Viseme::kI, Viseme::kO}, 0.2);
    ProceduralHeadOptions train = SmallTalkingHead(training_);
    const ProceduralHead head(train);
    const std::vector<EllipsoidFrame> frames =
        Render(head, static_cast<int>(training_.back().end_s * 25) + 1);
    Result<VisemeLibrary> library =
        BuildVisemeLibrary(frames, training_, train.range_mm, train.map);
    ASSERT_TRUE(library.ok()) << library.status().message();
    library_ = std::move(*library);
    options_ = train;
  }
  VisemeTimeline training_;
  ProceduralHeadOptions options_;
  VisemeLibrary library_;
};

TEST_F(SynthesisBlend, KeyframesReproduceTheLibrary) {
  for (BlendMode mode : {BlendMode::kFlowAligned, BlendMode::kCrossFade}) {
    SynthesisOptions o;
    o.mode = mode;
    Result<VisemeSynthesiser> synth = VisemeSynthesiser::Create(library_, o);
    ASSERT_TRUE(synth.ok());
    DisplacementMap d;
    TextureMap t;
    SynthesisSample at_j{Viseme::kA, Viseme::kU, 0.0};
    ASSERT_TRUE(synth->Synthesise(at_j, &d, &t).ok());
    EXPECT_EQ(t.pixels, library_.Find(Viseme::kA)->texture.pixels);
    SynthesisSample at_k{Viseme::kA, Viseme::kU, 1.0};
    ASSERT_TRUE(synth->Synthesise(at_k, &d, &t).ok());
    EXPECT_EQ(t.pixels, library_.Find(Viseme::kU)->texture.pixels);
    const DisplacementMap& du = library_.Find(Viseme::kU)->displacement;
    double worst = 0;
    for (size_t n = 0; n < d.mask.size(); ++n)
      if (d.mask[n] && du.mask[n])
        worst = std::max(worst, std::abs(d.distance_mm[n] - du.distance_mm[n]));
    EXPECT_LT(worst, 1e-3);
  }
}

TEST_F(SynthesisBlend, SamplesFollowTheTimeline) {
  Result<VisemeSynthesiser> synth = VisemeSynthesiser::Create(library_, {});
  ASSERT_TRUE(synth.ok());
  const VisemeTimeline timeline = {{Viseme::kSilence, 0.0, 0.2},
                                   {Viseme::kA, 0.2, 0.4},
                                   {Viseme::kU, 0.4, 0.6},
                                   {Viseme::kSilence, 0.6, 0.8}};
  EXPECT_EQ(synth->FrameCount(timeline), 20);  // 25 fps x t^e_{n-1} = 0.8 s
  SynthesisSample s = synth->Sample(timeline, 0.05);
  EXPECT_EQ(s.from, Viseme::kSilence);
  EXPECT_EQ(s.to, Viseme::kSilence);
  s = synth->Sample(timeline, 0.4);  // t^s of /U/: W = 0.5
  EXPECT_EQ(s.from, Viseme::kA);
  EXPECT_EQ(s.to, Viseme::kU);
  EXPECT_NEAR(s.weight, 0.5, 1e-12);
  s = synth->Sample(timeline, 0.35);
  EXPECT_NEAR(s.weight, 0.25, 1e-12);
  // A viseme missing from the library falls back to V_0 and is counted.
  DisplacementMap d;
  TextureMap t;
  ASSERT_TRUE(synth->Synthesise(SynthesisSample{Viseme::kW, Viseme::kW, 0.0}, &d, &t).ok());
  EXPECT_EQ(synth->fallbacks(), 2);
  EXPECT_FALSE(synth->Synthesise(SynthesisSample{Viseme::kA, Viseme::kU, 1.5}, &d, &t).ok());
}

TEST_F(SynthesisBlend, FlowAlignmentBeatsCrossFadeMidTransition) {
  // Halfway between /A/ and /U/ (W = 0.5) compared with the head's true in-between
  // mouth: warping both keyframes onto V_t before blending leaves less texture error in
  // the mouth than blending them in place (double images of the lips).
  MouthShape a = VisemeMouthShape(Viseme::kA), u = VisemeMouthShape(Viseme::kU), mid;
  auto lerp = [](double x, double y) { return 0.5 * x + 0.5 * y; };
  mid.jaw = lerp(a.jaw, u.jaw);
  mid.rounding = lerp(a.rounding, u.rounding);
  mid.spreading = lerp(a.spreading, u.spreading);
  mid.protrusion = lerp(a.protrusion, u.protrusion);
  mid.teeth = lerp(a.teeth, u.teeth);
  const ProceduralHead head(options_);
  const EllipsoidFrame truth = head.FrameWithMouth(0, mid, nullptr);
  const auto region =
      ProceduralHead::MouthRegion(options_.map, truth.texture.width, truth.texture.height);
  double error[2] = {};
  for (int m = 0; m < 2; ++m) {
    SynthesisOptions o;
    o.mode = m == 0 ? BlendMode::kFlowAligned : BlendMode::kCrossFade;
    Result<VisemeSynthesiser> synth = VisemeSynthesiser::Create(library_, o);
    ASSERT_TRUE(synth.ok());
    DisplacementMap d;
    TextureMap t;
    ASSERT_TRUE(synth->Synthesise(SynthesisSample{Viseme::kA, Viseme::kU, 0.5}, &d, &t).ok());
    double sum = 0;
    int count = 0;
    for (size_t n = 0; n < region.size(); ++n) {
      if (!region[n]) continue;
      for (int c = 0; c < 3; ++c)
        sum += std::pow(double(t.pixels[3 * n + c]) - truth.texture.pixels[3 * n + c], 2);
      count += 3;
    }
    error[m] = std::sqrt(sum / count);
  }
  std::printf("mouth texture RMS at W=0.5: flow-aligned %.2f, cross-fade %.2f grey levels\n",
              error[0], error[1]);
  EXPECT_LT(error[0], error[1]);
}

TEST(SynthesisVisemePacket, RoundTripAndBadBytes) {
  VisemeStreamPacket p;
  p.time_ms = 1240;
  p.events = {{Viseme::kA, 1.243, 1.361}, {Viseme::kPBM, 1.361, 1.402}};
  p.pose.rotation = Eigen::Vector3d(0.01234, -0.0456, 0.002);
  p.pose.translation_mm = Eigen::Vector3d(3.21, -7.5, 12.04);
  Pose previous;
  previous.rotation = Eigen::Vector3d(0.012, -0.045, 0.002);
  previous.translation_mm = Eigen::Vector3d(3.2, -7.5, 12.0);
  const std::vector<uint8_t> bytes = EncodeVisemePacket(p, previous);
  EXPECT_LT(bytes.size(), 24u);
  Result<VisemeStreamPacket> back = DecodeVisemePacket(bytes.data(), bytes.size(), previous);
  ASSERT_TRUE(back.ok()) << back.status().message();
  EXPECT_EQ(back->time_ms, 1240);
  ASSERT_EQ(back->events.size(), 2u);
  EXPECT_EQ(back->events[1].viseme, Viseme::kPBM);
  EXPECT_NEAR(back->events[0].start_s, 1.243, 1e-9);
  EXPECT_NEAR(back->events[0].end_s, 1.361, 1e-9);
  for (int k = 0; k < 3; ++k) {
    EXPECT_NEAR(back->pose.rotation[k], p.pose.rotation[k], 0.5e-4 + 1e-12);
    EXPECT_NEAR(back->pose.translation_mm[k], p.pose.translation_mm[k], 0.025 + 1e-9);
  }
  for (size_t cut = 0; cut < bytes.size(); ++cut)
    EXPECT_FALSE(DecodeVisemePacket(bytes.data(), cut, previous).ok()) << cut;
  std::vector<uint8_t> bad = bytes;
  bad[3] = 40;  // first event's viseme id
  EXPECT_FALSE(DecodeVisemePacket(bad.data(), bad.size(), previous).ok());
  const uint8_t many[] = {0x01, 0x7f};
  EXPECT_FALSE(DecodeVisemePacket(many, sizeof many, previous).ok());
}

}  // namespace
}  // namespace facecast
