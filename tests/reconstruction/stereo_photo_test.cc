// `facecast stereo` on a real rectified photograph pair with ground truth: Middlebury's Aloe
// (1282x1110, the full-size views 1 and 5 of the 2006 data set, ground-truth disparity as grey
// value, 0 = unknown), as Debian's opencv-doc package ships it in its samples
// (aloeL.jpg, aloeR.jpg, aloeGT.png; scripts/install-deps.sh installs it). Matched at half size
// (641x555, disparities 1..140) to keep the test short, against OpenCV's StereoSGBM on the
// same pair computed here. Unmatched pixels count as errors.
#include <cstdio>
#include <string>

#include <gtest/gtest.h>

#include "facecast/capture/reconstruction/stereo.h"
#include "facecast/model/image_io.h"

#ifndef FACECAST_OPENCV_SAMPLES
#define FACECAST_OPENCV_SAMPLES "/usr/share/doc/opencv-doc/examples/data"
#endif

namespace facecast {
namespace {

Result<GrayImage> ReadGrey(const std::string& path) {
  Result<ImageRgb8> rgb = ReadPng(path);
  if (!rgb.ok()) return rgb.status();
  GrayImage grey(rgb->width, rgb->height);
  for (size_t k = 0; k < grey.pixels.size(); ++k)
    grey.pixels[k] = static_cast<uint8_t>((rgb->pixels[3 * k] * 77 + rgb->pixels[3 * k + 1] * 150 +
                                           rgb->pixels[3 * k + 2] * 29 + 128) >>
                                          8);
  return grey;
}

// The options `facecast stereo` runs with: the library defaults, face-capture steps off.
StereoOptions PhotoOptions(int max_disparity) {
  StereoOptions o;
  o.min_disparity = 1;
  o.max_disparity = max_disparity;
  o.closing_size = 0;
  o.erosion_size = 0;
  o.largest_component = false;
  o.threads = 2;
  return o;
}

TEST(StereoPhoto, AloeHalfSizeDenserThanSixtyPercentAndNoWorseThanSgbm) {
  const std::string dir = FACECAST_OPENCV_SAMPLES;
  Result<GrayImage> left = ReadGrey(dir + "/aloeL.jpg"), right = ReadGrey(dir + "/aloeR.jpg"),
                    truth_png = ReadGrey(dir + "/aloeGT.png");
  ASSERT_TRUE(left.ok() && right.ok() && truth_png.ok())
      << "the Aloe pair of Debian's opencv-doc is missing in " << dir
      << " (scripts/install-deps.sh installs it)";
  ASSERT_EQ(left->width, 1282);
  ASSERT_EQ(left->height, 1110);
  FloatImage truth(truth_png->width, truth_png->height);
  for (size_t k = 0; k < truth.values.size(); ++k) truth.values[k] = truth_png->pixels[k];
  const GrayImage l = DownscaleImage(*left, 2), r = DownscaleImage(*right, 2);
  const FloatImage t = DownscaleDisparity(truth, 2);
  const StereoOptions options = PhotoOptions(140);
  Result<StereoResult> ours = MatchStereo(l, r, options);
  ASSERT_TRUE(ours.ok()) << ours.status().message();
  Result<FloatImage> sgbm =
      MatchStereoOpenCv(l, r, options.min_disparity, options.max_disparity, OpenCvStereo::kSgbm, 5);
  ASSERT_TRUE(sgbm.ok()) << sgbm.status().message();
  const DisparityComparison a = CompareDisparities(ours->disparity, t),
                            b = CompareDisparities(*sgbm, t);
  const StereoStats& s = ours->stats;
  std::printf(
      "aloe 641x555: ours density %.1f %%, bad>1/2/4 %.1f/%.1f/%.1f %% (matched: bad>2 %.2f %%); "
      "SGBM density %.1f %%, bad>1/2/4 %.1f/%.1f/%.1f %% (matched: bad>2 %.2f %%)\n"
      "  best NCC mean %.3f sigma %.3f, t1 %.3f (mean + sigma %.3f, capped %d, lowered %d), "
      "t2 %.3f, %lld seeds of %lld\n",
      a.density_percent, a.bad_percent[0], a.bad_percent[1], a.bad_percent[2],
      a.bad_matched_percent[1], b.density_percent, b.bad_percent[0], b.bad_percent[1],
      b.bad_percent[2], b.bad_matched_percent[1], s.mean_best, s.sigma_best, s.t1, s.t1_thesis,
      s.t1_capped, s.t1_lowered, s.t2, static_cast<long long>(s.seeds),
      static_cast<long long>(s.candidates));
  ASSERT_GT(a.truth, a.pixels / 2);
  // Issue 16's bars: density >= 60 % of the pixels, and no more pixels off by > 2 px
  // (unmatched counted) than SGBM.
  EXPECT_GE(a.density_percent, 60.0);
  EXPECT_LE(a.bad_percent[1], b.bad_percent[1]);
  // What we keep is accurate.
  EXPECT_LT(a.bad_matched_percent[1], 5.0);
  // The thesis's t1 = mean + sigma is above the cap on this pair, and the log says so.
  EXPECT_TRUE(s.t1_capped);
  EXPECT_LT(s.t1, 1.0);
  // Without the bounds (t1 at mean + sigma, no seed floor) there would be almost no seeds.
  StereoOptions unbounded = options;
  unbounded.t1_max = 0.9999;
  unbounded.min_seed_fraction = 0;
  Result<StereoResult> thesis = MatchStereo(l, r, unbounded);
  ASSERT_TRUE(thesis.ok());
  std::printf("  unbounded t1 %.4f: %lld seeds, density %.1f %%\n", thesis->stats.t1,
              static_cast<long long>(thesis->stats.seeds),
              CompareDisparities(thesis->disparity, t).density_percent);
  EXPECT_LT(thesis->stats.valid, ours->stats.valid / 2);
  // A higher seed floor lowers t1 to the best-score quantile, and says so.
  StereoOptions floor = options;
  floor.min_seed_fraction = 0.1;
  Result<StereoResult> lowered = MatchStereo(l, r, floor);
  ASSERT_TRUE(lowered.ok());
  std::printf("  seed floor 10 %%: t1 %.3f, %lld seeds\n", lowered->stats.t1,
              static_cast<long long>(lowered->stats.seeds));
  EXPECT_TRUE(lowered->stats.t1_lowered);
  EXPECT_LT(lowered->stats.t1, s.t1);
  EXPECT_GE(lowered->stats.seeds, lowered->stats.candidates / 10);
}

}  // namespace
}  // namespace facecast
