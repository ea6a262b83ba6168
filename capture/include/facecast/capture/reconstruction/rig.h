// The simulated capture rig of thesis §3.2 (fig. 3.1, 3.4): three units 700 mm from the head,
// 50 deg apart, each with two IR cameras (768x576, 9 mm lens on a 6.4x4.8 mm sensor, 200 mm
// baseline), one colour camera and one IR random-dot projector (§3.2.1). Renders any
// triangle mesh into synchronised IR and colour images with exact ground truth.
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "facecast/capture/reconstruction/mesh_types.h"
#include "facecast/model/maps.h"
#include "facecast/model/status.h"

namespace facecast {

/// A pinhole camera with OpenCV's 5-coefficient distortion (k1 k2 p1 p2 k3).
/// x_camera = R * x_world + t (mm); pixel = K * x_camera / z. Pixel centres at integers.
struct CameraModel {
  int width = 768;   ///< px
  int height = 576;  ///< px
  Eigen::Matrix3d K = Eigen::Matrix3d::Identity();
  std::array<double, 5> distortion{};  ///< k1 k2 p1 p2 k3 (the simulator renders none)
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  Eigen::Vector3d t = Eigen::Vector3d::Zero();  ///< mm

  Eigen::Vector3d Centre() const { return -R.transpose() * t; }
  /// P = K [R | t] (eq. 3.4), 3x4.
  Eigen::Matrix<double, 3, 4> Projection() const;
  /// Projects a world point (no distortion); false when it is behind the camera.
  bool Project(const Eigen::Vector3d& world, Eigen::Vector2d* pixel, double* depth_mm) const;
  /// Unit world direction of the ray through pixel (u, v) (no distortion).
  Eigen::Vector3d RayDirection(double u, double v) const;
  /// A camera at `centre` looking at `target` with `up` roughly the image's -v direction.
  static CameraModel LookAt(const Eigen::Vector3d& centre, const Eigen::Vector3d& target,
                            const Eigen::Vector3d& up, int width, int height, double focal_px);
};

/// The projected patterns of Table 3.3: a random-dot slide, a structured line pattern
/// (lines at 0..90 deg fanning out from all four corners) or a random "spaghetti" of curved
/// lines.
enum class SlidePattern { kRandomDots, kLines, kSpaghetti };

/// The random-dot slide of §3.2.1: grey levels from the full-period multiplicative
/// congruential generator x <- 16807 x mod (2^31 - 1) (Park-Miller, range 1..2^31-2),
/// quantised to `grey_levels` levels uniform from black (0) to white (255), one value per
/// dot_size x dot_size block. The line patterns draw white lines `dot_size` slide px wide
/// on black (grey_levels unused).
struct SlideOptions {
  SlidePattern pattern = SlidePattern::kRandomDots;
  int width = 675;       ///< slide pixels
  int height = 450;      ///< slide pixels
  int dot_size = 1;      ///< slide pixels per dot side
  int grey_levels = 10;  ///< 2 = binary
  uint32_t seed = 1;     ///< generator start, 1..2^31-2
  Status Validate() const;
};
/// Random-dot slide intensities in [0, 1], row-major width x height (ignores `pattern`).
std::vector<float> MakeRandomDotSlide(const SlideOptions& options);
/// The slide of `options.pattern`, intensities in [0, 1], row-major width x height.
std::vector<float> MakeSlide(const SlideOptions& options);
/// The generator itself (exposed for tests): next state from `state` in 1..2^31-2.
uint32_t MinimalStandardNext(uint32_t state);

struct RigOptions {
  int units = 3;                       ///< capture units, spread symmetrically about the front
  double distance_mm = 700.0;          ///< unit to head centre (origin)
  double unit_angle_deg = 50.0;        ///< angle between neighbouring units
  double baseline_mm = 200.0;          ///< IR stereo baseline
  bool converge = true;                ///< IR cameras toe in to the head centre
  int width = 768;                     ///< IR/colour image width, px
  int height = 576;                    ///< IR/colour image height, px
  double focal_mm = 9.0;               ///< lens focal length
  double sensor_width_mm = 6.4;        ///< CCD width (height = sensor_width * height / width)
  double colour_offset_mm = 60.0;      ///< colour camera above the unit centre
  double projector_offset_mm = -70.0;  ///< projector below the unit centre
  double projector_width_mm = 550.0;   ///< slide image width at distance_mm (37 cm high)
  SlideOptions slide;
  double ir_albedo = 0.8;      ///< Lambertian IR reflectance of the surface
  double ir_ambient = 0.04;    ///< ambient IR irradiance, fraction of one projector
  double exposure = 120.0;     ///< grey level of albedo 1 lit by one white dot at 700 mm
  int supersample = 2;         ///< IR rays per pixel = supersample^2 (pixel integration)
  double blur_sigma_px = 0.5;  ///< Gaussian lens blur
  double noise_sigma = 1.5;    ///< Gaussian sensor noise, grey levels
  uint32_t noise_seed = 7;
  std::vector<double> colour_gains = {1.0, 0.92, 1.06};  ///< per unit (eq. 4.13 tests)
  int threads = 2;                                       ///< render threads
  double scale = 1.0;                                    ///< image-size scale (tests render 0.5x)

  Status Validate() const;
  double FocalPx() const { return focal_mm / sensor_width_mm * width * scale; }
  int ScaledWidth() const { return static_cast<int>(width * scale + 0.5); }
  int ScaledHeight() const { return static_cast<int>(height * scale + 0.5); }
};

/// The cameras and projector of one unit.
struct RigUnit {
  CameraModel left, right, colour;  ///< IR left, IR right, colour
  CameraModel projector;            ///< slide pixels, width x height of the slide
};

/// One synchronised frame of the rig, with ground truth.
struct RigUnitImages {
  GrayImage left, right;               ///< IR images with the projected pattern
  ImageRgb8 colour;                    ///< colour image
  FloatImage left_depth, right_depth;  ///< ground-truth z in each IR camera, mm; 0 = none
};
struct RigFrame {
  std::vector<RigUnitImages> units;
};

class RayCaster;

/// Builds the rig and renders meshes.
class RigSimulator {
 public:
  static Result<std::unique_ptr<RigSimulator>> Create(const RigOptions& options);
  ~RigSimulator();

  const RigOptions& options() const { return options_; }
  const std::vector<RigUnit>& units() const { return units_; }

  /// Renders all IR and colour images of `mesh` with all projectors on at once. With
  /// `only_unit` >= 0 only that unit's images are rendered (still lit by every projector);
  /// the other units' images stay empty.
  Result<RigFrame> Render(const TriangleMesh& mesh, int only_unit = -1) const;
  /// Ground-truth z (mm, 0 = background) of `mesh` seen from any camera.
  Result<FloatImage> RenderDepth(const TriangleMesh& mesh, const CameraModel& camera) const;

  /// A chessboard of inner corners `cols` x `rows`, square `square_mm`, posed by `board_pose`
  /// (board frame: x right, y down, z into the board; origin at the first inner corner),
  /// seen by `camera` under uniform IR light; anti-aliased by 4x4 supersampling.
  GrayImage RenderChessboard(const CameraModel& camera, int cols, int rows, double square_mm,
                             const Eigen::Isometry3d& board_pose) const;

 private:
  explicit RigSimulator(const RigOptions& options);
  RigOptions options_;
  std::vector<RigUnit> units_;
  std::vector<float> slide_;
};

/// Random board poses for calibration: boards facing the unit's cameras within +-`tilt_deg`,
/// centred near the head position; deterministic in `seed`.
std::vector<Eigen::Isometry3d> CalibrationBoardPoses(const RigUnit& unit, int count, int cols,
                                                     int rows, double square_mm, double tilt_deg,
                                                     uint32_t seed);

}  // namespace facecast
