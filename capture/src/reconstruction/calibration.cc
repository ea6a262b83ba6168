#include "facecast/capture/reconstruction/calibration.h"

#include <cmath>
#include <fstream>
#include <sstream>

#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

namespace facecast {
namespace {

cv::Mat ToMat(const Eigen::Matrix3d& m) {
  cv::Mat out(3, 3, CV_64F);
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) out.at<double>(r, c) = m(r, c);
  return out;
}

Eigen::Matrix3d ToEigen3(const cv::Mat& m) {
  Eigen::Matrix3d out;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) out(r, c) = m.at<double>(r, c);
  return out;
}

cv::Mat Distortion(const CameraModel& camera) {
  cv::Mat d(1, 5, CV_64F);
  for (int k = 0; k < 5; ++k) d.at<double>(0, k) = camera.distortion[k];
  return d;
}

cv::Mat View(const GrayImage& image) {
  return cv::Mat(image.height, image.width, CV_8UC1, const_cast<uint8_t*>(image.pixels.data()));
}

GrayImage Remap(const GrayImage& image, const FloatImage& mx, const FloatImage& my) {
  GrayImage out(mx.width, mx.height);
  if (image.empty() || mx.empty()) return out;
  const cv::Mat x(mx.height, mx.width, CV_32FC1, const_cast<float*>(mx.values.data()));
  const cv::Mat y(my.height, my.width, CV_32FC1, const_cast<float*>(my.values.data()));
  cv::Mat target(out.height, out.width, CV_8UC1, out.pixels.data());
  cv::remap(View(image), target, x, y, cv::INTER_LINEAR, cv::BORDER_CONSTANT, cv::Scalar(0));
  return out;
}

}  // namespace

Status ChessboardOptions::Validate() const {
  if (cols < 3 || rows < 3 || cols > 50 || rows > 50)
    return InvalidArgument("board corners outside 3..50");
  if (!(square_mm > 0 && square_mm < 1000))
    return InvalidArgument("board square outside (0, 1000) mm");
  return Status::Ok();
}

Result<StereoCalibration> CalibrateStereoPair(const std::vector<GrayImage>& left,
                                              const std::vector<GrayImage>& right,
                                              const ChessboardOptions& board) {
  FACECAST_RETURN_IF_ERROR(board.Validate());
  if (left.size() != right.size())
    return InvalidArgument("calibration: " + std::to_string(left.size()) + " left and " +
                           std::to_string(right.size()) + " right images");
  if (left.size() < 3) return InvalidArgument("calibration needs at least 3 image pairs");
  const int W = left[0].width, H = left[0].height;
  std::vector<cv::Point3f> board_points;
  for (int r = 0; r < board.rows; ++r)
    for (int c = 0; c < board.cols; ++c)
      board_points.emplace_back(static_cast<float>(c * board.square_mm),
                                static_cast<float>(r * board.square_mm), 0.0f);
  std::vector<std::vector<cv::Point3f>> object;
  std::vector<std::vector<cv::Point2f>> lpts, rpts;
  for (size_t k = 0; k < left.size(); ++k) {
    if (left[k].empty() || right[k].empty())
      return InvalidArgument("calibration: image pair " + std::to_string(k) + " is empty");
    if (left[k].width != W || left[k].height != H || right[k].width != W || right[k].height != H)
      return InvalidArgument("calibration: image pair " + std::to_string(k) +
                             " differs in size from pair 0");
    std::vector<cv::Point2f> lc, rc;
    const cv::Size pattern(board.cols, board.rows);
    const int flags = cv::CALIB_CB_ADAPTIVE_THRESH | cv::CALIB_CB_NORMALIZE_IMAGE;
    if (!cv::findChessboardCorners(View(left[k]), pattern, lc, flags))
      return InvalidData("calibration: chessboard " + std::to_string(board.cols) + "x" +
                         std::to_string(board.rows) + " not found in left image " +
                         std::to_string(k));
    if (!cv::findChessboardCorners(View(right[k]), pattern, rc, flags))
      return InvalidData("calibration: chessboard " + std::to_string(board.cols) + "x" +
                         std::to_string(board.rows) + " not found in right image " +
                         std::to_string(k));
    const cv::TermCriteria criteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 50, 1e-4);
    cv::cornerSubPix(View(left[k]), lc, cv::Size(5, 5), cv::Size(-1, -1), criteria);
    cv::cornerSubPix(View(right[k]), rc, cv::Size(5, 5), cv::Size(-1, -1), criteria);
    object.push_back(board_points);
    lpts.push_back(lc);
    rpts.push_back(rc);
  }
  cv::Mat k1, d1, k2, d2, R, T, E, F;
  std::vector<cv::Mat> rv, tv;
  StereoCalibration result;
  try {
    const cv::Size size(W, H);
    result.left_rms = cv::calibrateCamera(object, lpts, size, k1, d1, rv, tv);
    result.right_rms = cv::calibrateCamera(object, rpts, size, k2, d2, rv, tv);
    result.stereo_rms = cv::stereoCalibrate(object, lpts, rpts, k1, d1, k2, d2, size, R, T, E, F,
                                            cv::CALIB_FIX_INTRINSIC);
  } catch (const cv::Exception& e) {
    return Internal(std::string("calibration did not converge: ") + e.what());
  }
  if (!std::isfinite(result.stereo_rms) || result.stereo_rms > 10)
    return InvalidData("calibration did not converge (stereo RMS " +
                       std::to_string(result.stereo_rms) + " px)");
  for (int side = 0; side < 2; ++side) {
    CameraModel& camera = side == 0 ? result.left : result.right;
    const cv::Mat& k = side == 0 ? k1 : k2;
    const cv::Mat& d = side == 0 ? d1 : d2;
    camera.width = W;
    camera.height = H;
    camera.K = ToEigen3(k);
    for (int c = 0; c < 5; ++c) camera.distortion[c] = d.at<double>(0, c);
  }
  result.right.R = ToEigen3(R);
  result.right.t = Eigen::Vector3d(T.at<double>(0), T.at<double>(1), T.at<double>(2));
  return result;
}

StereoCalibration PlaceInWorld(const StereoCalibration& pair, const CameraModel& left_in_world) {
  StereoCalibration out = pair;
  // x_left = R_l x_cal + t_l in the pair's own frame; the world pose replaces the left one.
  const Eigen::Matrix3d r_lr = pair.right.R * pair.left.R.transpose();
  const Eigen::Vector3d t_lr = pair.right.t - r_lr * pair.left.t;
  out.left.R = left_in_world.R;
  out.left.t = left_in_world.t;
  out.right.R = r_lr * left_in_world.R;
  out.right.t = r_lr * left_in_world.t + t_lr;
  return out;
}

StereoCalibration CalibrationFromRig(const RigUnit& unit) {
  StereoCalibration calibration;
  calibration.left = unit.left;
  calibration.right = unit.right;
  return calibration;
}

Result<Rectification> ComputeRectification(const StereoCalibration& calibration) {
  const CameraModel& l = calibration.left;
  const CameraModel& r = calibration.right;
  if (l.width != r.width || l.height != r.height)
    return InvalidArgument("rectification: cameras differ in size");
  const Eigen::Matrix3d rel_r = r.R * l.R.transpose();
  const Eigen::Vector3d rel_t = r.t - rel_r * l.t;
  cv::Mat R1, R2, P1, P2, Q;
  const cv::Size size(l.width, l.height);
  cv::Mat T = (cv::Mat_<double>(3, 1) << rel_t.x(), rel_t.y(), rel_t.z());
  Rectification out;
  try {
    cv::stereoRectify(ToMat(l.K), Distortion(l), ToMat(r.K), Distortion(r), size, ToMat(rel_r), T,
                      R1, R2, P1, P2, Q, cv::CALIB_ZERO_DISPARITY, -1, size);
    cv::Mat m1x, m1y, m2x, m2y;
    cv::initUndistortRectifyMap(ToMat(l.K), Distortion(l), R1, P1, size, CV_32FC1, m1x, m1y);
    cv::initUndistortRectifyMap(ToMat(r.K), Distortion(r), R2, P2, size, CV_32FC1, m2x, m2y);
    auto copy = [&](const cv::Mat& m, FloatImage* f) {
      *f = FloatImage(m.cols, m.rows);
      for (int y = 0; y < m.rows; ++y)
        for (int x = 0; x < m.cols; ++x) f->At(x, y) = m.at<float>(y, x);
    };
    copy(m1x, &out.left_map_x);
    copy(m1y, &out.left_map_y);
    copy(m2x, &out.right_map_x);
    copy(m2y, &out.right_map_y);
  } catch (const cv::Exception& e) {
    return Internal(std::string("rectification failed: ") + e.what());
  }
  if (std::abs(P2.at<double>(1, 3)) > 1e-6 * std::abs(P2.at<double>(0, 3)))
    return Unsupported("rectification: vertical stereo pairs are not supported");
  out.width = l.width;
  out.height = l.height;
  Eigen::Matrix<double, 3, 4> p1, p2;
  for (int a = 0; a < 3; ++a)
    for (int b = 0; b < 4; ++b) {
      p1(a, b) = P1.at<double>(a, b);
      p2(a, b) = P2.at<double>(a, b);
    }
  const Eigen::Matrix3d rect_r = ToEigen3(R1) * l.R;
  const Eigen::Vector3d rect_t = ToEigen3(R1) * l.t;
  Eigen::Matrix4d world_to_rect = Eigen::Matrix4d::Identity();
  world_to_rect.topLeftCorner<3, 3>() = rect_r;
  world_to_rect.topRightCorner<3, 1>() = rect_t;
  out.left_projection = p1 * world_to_rect;
  out.right_projection = p2 * world_to_rect;
  out.rectified_left.width = l.width;
  out.rectified_left.height = l.height;
  out.rectified_left.K = p1.leftCols<3>();
  out.rectified_left.R = rect_r;
  out.rectified_left.t = rect_t;
  out.disparity_offset = p1(0, 2) - p2(0, 2);
  out.focal_baseline = -p2(0, 3);
  return out;
}

GrayImage Rectification::RectifyLeft(const GrayImage& image) const {
  return Remap(image, left_map_x, left_map_y);
}
GrayImage Rectification::RectifyRight(const GrayImage& image) const {
  return Remap(image, right_map_x, right_map_y);
}

Status SaveCalibration(const std::string& path, const std::vector<StereoCalibration>& pairs) {
  std::ofstream file(path);
  if (!file) return IoError("cannot write " + path);
  file.precision(17);
  file << "facecast-calibration 1\npairs " << pairs.size() << "\n";
  for (const StereoCalibration& pair : pairs) {
    file << "pair rms " << pair.left_rms << " " << pair.right_rms << " " << pair.stereo_rms << "\n";
    for (const CameraModel* camera : {&pair.left, &pair.right}) {
      file << "camera " << camera->width << " " << camera->height << "\nK";
      for (int k = 0; k < 9; ++k) file << " " << camera->K(k / 3, k % 3);
      file << "\ndistortion";
      for (double d : camera->distortion) file << " " << d;
      file << "\nR";
      for (int k = 0; k < 9; ++k) file << " " << camera->R(k / 3, k % 3);
      file << "\nt " << camera->t.x() << " " << camera->t.y() << " " << camera->t.z() << "\n";
    }
  }
  if (!file) return IoError("write failed: " + path);
  return Status::Ok();
}

Result<std::vector<StereoCalibration>> LoadCalibration(const std::string& path) {
  std::ifstream file(path);
  if (!file) return IoError("cannot open " + path);
  std::string word;
  int version = 0;
  size_t count = 0;
  if (!(file >> word >> version) || word != "facecast-calibration" || version != 1)
    return InvalidData(path + ": not a facecast calibration file");
  if (!(file >> word >> count) || word != "pairs" || count > 64)
    return InvalidData(path + ": bad pair count");
  std::vector<StereoCalibration> pairs(count);
  for (StereoCalibration& pair : pairs) {
    std::string rms;
    if (!(file >> word >> rms >> pair.left_rms >> pair.right_rms >> pair.stereo_rms) ||
        word != "pair")
      return InvalidData(path + ": bad pair header");
    for (CameraModel* camera : {&pair.left, &pair.right}) {
      std::string k, d, r, t;
      file >> word >> camera->width >> camera->height >> k;
      for (int i = 0; i < 9; ++i) file >> camera->K(i / 3, i % 3);
      file >> d;
      for (double& v : camera->distortion) file >> v;
      file >> r;
      for (int i = 0; i < 9; ++i) file >> camera->R(i / 3, i % 3);
      file >> t >> camera->t.x() >> camera->t.y() >> camera->t.z();
      if (!file || word != "camera" || k != "K" || d != "distortion" || r != "R" || t != "t" ||
          camera->width < 1 || camera->height < 1 || camera->width > 16384 ||
          camera->height > 16384)
        return InvalidData(path + ": bad camera block");
    }
  }
  return pairs;
}

}  // namespace facecast
