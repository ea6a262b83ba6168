#include "facecast/capture/procedural_head.h"

#include <algorithm>
#include <cmath>
#include <string>

namespace facecast {
namespace {

constexpr double kPi = 3.14159265358979323846;

// Head shape in mm: semi-axes of the skull-like base ellipsoid (x: half width, y: half
// height, z: centre to the front of the face).
constexpr double kSkullX = 76.0, kSkullY = 104.0, kSkullZ = 96.0;
constexpr double kMouthLatitude = -0.435;   // rad, the seam between the lips
constexpr double kMaxMouthGap = 0.13;       // rad of latitude the jaw drops when fully open
constexpr double kNeckLatitude = -1.15;     // below this nothing is measured
constexpr double kEarLongitude = 1.40;      // beyond this (behind the ears) nothing is measured

double Bump(double lon, double lat, double c_lon, double c_lat, double s_lon, double s_lat) {
  const double a = (lon - c_lon) / s_lon, b = (lat - c_lat) / s_lat;
  return std::exp(-(a * a + b * b));
}
double MirroredBump(double lon, double lat, double c_lon, double c_lat, double s_lon,
                    double s_lat) {
  return Bump(lon, lat, c_lon, c_lat, s_lon, s_lat) + Bump(lon, lat, -c_lon, c_lat, s_lon, s_lat);
}
double SmoothStep(double edge0, double edge1, double x) {
  const double t = std::clamp((x - edge0) / (edge1 - edge0), 0.0, 1.0);
  return t * t * (3 - 2 * t);
}

uint32_t Hash(int32_t x, int32_t y, uint32_t seed) {
  uint32_t h = static_cast<uint32_t>(x) * 374761393u + static_cast<uint32_t>(y) * 668265263u +
               seed * 2246822519u;
  h = (h ^ (h >> 13)) * 1274126177u;
  return h ^ (h >> 16);
}
// Smooth value noise in [-1, 1] on a lattice of spacing 1.
double ValueNoise(double x, double y, uint32_t seed) {
  const double fx = std::floor(x), fy = std::floor(y);
  const int32_t ix = static_cast<int32_t>(fx), iy = static_cast<int32_t>(fy);
  const double tx = x - fx, ty = y - fy;
  const double sx = tx * tx * (3 - 2 * tx), sy = ty * ty * (3 - 2 * ty);
  auto v = [&](int32_t a, int32_t b) { return Hash(a, b, seed) * (2.0 / 4294967295.0) - 1.0; };
  const double top = v(ix, iy) + (v(ix + 1, iy) - v(ix, iy)) * sx;
  const double bottom = v(ix, iy + 1) + (v(ix + 1, iy + 1) - v(ix, iy + 1)) * sx;
  return top + (bottom - top) * sy;
}

// Where a head-frame direction lands on the closed-mouth face, given the jaw opening.
struct FacePoint {
  double lon = 0, lat = 0;   // closed-mouth coordinates to evaluate features at
  double cavity = 0;         // 0 outside the open mouth, up to 1 deep inside it
  double cavity_position = 0;  // 0 at the upper lip edge .. 1 at the lower lip edge
  bool measurable = true;
};

FacePoint Locate(const Eigen::Vector3d& d, double opening) {
  FacePoint p;
  const double lon = std::atan2(d.x(), d.z());
  const double lat = std::asin(std::clamp(d.y(), -1.0, 1.0));
  p.lon = lon;
  p.lat = lat;
  p.measurable = lat > kNeckLatitude && std::abs(lon) < kEarLongitude;
  if (opening <= 0 || lat >= kMouthLatitude) return p;
  // The jaw drops the lower face by `shift` of latitude, most between the mouth corners,
  // fading towards the sides and the neck.
  const double jaw_weight = std::exp(-std::pow(lon / 0.55, 2));
  const double fade = SmoothStep(-1.3, -0.9, lat);
  const double shift = kMaxMouthGap * opening * jaw_weight * fade;
  if (lat >= kMouthLatitude - shift) {
    p.lat = kMouthLatitude;
    p.cavity_position = (kMouthLatitude - lat) / std::max(shift, 1e-9);
    p.cavity = std::sin(kPi * p.cavity_position) * std::exp(-std::pow(lon / 0.16, 2));
  } else {
    p.lat = lat + shift;
  }
  return p;
}

}  // namespace

Status ProceduralHeadOptions::Validate() const {
  FACECAST_RETURN_IF_ERROR(map.Validate());
  FACECAST_RETURN_IF_ERROR(DisplacementQuantiser(range_mm).Validate());
  if (texture_width < 2 || texture_height < 2 || texture_width > MapGeometry::kMaxDimension ||
      texture_height > MapGeometry::kMaxDimension)
    return InvalidArgument("texture size outside 2.." +
                           std::to_string(MapGeometry::kMaxDimension));
  if (!(frame_rate >= 1 && frame_rate <= 240)) return InvalidArgument("frame rate outside 1..240");
  if (!(motion_rotation_deg >= 0 && motion_translation_mm >= 0))
    return InvalidArgument("motion amplitudes must be non-negative");
  // The fastest component of the motion below turns at 0.31 Hz; its per-frame step must stay
  // within the thesis's inter-frame bound.
  const double step_rotation = motion_rotation_deg * 2 * kPi * 0.31 / frame_rate * 1.5;
  const double step_translation = motion_translation_mm * 2 * kPi * 0.21 / frame_rate * 1.5;
  if (step_rotation > max_step_rotation_deg || step_translation > max_step_translation_mm)
    return InvalidArgument("motion amplitudes exceed the per-frame bound of " +
                           std::to_string(max_step_rotation_deg) + " deg and " +
                           std::to_string(max_step_translation_mm) + " mm");
  if (!(syllable_rate_hz >= 0 && syllable_rate_hz <= 10))
    return InvalidArgument("syllable rate outside 0..10 Hz");
  return Status::Ok();
}

ProceduralHead::ProceduralHead(const ProceduralHeadOptions& options) : options_(options) {
  base_ellipsoid_ = Ellipsoid::AxisAligned(Eigen::Vector3d::Zero(), 100.0, options.map.alpha);
  for (int k = 0; k < 4; ++k) phase_[k] = (Hash(k, 17, options.seed) % 6283) / 1000.0;
}

double ProceduralHead::MouthOpening(uint32_t index) const {
  const double t = index / options_.frame_rate;
  const double cycles = t * options_.syllable_rate_hz;
  const double syllable = std::floor(cycles);
  // Each syllable opens by its own amount; the mouth is closed at t = 0.
  const double amplitude = 0.45 + 0.55 * (Hash(static_cast<int32_t>(syllable), 3, options_.seed) %
                                          1000) / 999.0;
  const double s = std::sin(kPi * (cycles - syllable));
  return amplitude * s * s;
}

Pose ProceduralHead::HeadPose(uint32_t index) const {
  const double t = index / options_.frame_rate;
  const double deg = kPi / 180.0;
  const double r = options_.motion_rotation_deg * deg;
  const double m = options_.motion_translation_mm;
  Pose pose;
  // Slow motion starting from rest at frame 0.
  auto wave = [&](double hz, double phase) {
    return std::sin(2 * kPi * hz * t + phase) - std::sin(phase);
  };
  pose.rotation = Eigen::Vector3d(0.5 * r * wave(0.31, phase_[1]),  // pitch (nod)
                                  r * wave(0.23, phase_[0]),        // yaw (turn)
                                  0.3 * r * wave(0.17, phase_[2]));  // roll
  pose.translation_mm = Eigen::Vector3d(m * wave(0.13, phase_[3]), 0.5 * m * wave(0.21, phase_[0]),
                                        0.5 * m * wave(0.11, phase_[2]));
  return pose;
}

Ellipsoid ProceduralHead::FrameEllipsoid(uint32_t index) const {
  return base_ellipsoid_.Transformed(HeadPose(index).ToIsometry());
}

double ProceduralHead::SurfaceRadius(const Eigen::Vector3d& d, double opening) const {
  const FacePoint p = Locate(d, opening);
  if (!p.measurable) return -1.0;
  // The base skull, evaluated along the actual direction (it does not move with the jaw).
  const double base = 1.0 / std::sqrt(std::pow(d.x() / kSkullX, 2) + std::pow(d.y() / kSkullY, 2) +
                                      std::pow(d.z() / kSkullZ, 2));
  const double lon = p.lon, lat = p.lat;
  double features = 0;
  features += 17.0 * Bump(lon, lat, 0.0, -0.10, 0.09, 0.22);          // nasal ridge
  features += 9.0 * Bump(lon, lat, 0.0, -0.24, 0.085, 0.075);        // nose tip
  features += 4.0 * MirroredBump(lon, lat, 0.12, -0.29, 0.06, 0.05);  // alae
  features -= 11.0 * MirroredBump(lon, lat, 0.33, 0.10, 0.16, 0.10);  // eye sockets
  features += 7.0 * MirroredBump(lon, lat, 0.33, 0.09, 0.085, 0.055); // eyeballs
  features += 5.0 * MirroredBump(lon, lat, 0.30, 0.27, 0.25, 0.06);   // brow ridges
  features += 6.0 * MirroredBump(lon, lat, 0.55, -0.22, 0.20, 0.20);  // cheeks
  features += 6.5 * Bump(lon, lat, 0.0, -0.405, 0.21, 0.035);        // upper lip
  features += 6.5 * Bump(lon, lat, 0.0, -0.475, 0.19, 0.045);        // lower lip
  features += 8.0 * Bump(lon, lat, 0.0, -0.76, 0.20, 0.12);          // chin
  features += 9.0 * MirroredBump(lon, lat, 1.38, 0.0, 0.05, 0.18);    // ears
  features -= 22.0 * SmoothStep(-0.95, -1.25, lat) * std::exp(-std::pow(lon / 0.8, 2));  // neck
  // Fine skin relief (pores, wrinkles), a few tenths of a millimetre.
  features += 0.25 * ValueNoise(lon * 90, lat * 90, options_.seed) +
              0.15 * ValueNoise(lon * 220, lat * 220, options_.seed + 1);
  return base + features - 24.0 * p.cavity;
}

void ProceduralHead::SurfaceColour(const Eigen::Vector3d& d, double opening, uint8_t rgb[3]) const {
  const FacePoint p = Locate(d, opening);
  const double lon = p.lon, lat = p.lat;
  const uint32_t seed = options_.seed + 100;
  const double blotch = 0.06 * ValueNoise(lon * 12, lat * 12, seed) +
                        0.035 * ValueNoise(lon * 60, lat * 60, seed + 1) +
                        0.02 * ValueNoise(lon * 250, lat * 250, seed + 2);
  double r = 222, g = 170, b = 138;
  auto mix = [&](double w, double cr, double cg, double cb) {
    w = std::clamp(w, 0.0, 1.0);
    r += (cr - r) * w;
    g += (cg - g) * w;
    b += (cb - b) * w;
  };
  mix(0.5 * MirroredBump(lon, lat, 0.5, -0.25, 0.15, 0.12), 226, 130, 120);   // rosy cheeks
  mix(1.6 * (Bump(lon, lat, 0.0, -0.405, 0.19, 0.03) + Bump(lon, lat, 0.0, -0.475, 0.17, 0.04)),
      176, 76, 78);                                                           // lips
  mix(1.8 * MirroredBump(lon, lat, 0.30, 0.285, 0.17, 0.028), 70, 48, 36);      // eyebrows
  mix(SmoothStep(0.62, 0.78, lat + 0.08 * std::abs(lon)), 64, 44, 30);         // hair
  const double eye = MirroredBump(lon, lat, 0.33, 0.09, 0.075, 0.032);
  if (eye > 0.45) {
    mix(1.0, 238, 236, 232);
    const double iris = MirroredBump(lon, lat, 0.33, 0.09, 0.028, 0.026);
    if (iris > 0.4) mix(1.0, 82, 60, 40);
    if (iris > 0.8) mix(1.0, 15, 12, 12);
  }
  if (p.cavity > 0) {
    const bool tooth = p.cavity_position < 0.22 || p.cavity_position > 0.85;
    mix(std::min(1.0, p.cavity * 3), tooth ? 236 : 70, tooth ? 230 : 22, tooth ? 218 : 28);
  }
  const double shade = 1.0 + blotch;
  rgb[0] = static_cast<uint8_t>(std::clamp(r * shade, 0.0, 255.0));
  rgb[1] = static_cast<uint8_t>(std::clamp(g * shade, 0.0, 255.0));
  rgb[2] = static_cast<uint8_t>(std::clamp(b * shade, 0.0, 255.0));
}

DisplacementMap ProceduralHead::GroundTruth(uint32_t index) const {
  DisplacementMap truth;
  (void)Frame(index, &truth);
  return truth;
}

EllipsoidFrame ProceduralHead::Frame(uint32_t index) const { return Frame(index, nullptr); }

EllipsoidFrame ProceduralHead::Frame(uint32_t index, DisplacementMap* ground_truth) const {
  const MapGeometry& geometry = options_.map;
  const double opening = MouthOpening(index);
  // The map ellipsoid follows the head exactly, so rays expressed in the head frame are
  // the frame-0 rays: D(i, j) is the head's radius along them.
  DisplacementMap map(geometry.width, geometry.height);
  for (int j = 0; j < geometry.height; ++j) {
    const double phi = geometry.Phi(j);
    for (int i = 0; i < geometry.width; ++i) {
      const double radius = SurfaceRadius(base_ellipsoid_.Ray(geometry.Theta(i), phi), opening);
      if (radius > 0) {
        map.distance_mm[map.Index(i, j)] = radius;
        map.mask[map.Index(i, j)] = 1;
      }
    }
  }
  // Texture over the same angular domain at its own resolution.
  MapGeometry texture_geometry = geometry;
  texture_geometry.width = options_.texture_width;
  texture_geometry.height = options_.texture_height;
  TextureMap texture(options_.texture_width, options_.texture_height);
  for (int y = 0; y < texture.height; ++y) {
    const double phi = texture_geometry.Phi(y);
    for (int x = 0; x < texture.width; ++x)
      SurfaceColour(base_ellipsoid_.Ray(texture_geometry.Theta(x), phi), opening, texture.At(x, y));
  }

  EllipsoidFrame frame;
  frame.displacement = DisplacementQuantiser(options_.range_mm).Pack(map);
  frame.texture = std::move(texture);
  frame.pose = HeadPose(index);
  frame.ellipsoid = base_ellipsoid_.Transformed(frame.pose.ToIsometry());
  frame.timestamp_us = static_cast<int64_t>(std::llround(index * 1e6 / options_.frame_rate));
  frame.index = index;
  if (ground_truth) *ground_truth = std::move(map);
  return frame;
}

}  // namespace facecast
