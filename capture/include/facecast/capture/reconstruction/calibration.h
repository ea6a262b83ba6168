// Chart-based calibration (Zhang's method through OpenCV, thesis §3.3.2) of a stereo pair,
// its rectification (§3.3.3, OpenCV stereoRectify / initUndistortRectifyMap), and a text
// file format holding the calibrations of every unit in one world frame.
#pragma once

#include <string>
#include <vector>

#include <Eigen/Core>

#include "facecast/capture/reconstruction/mesh_types.h"
#include "facecast/capture/reconstruction/rig.h"
#include "facecast/model/status.h"

namespace facecast {

/// One stereo pair: both cameras' intrinsics and world extrinsics, and the calibration's
/// reprojection RMS (px; 0 when the parameters came from the simulator).
struct StereoCalibration {
  CameraModel left, right;
  double left_rms = 0, right_rms = 0, stereo_rms = 0;
};

struct ChessboardOptions {
  int cols = 9;             ///< inner corners per row
  int rows = 6;             ///< inner corners per column
  double square_mm = 25.0;  ///< square side
  Status Validate() const;
};

/// Detects the board in every left/right image pair (sub-pixel corners), calibrates each
/// camera (5 distortion coefficients) and then the pair (intrinsics fixed). The world frame
/// is the left camera's. Fails when images differ in size, a board is not found in some
/// image (named by index), or fewer than 3 pairs remain.
Result<StereoCalibration> CalibrateStereoPair(const std::vector<GrayImage>& left,
                                              const std::vector<GrayImage>& right,
                                              const ChessboardOptions& board);

/// Rectified geometry of one pair and the resampling maps.
struct Rectification {
  int width = 0, height = 0;
  /// World -> rectified image projections (eq. 3.2) of the left and right cameras; rows
  /// are epipolar lines and disparity = u_left - u_right.
  Eigen::Matrix<double, 3, 4> left_projection, right_projection;
  CameraModel rectified_left;  ///< the rectified left camera (for ground-truth rendering)
  /// Disparity of a point at depth z (mm) in the rectified left frame: offset - fb / z.
  double disparity_offset = 0, focal_baseline = 0;
  FloatImage left_map_x, left_map_y, right_map_x, right_map_y;  ///< source px per target px

  double DisparityAtDepth(double z_mm) const { return disparity_offset + focal_baseline / z_mm; }
  GrayImage RectifyLeft(const GrayImage& image) const;
  GrayImage RectifyRight(const GrayImage& image) const;
};

Result<Rectification> ComputeRectification(const StereoCalibration& calibration);

/// Places a pair calibrated in its left camera's frame (CalibrateStereoPair) into the world:
/// the left camera takes `left_in_world`'s pose (R, t); intrinsics, distortion, the
/// left-to-right pose and the RMS figures are kept.
StereoCalibration PlaceInWorld(const StereoCalibration& pair, const CameraModel& left_in_world);

/// The exact calibration of a simulated unit.
StereoCalibration CalibrationFromRig(const RigUnit& unit);

/// Text file: one block per pair ("pair", then K, distortion, R, t of each camera and RMS).
Status SaveCalibration(const std::string& path, const std::vector<StereoCalibration>& pairs);
Result<std::vector<StereoCalibration>> LoadCalibration(const std::string& path);

}  // namespace facecast
