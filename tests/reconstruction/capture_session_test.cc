// CaptureSession (capture_session.h): the capture loop as a library, on the simulated rig at
// half resolution with 64 x 64 maps, against the procedural head's exact ground truth.
#include <cmath>
#include <memory>
#include <vector>

#include <gtest/gtest.h>
#include <Eigen/Geometry>

#include "facecast/capture/analysis/registration.h"
#include "facecast/capture/procedural_head.h"
#include "facecast/capture/reconstruction/capture_session.h"
#include "facecast/capture/reconstruction/rig.h"

namespace facecast {
namespace {

constexpr double kPi = 3.14159265358979323846;

CaptureSessionOptions SmallOptions() {
  CaptureSessionOptions options;
  options.reconstruction.map.width = options.reconstruction.map.height = 64;
  options.reconstruction.texture.width = options.reconstruction.texture.height = 64;
  options.reconstruction.stereo.guided_radius = 6;
  return options;
}

// RMS (mm) of the fused map against the ground truth over the face (|theta|, |phi| <= 1 rad),
// and the fraction of the face's ground-truth pixels that were measured.
struct FaceError {
  double rms_mm = 0, coverage = 0;
};
FaceError ErrorOverTheFace(const DisplacementMap& fused, const DisplacementMap& truth,
                           const MapGeometry& map) {
  double se = 0;
  int64_t n = 0, face = 0;
  for (int j = 0; j < map.height; ++j)
    for (int i = 0; i < map.width; ++i) {
      const size_t k = truth.Index(i, j);
      if (!truth.mask[k] || std::abs(map.Theta(i)) > 1.0 || std::abs(map.Phi(j)) > 1.0) continue;
      ++face;
      if (!fused.mask[k]) continue;
      se += std::pow(fused.distance_mm[k] - truth.distance_mm[k], 2);
      ++n;
    }
  FaceError e;
  e.rms_mm = n ? std::sqrt(se / n) : 1e9;
  e.coverage = face ? static_cast<double>(n) / face : 0;
  return e;
}

class CaptureSessionTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    RigOptions rig_options;
    rig_options.scale = 0.5;
    auto rig = RigSimulator::Create(rig_options);
    ASSERT_TRUE(rig.ok()) << rig.status().message();
    rig_ = std::move(rig.value()).release();
    ProceduralHeadOptions head_options;
    head_options.map = SmallOptions().reconstruction.map;
    head_ = new ProceduralHead(head_options);
    frames_ = new std::vector<RigFrame>();
    for (uint32_t k = 0; k < 3; ++k) {
      auto images = rig_->Render(MakeHeadMesh(*head_, k, 200));
      ASSERT_TRUE(images.ok()) << images.status().message();
      frames_->push_back(std::move(images.value()));
    }
  }
  static void TearDownTestSuite() {
    delete frames_;
    delete head_;
    delete rig_;
  }
  static RigSimulator* rig_;
  static ProceduralHead* head_;
  static std::vector<RigFrame>* frames_;
};
RigSimulator* CaptureSessionTest::rig_ = nullptr;
ProceduralHead* CaptureSessionTest::head_ = nullptr;
std::vector<RigFrame>* CaptureSessionTest::frames_ = nullptr;

TEST_F(CaptureSessionTest, BadOptionsFailWithAClearStatus) {
  CaptureSessionOptions options = SmallOptions();
  EXPECT_TRUE(options.Validate().ok());
  options.frame_rate_hz = 0;
  auto session = CaptureSession::CreateForRig(rig_->units(), options);
  ASSERT_FALSE(session.ok());
  EXPECT_EQ(session.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(session.status().message().find("frame_rate_hz"), std::string::npos)
      << session.status().message();

  options = SmallOptions();
  options.reconstruction.threads = 0;
  session = CaptureSession::CreateForRig(rig_->units(), options);
  ASSERT_FALSE(session.ok());
  EXPECT_EQ(session.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(session.status().message().find("reconstruction options"), std::string::npos)
      << session.status().message();
  EXPECT_NE(session.status().message().find("threads"), std::string::npos);

  // Bad registration settings matter only with registration in the loop.
  options = SmallOptions();
  options.registration.icp.max_iterations = 0;
  EXPECT_TRUE(options.Validate().ok());
  options.register_frames = true;
  session = CaptureSession::CreateForRig(rig_->units(), options);
  ASSERT_FALSE(session.ok());
  EXPECT_NE(session.status().message().find("registration options"), std::string::npos)
      << session.status().message();

  // No pairs; a colour camera count that differs from the pair count.
  session = CaptureSession::Create({}, {}, SmallOptions());
  ASSERT_FALSE(session.ok());
  EXPECT_EQ(session.status().code(), StatusCode::kInvalidArgument);
  std::vector<StereoCalibration> pairs;
  for (const RigUnit& unit : rig_->units()) pairs.push_back(CalibrationFromRig(unit));
  session = CaptureSession::Create(pairs, {rig_->units()[0].colour}, SmallOptions());
  ASSERT_FALSE(session.ok());
  EXPECT_NE(session.status().message().find("colour"), std::string::npos);

  // The loop's registration default: no further starts.
  EXPECT_EQ(CaptureSessionOptions().registration.icp.restart_rms_mm, 0);
  EXPECT_FALSE(CaptureSessionOptions().register_frames);
}

TEST_F(CaptureSessionTest, FramesOnTheKnownPoseMatchTheGroundTruth) {
  auto session = CaptureSession::CreateForRig(rig_->units(), SmallOptions());
  ASSERT_TRUE(session.ok()) << session.status().message();
  // Bad images fail and leave the session where it was.
  RigFrame wrong = (*frames_)[0];
  wrong.units.pop_back();
  EXPECT_FALSE(session->Process(wrong).ok());
  EXPECT_EQ(session->frames_processed(), 0u);
  const MapGeometry& map = session->options().reconstruction.map;
  for (uint32_t k = 0; k < frames_->size(); ++k) {
    const Ellipsoid e = head_->FrameEllipsoid(k);
    auto rec = session->ProcessReconstruction((*frames_)[k], &e);
    ASSERT_TRUE(rec.ok()) << rec.status().message();
    EXPECT_EQ(rec->frame.index, k);
    EXPECT_EQ(rec->frame.timestamp_us, 40000 * static_cast<int64_t>(k));  // 25 frames/s
    EXPECT_EQ(rec->frame.displacement.width, 64);
    EXPECT_EQ(rec->frame.texture.width, 64);
    EXPECT_LT((rec->frame.ellipsoid.centre - e.centre).norm(), 1e-12);
    // Within the bound of the reconstruction pipeline test (Reconstructor,
    // ProceduralHeadAtHalfResolution: < 3 mm over > 60 % of the face); measured (Embree):
    // 0.94, 1.53, 1.35 mm RMS over 100 % of the face for frames 0, 1, 2.
    const FaceError err = ErrorOverTheFace(rec->fused, head_->GroundTruth(k), map);
    EXPECT_LT(err.rms_mm, 2.0) << "frame " << k;
    EXPECT_GT(err.coverage, 0.95) << "frame " << k;
  }
  EXPECT_EQ(session->frames_processed(), 3u);
}

TEST_F(CaptureSessionTest, RegistrationInTheLoopFollowsTheHead) {
  CaptureSessionOptions options = SmallOptions();
  options.register_frames = true;
  auto session = CaptureSession::CreateForRig(rig_->units(), options);
  ASSERT_TRUE(session.ok()) << session.status().message();
  const MapGeometry& map = options.reconstruction.map;
  const Ellipsoid e0 = head_->FrameEllipsoid(0);
  for (uint32_t k = 0; k < frames_->size(); ++k) {
    // Frame 0 on the known pose (the reference), later frames on the registered ellipsoids.
    auto frame = session->ProcessReconstruction((*frames_)[k], k == 0 ? &e0 : nullptr);
    ASSERT_TRUE(frame.ok()) << frame.status().message();
    const Eigen::Isometry3d truth = head_->HeadPose(k).ToIsometry();
    const Eigen::Isometry3d estimate = frame->frame.pose.ToIsometry();
    const double rotation_deg = RotationError(estimate, truth) * 180 / kPi;
    const double translation_mm = TranslationError(estimate, truth, e0.centre);
    // Measured (Embree): 0.35 deg / 0.047 mm at frame 1, 0.50 deg / 0.085 mm at frame 2.
    EXPECT_LT(rotation_deg, 1.0) << "frame " << k;
    EXPECT_LT(translation_mm, 0.3) << "frame " << k;
    // The frame is measured on its registered ellipsoid E_t, close to the head's own.
    const Ellipsoid truth_e = head_->FrameEllipsoid(k);
    EXPECT_LT((frame->frame.ellipsoid.centre - truth_e.centre).norm(), 0.3) << "frame " << k;
    // Against the ground truth on the head's own ellipsoid: measured 0.94, 1.51, 1.39 mm RMS
    // over 100, 100, 98.9 % of the face (within 0.05 mm of the frames on the known pose).
    const FaceError err = ErrorOverTheFace(frame->fused, head_->GroundTruth(k), map);
    EXPECT_LT(err.rms_mm, 2.0) << "frame " << k;
    EXPECT_GT(err.coverage, 0.95) << "frame " << k;
  }
  EXPECT_GT(session->last_refinement().correspondences, 500u);  // measured 1495
}

// Reconstructor::Remap, which registration in the loop uses instead of a second
// reconstruction: the same output as reconstructing the frame on the other ellipsoid.
TEST_F(CaptureSessionTest, RemapIsBitIdenticalToReconstructingAgain) {
  const CaptureSessionOptions options = SmallOptions();
  std::vector<StereoCalibration> pairs;
  std::vector<CameraModel> colour;
  for (const RigUnit& unit : rig_->units()) {
    pairs.push_back(CalibrationFromRig(unit));
    colour.push_back(unit.colour);
  }
  auto reconstructor = Reconstructor::Create(pairs, colour, options.reconstruction);
  ASSERT_TRUE(reconstructor.ok());
  const Ellipsoid a = head_->FrameEllipsoid(0), b = head_->FrameEllipsoid(2);
  auto on_a = (*reconstructor)->Reconstruct((*frames_)[2], &a, 2, 80000);
  ASSERT_TRUE(on_a.ok());
  auto on_b = (*reconstructor)->Reconstruct((*frames_)[2], &b, 2, 80000);
  ASSERT_TRUE(on_b.ok());
  auto remapped = (*reconstructor)->Remap((*frames_)[2], std::move(on_a.value()), b, 2, 80000);
  ASSERT_TRUE(remapped.ok()) << remapped.status().message();
  ASSERT_GT(on_b->fused.ValidCount(), 1000u);
  EXPECT_EQ(remapped->fused.mask, on_b->fused.mask);
  EXPECT_EQ(remapped->fused.distance_mm, on_b->fused.distance_mm);
  EXPECT_EQ(remapped->frame.displacement.pixels, on_b->frame.displacement.pixels);
  EXPECT_EQ(remapped->frame.texture.pixels, on_b->frame.texture.pixels);
  EXPECT_EQ(remapped->stats.filled, on_b->stats.filled);
  EXPECT_EQ(remapped->stats.mapped, on_b->stats.mapped);
  EXPECT_LT((remapped->frame.ellipsoid.centre - b.centre).norm(), 1e-12);
  // A frame of another rig size is refused.
  RigFrame wrong = (*frames_)[2];
  wrong.units.pop_back();
  EXPECT_FALSE((*reconstructor)->Remap(wrong, *on_b, a, 2, 0).ok());
}

}  // namespace
}  // namespace facecast
