// Tests of the procedural talking head: determinism, the thesis §5.1.2 motion bound, the
// mouth, ground truth against the packed map, holes of the mask and the pose/ellipsoid link.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <numbers>

#include "facecast/capture/procedural_head.h"

namespace facecast {
namespace {

ProceduralHeadOptions SmallOptions(uint32_t seed = 1) {
  ProceduralHeadOptions options;
  options.map.width = 64;
  options.map.height = 64;
  options.texture_width = 128;
  options.texture_height = 128;
  options.seed = seed;
  return options;
}

TEST(CaptureProceduralHead, DefaultAndSmallOptionsValidate) {
  EXPECT_TRUE(ProceduralHeadOptions{}.Validate().ok());
  EXPECT_TRUE(SmallOptions().Validate().ok());
}

TEST(CaptureProceduralHead, ValidateRejectsBadOptions) {
  auto rejected = [](auto mutate) {
    ProceduralHeadOptions o = SmallOptions();
    mutate(o);
    const Status s = o.Validate();
    EXPECT_FALSE(s.ok());
    return s.message();
  };
  rejected([](ProceduralHeadOptions& o) { o.map.width = 1; });
  rejected([](ProceduralHeadOptions& o) { o.range_mm = 0; });
  EXPECT_NE(rejected([](ProceduralHeadOptions& o) { o.texture_width = 5000; }).find("texture"),
            std::string::npos);
  EXPECT_NE(rejected([](ProceduralHeadOptions& o) { o.frame_rate = 0; }).find("frame rate"),
            std::string::npos);
  rejected([](ProceduralHeadOptions& o) { o.frame_rate = std::nan(""); });
  rejected([](ProceduralHeadOptions& o) { o.motion_rotation_deg = -1; });
  // Motion that would exceed 5 deg / 15 mm between frames is refused.
  EXPECT_NE(rejected([](ProceduralHeadOptions& o) {
              o.motion_rotation_deg = 500;
            }).find("per-frame bound"),
            std::string::npos);
  rejected([](ProceduralHeadOptions& o) { o.motion_translation_mm = 5000; });
  rejected([](ProceduralHeadOptions& o) { o.syllable_rate_hz = 11; });
}

TEST(CaptureProceduralHead, Deterministic) {
  const ProceduralHead a(SmallOptions()), b(SmallOptions());
  for (uint32_t index : {0u, 7u}) {
    const EllipsoidFrame fa = a.Frame(index), fb = b.Frame(index);
    EXPECT_EQ(fa.displacement.pixels, fb.displacement.pixels);
    EXPECT_EQ(fa.texture.pixels, fb.texture.pixels);
    EXPECT_EQ(fa.ellipsoid.centre, fb.ellipsoid.centre);
    EXPECT_EQ(fa.ellipsoid.axis1, fb.ellipsoid.axis1);
    EXPECT_EQ(fa.pose.rotation, fb.pose.rotation);
    EXPECT_EQ(fa.timestamp_us, fb.timestamp_us);
  }
  // Same object, repeated call.
  EXPECT_EQ(a.Frame(3).displacement.pixels, a.Frame(3).displacement.pixels);
  // Another seed changes the skin.
  const ProceduralHead c(SmallOptions(2));
  EXPECT_NE(a.Frame(0).texture.pixels, c.Frame(0).texture.pixels);
}

TEST(CaptureProceduralHead, FrameMetadata) {
  const ProceduralHead head(SmallOptions());
  const EllipsoidFrame frame = head.Frame(10);
  EXPECT_EQ(frame.index, 10u);
  EXPECT_EQ(frame.timestamp_us, 400000);  // 10 frames at 25 fps
  EXPECT_EQ(frame.displacement.width, 64);
  EXPECT_EQ(frame.displacement.height, 64);
  EXPECT_EQ(frame.displacement.pixels.size(), 64u * 64 * 3);
  EXPECT_EQ(frame.texture.width, 128);
  EXPECT_EQ(frame.texture.height, 128);
  EXPECT_TRUE(frame.ellipsoid.Validate().ok());
  // Frame 0 is at rest.
  const Pose rest = head.HeadPose(0);
  EXPECT_NEAR(rest.rotation.norm(), 0, 1e-12);
  EXPECT_NEAR(rest.translation_mm.norm(), 0, 1e-12);
}

TEST(CaptureProceduralHead, RigidMotionBetweenFramesWithinThesisBound) {
  for (uint32_t seed : {1u, 2u, 99u}) {
    const ProceduralHead head(SmallOptions(seed));
    double max_rotation_deg = 0, max_translation_mm = 0, total_motion = 0;
    for (uint32_t k = 0; k + 1 < 250; ++k) {
      const Eigen::Isometry3d a = head.HeadPose(k).ToIsometry();
      const Eigen::Isometry3d b = head.HeadPose(k + 1).ToIsometry();
      const Eigen::Isometry3d step = b * a.inverse();
      const double rotation_deg =
          Eigen::AngleAxisd(step.rotation()).angle() * 180.0 / std::numbers::pi;
      // The head centre is the origin of the head frame: its world motion is the translation.
      const double translation_mm = (b.translation() - a.translation()).norm();
      max_rotation_deg = std::max(max_rotation_deg, rotation_deg);
      max_translation_mm = std::max(max_translation_mm, translation_mm);
      total_motion += rotation_deg + translation_mm;
      // The frame ellipsoid follows the pose.
      const Ellipsoid e = head.FrameEllipsoid(k + 1);
      EXPECT_LT((e.centre - b.translation()).norm(), 1e-9);
    }
    EXPECT_LE(max_rotation_deg, 5.0) << "seed " << seed;
    EXPECT_LE(max_translation_mm, 15.0) << "seed " << seed;
    EXPECT_GT(total_motion, 1.0) << "the head should move at all";
  }
}

TEST(CaptureProceduralHead, MouthOpensAndCloses) {
  const ProceduralHead head(SmallOptions());
  double lo = 1, hi = 0;
  int changes = 0;
  double previous = head.MouthOpening(0);
  EXPECT_NEAR(previous, 0.0, 1e-12);  // closed at t = 0
  for (uint32_t k = 0; k < 250; ++k) {
    const double m = head.MouthOpening(k);
    ASSERT_GE(m, 0.0) << k;
    ASSERT_LE(m, 1.0) << k;
    lo = std::min(lo, m);
    hi = std::max(hi, m);
    if (std::abs(m - previous) > 1e-6) ++changes;
    previous = m;
  }
  EXPECT_LT(lo, 0.05);
  EXPECT_GT(hi, 0.4);
  EXPECT_GT(changes, 100);
  // An open mouth changes the measured geometry: a closed frame differs from an open one.
  uint32_t open = 0;
  for (uint32_t k = 1; k < 25; ++k)
    if (head.MouthOpening(k) > head.MouthOpening(open)) open = k;
  ASSERT_GT(head.MouthOpening(open), 0.3);
  const DisplacementMap closed_map = head.GroundTruth(0);
  const DisplacementMap open_map = head.GroundTruth(open);
  int deeper = 0;
  for (size_t k = 0; k < closed_map.distance_mm.size(); ++k)
    if (closed_map.mask[k] && open_map.mask[k] &&
        open_map.distance_mm[k] < closed_map.distance_mm[k] - 5.0)
      ++deeper;
  EXPECT_GT(deeper, 0) << "the open mouth should show a cavity";
}

TEST(CaptureProceduralHead, GroundTruthMatchesPackedWithinHalfStep) {
  const ProceduralHeadOptions options = SmallOptions();
  const ProceduralHead head(options);
  const DisplacementQuantiser quantiser(options.range_mm);
  for (uint32_t index : {0u, 5u, 13u}) {
    DisplacementMap truth;
    const EllipsoidFrame frame = head.Frame(index, &truth);
    const DisplacementMap unpacked = quantiser.Unpack(frame.displacement);
    ASSERT_EQ(truth.width, 64);
    ASSERT_EQ(truth.height, 64);
    EXPECT_EQ(unpacked.mask, truth.mask);
    for (size_t k = 0; k < truth.distance_mm.size(); ++k) {
      if (!truth.mask[k]) continue;
      ASSERT_LE(std::abs(unpacked.distance_mm[k] - truth.distance_mm[k]),
                quantiser.step_mm() / 2 * (1 + 1e-6))
          << "pixel " << k;
      // Plausible head radii in mm.
      ASSERT_GT(truth.distance_mm[k], 40.0);
      ASSERT_LT(truth.distance_mm[k], 160.0);
    }
    // GroundTruth() agrees with Frame(index, &truth).
    const DisplacementMap again = head.GroundTruth(index);
    EXPECT_EQ(again.distance_mm, truth.distance_mm);
  }
}

TEST(CaptureProceduralHead, GroundTruthIsTheSurfaceRadiusAlongEachRay) {
  const ProceduralHeadOptions options = SmallOptions();
  const ProceduralHead head(options);
  const uint32_t index = 9;
  const DisplacementMap truth = head.GroundTruth(index);
  const Ellipsoid rest = head.FrameEllipsoid(0);
  const MapGeometry& g = options.map;
  for (int j = 0; j < g.height; j += 3) {
    for (int i = 0; i < g.width; i += 3) {
      const double r = head.SurfaceRadius(rest.Ray(g.Theta(i), g.Phi(j)), head.MouthOpening(index));
      const size_t k = truth.Index(i, j);
      EXPECT_EQ(truth.mask[k], r > 0 ? 1 : 0) << i << "," << j;
      if (r > 0) {
        EXPECT_DOUBLE_EQ(truth.distance_mm[k], r);
      }
    }
  }
}

TEST(CaptureProceduralHead, WorldPointsFollowTheHeadPose) {
  // Eq. 4.9 with the frame's ellipsoid gives the head-frame surface point moved by the pose.
  const ProceduralHeadOptions options = SmallOptions();
  const ProceduralHead head(options);
  const uint32_t index = 40;
  const EllipsoidFrame frame = head.Frame(index);
  const DisplacementMap truth = head.GroundTruth(index);
  const Ellipsoid rest = head.FrameEllipsoid(0);
  const Eigen::Isometry3d pose = frame.pose.ToIsometry();
  ASSERT_GT(frame.pose.rotation.norm(), 1e-4);
  const MapGeometry& g = options.map;
  for (int j = 8; j < g.height; j += 8) {
    for (int i = 8; i < g.width; i += 8) {
      const size_t k = truth.Index(i, j);
      if (!truth.mask[k]) continue;
      const Eigen::Vector3d world =
          frame.ellipsoid.centre + truth.distance_mm[k] * frame.ellipsoid.Ray(g.Theta(i), g.Phi(j));
      const Eigen::Vector3d head_point =
          rest.centre + truth.distance_mm[k] * rest.Ray(g.Theta(i), g.Phi(j));
      EXPECT_LT((world - pose * head_point).norm(), 1e-9);
    }
  }
}

TEST(CaptureProceduralHead, MaskHasHolesWhereExpected) {
  const ProceduralHeadOptions options = SmallOptions();
  const ProceduralHead head(options);
  const DisplacementMap truth = head.GroundTruth(0);
  const int w = options.map.width, h = options.map.height;
  // The face centre is measured; behind the ears (theta near +-90 deg) and below the neck
  // (phi near -90 deg) nothing is.
  EXPECT_EQ(truth.mask[truth.Index(w / 2, h / 2)], 1);
  EXPECT_EQ(truth.mask[truth.Index(w / 2, h / 4)], 1);
  EXPECT_EQ(truth.mask[truth.Index(0, h / 2)], 0);
  EXPECT_EQ(truth.mask[truth.Index(w - 1, h / 2)], 0);
  EXPECT_EQ(truth.mask[truth.Index(w / 2, h - 1)], 0);
  const size_t valid = truth.ValidCount();
  EXPECT_GT(valid, static_cast<size_t>(w * h) / 2);
  EXPECT_LT(valid, static_cast<size_t>(w * h));
  // Holes are the packed code 0.
  const EllipsoidFrame frame = head.Frame(0);
  for (size_t k = 0; k < truth.mask.size(); ++k)
    ASSERT_EQ(PackedCode(&frame.displacement.pixels[k * 3]) == 0, truth.mask[k] == 0);
  // Rows: each column through the lower rows loses its bottom.
  int bottom_invalid = 0;
  for (int i = 0; i < w; ++i) bottom_invalid += truth.mask[truth.Index(i, h - 1)] == 0;
  EXPECT_EQ(bottom_invalid, w);
}

TEST(CaptureProceduralHead, TextureLooksLikeSkin) {
  const ProceduralHead head(SmallOptions());
  const EllipsoidFrame frame = head.Frame(0);
  const uint8_t* centre = frame.texture.At(64, 64);
  // Warm skin tone: red above green above blue around the face.
  EXPECT_GT(centre[0], centre[2]);
  double mean_red = 0;
  for (size_t k = 0; k < frame.texture.pixels.size(); k += 3) mean_red += frame.texture.pixels[k];
  mean_red /= frame.texture.pixels.size() / 3.0;
  EXPECT_GT(mean_red, 60);
}

}  // namespace
}  // namespace facecast
