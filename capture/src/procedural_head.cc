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
constexpr double kMouthLatitude = -0.435;  // rad, the seam between the lips
constexpr double kMaxMouthGap = 0.13;      // rad of latitude the jaw drops when fully open
constexpr double kNeckLatitude = -1.15;    // below this nothing is measured
constexpr double kEarLongitude = 1.40;     // beyond this (behind the ears) nothing is measured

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

// Where a head-frame direction lands on the closed-mouth face, given the mouth shape.
struct FacePoint {
  double lon = 0, lat = 0;     // closed-mouth coordinates to evaluate features at
  double lip_lon = 0;          // longitude scaled by the mouth width (lips, opening)
  double cavity = 0;           // 0 outside the open mouth, up to 1 deep inside it
  double cavity_position = 0;  // 0 at the upper lip edge .. 1 at the lower lip edge
  bool measurable = true;
};

// Mouth width relative to the relaxed mouth: spreading widens, rounding narrows.
double MouthWidth(const MouthShape& m) { return 1.0 + 0.3 * m.spreading - 0.4 * m.rounding; }

FacePoint Locate(const Eigen::Vector3d& d, const MouthShape& mouth) {
  FacePoint p;
  const double lon = std::atan2(d.x(), d.z());
  const double lat = std::asin(std::clamp(d.y(), -1.0, 1.0));
  p.lon = lon;
  p.lat = lat;
  p.lip_lon = lon / MouthWidth(mouth);
  p.measurable = lat > kNeckLatitude && std::abs(lon) < kEarLongitude;
  const double opening = mouth.Gap();
  if (opening <= 0 || lat >= kMouthLatitude) return p;
  // The jaw drops the lower face by `shift` of latitude, most between the mouth corners,
  // fading towards the sides and the neck.
  const double jaw_weight = std::exp(-std::pow(lon / 0.55, 2));
  const double fade = SmoothStep(-1.3, -0.9, lat);
  const double shift = kMaxMouthGap * opening * jaw_weight * fade;
  if (lat >= kMouthLatitude - shift) {
    p.lat = kMouthLatitude;
    p.cavity_position = (kMouthLatitude - lat) / std::max(shift, 1e-9);
    p.cavity = std::sin(kPi * p.cavity_position) * std::exp(-std::pow(p.lip_lon / 0.16, 2));
  } else {
    p.lat = lat + shift;
  }
  return p;
}

// Inside the opening: 1 on the teeth bands (upper edge, lower edge), widened by `teeth`.
bool OnTooth(const FacePoint& p, const MouthShape& m) {
  if (m.teeth > 0)
    return p.cavity_position < 0.22 + 0.3 * m.teeth || p.cavity_position > 0.85 - 0.25 * m.teeth;
  return p.cavity_position < 0.22 || p.cavity_position > 0.85;
}
// Inside the opening: the tongue tip, between the teeth bands near the middle.
bool OnTongue(const FacePoint& p, const MouthShape& m) {
  return m.tongue > 0 && !OnTooth(p, m) && std::abs(p.lip_lon) < 0.05 + 0.07 * m.tongue &&
         p.cavity_position > 0.25;
}

}  // namespace

MouthShape VisemeMouthShape(Viseme viseme) {
  //                jaw   round spread protr close teeth tongue tuck
  static constexpr double kShapes[kVisemeCount][8] = {
      {0.00, 0.00, 0.00, 0.00, 0.00, 0.00, 0.00, 0.00},  // 0 sil: closed, relaxed
      {0.00, 0.00, 0.15, 0.00, 1.00, 0.00, 0.00, 0.00},  // 1 p,b,m: lips pressed
      {0.15, 0.00, 0.20, 0.00, 0.00, 1.00, 0.00, 1.00},  // 2 f,v: lip under upper teeth
      {0.25, 0.00, 0.10, 0.00, 0.00, 0.50, 1.00, 0.00},  // 3 th,dh: tongue between teeth
      {0.22, 0.00, 0.25, 0.00, 0.00, 0.90, 0.50, 0.00},  // 4 t,d
      {0.45, 0.00, 0.05, 0.00, 0.00, 0.20, 0.00, 0.00},  // 5 k,g
      {0.22, 0.55, 0.00, 1.00, 0.00, 0.90, 0.00, 0.00},  // 6 ch,jh,sh: protruded
      {0.12, 0.00, 0.75, 0.00, 0.00, 1.00, 0.00, 0.00},  // 7 s,z: spread, teeth together
      {0.35, 0.00, 0.20, 0.00, 0.00, 0.30, 1.00, 0.00},  // 8 n,l
      {0.25, 0.45, 0.00, 0.45, 0.00, 0.30, 0.00, 0.00},  // 9 r
      {1.00, 0.00, 0.25, 0.00, 0.00, 0.35, 0.00, 0.00},  // 10 aa,ae,ah: wide open jaw
      {0.60, 0.00, 0.50, 0.00, 0.00, 0.50, 0.00, 0.00},  // 11 eh,ax
      {0.30, 0.00, 1.00, 0.00, 0.00, 0.70, 0.00, 0.00},  // 12 ih,iy: spread
      {0.35, 0.85, 0.00, 0.75, 0.00, 0.00, 0.00, 0.00},  // 13 aw,uh,uw: rounded
      {0.40, 0.30, 0.00, 0.30, 0.00, 0.20, 0.40, 0.00},  // 14 er
      {0.10, 1.00, 0.00, 1.00, 0.00, 0.00, 0.00, 0.00},  // 15 w: tightly rounded
      {0.70, 0.70, 0.00, 0.50, 0.00, 0.10, 0.00, 0.00},  // 16 oh,ow,oy: round, open
  };
  const auto index = static_cast<size_t>(viseme);
  const double* v = kShapes[index < kVisemeCount ? index : 0];
  MouthShape m;
  m.jaw = v[0];
  m.rounding = v[1];
  m.spreading = v[2];
  m.protrusion = v[3];
  m.closure = v[4];
  m.teeth = v[5];
  m.tongue = v[6];
  m.lip_tuck = v[7];
  return m;
}

MouthShape CoarticulatedMouthShape(const VisemeTimeline& timeline, double t_s) {
  // Dominance of viseme i at time t; the rest mouth (viseme 0) before and after the
  // timeline is a pseudo-viseme centred 0.2 s outside it.
  constexpr int kParameters = 8;
  double sum[kParameters] = {}, weight[kParameters] = {};
  auto accumulate = [&](Viseme viseme, double middle, double duration) {
    const double tau = 0.03 + 0.3 * std::max(duration, 0.0);
    const double x = (t_s - middle) / tau;
    if (x * x > 60) return;  // negligible
    const double base = std::exp(-x * x);
    const MouthShape target = VisemeMouthShape(viseme);
    const double values[kParameters] = {target.jaw,        target.rounding, target.spreading,
                                        target.protrusion, target.closure,  target.teeth,
                                        target.tongue,     target.lip_tuck};
    for (int k = 0; k < kParameters; ++k) {
      // Lip closure (p, b, m) and the lip tuck (f, v) dominate the lip parameters.
      double alpha = 1.0;
      if (viseme == Viseme::kPBM && (k == 0 || k == 4)) alpha = 8.0;
      if (viseme == Viseme::kFV && (k == 0 || k == 5 || k == 7)) alpha = 8.0;
      sum[k] += alpha * base * values[k];
      weight[k] += alpha * base;
    }
  };
  if (!timeline.empty()) {
    accumulate(Viseme::kSilence, timeline.front().start_s - 0.2, 0.3);
    accumulate(Viseme::kSilence, timeline.back().end_s + 0.2, 0.3);
  }
  for (const TimedViseme& v : timeline) accumulate(v.viseme, v.Middle(), v.end_s - v.start_s);
  double out[kParameters];
  for (int k = 0; k < kParameters; ++k) out[k] = weight[k] > 1e-12 ? sum[k] / weight[k] : 0.0;
  MouthShape m;
  m.jaw = out[0];
  m.rounding = out[1];
  m.spreading = out[2];
  m.protrusion = out[3];
  m.closure = out[4];
  m.teeth = out[5];
  m.tongue = out[6];
  m.lip_tuck = out[7];
  return m;
}

Status ProceduralHeadOptions::Validate() const {
  FACECAST_RETURN_IF_ERROR(map.Validate());
  FACECAST_RETURN_IF_ERROR(DisplacementQuantiser(range_mm).Validate());
  if (texture_width < 2 || texture_height < 2 || texture_width > MapGeometry::kMaxDimension ||
      texture_height > MapGeometry::kMaxDimension)
    return InvalidArgument("texture size outside 2.." + std::to_string(MapGeometry::kMaxDimension));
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
  double previous_end = 0;
  for (const TimedViseme& v : visemes) {
    if (static_cast<int>(v.viseme) >= kVisemeCount)
      return InvalidArgument("viseme id outside 0..16");
    if (!(std::isfinite(v.start_s) && std::isfinite(v.end_s) && v.start_s >= 0 &&
          v.end_s > v.start_s && v.end_s < 1e5))
      return InvalidArgument("viseme times must be finite, non-negative and increasing");
    if (v.start_s < previous_end - 1e-6)
      return InvalidArgument("viseme timeline is not sorted or overlaps");
    previous_end = v.end_s;
  }
  return Status::Ok();
}

ProceduralHead::ProceduralHead(const ProceduralHeadOptions& options) : options_(options) {
  base_ellipsoid_ = Ellipsoid::AxisAligned(Eigen::Vector3d::Zero(), 100.0, options.map.alpha);
  for (int k = 0; k < 4; ++k) phase_[k] = (Hash(k, 17, options.seed) % 6283) / 1000.0;
}

double ProceduralHead::MouthOpening(uint32_t index) const {
  if (!options_.visemes.empty()) return Mouth(index).Gap();
  const double t = index / options_.frame_rate;
  const double cycles = t * options_.syllable_rate_hz;
  const double syllable = std::floor(cycles);
  // Each syllable opens by its own amount; the mouth is closed at t = 0.
  const double amplitude =
      0.45 + 0.55 * (Hash(static_cast<int32_t>(syllable), 3, options_.seed) % 1000) / 999.0;
  const double s = std::sin(kPi * (cycles - syllable));
  return amplitude * s * s;
}

MouthShape ProceduralHead::Mouth(uint32_t index) const {
  if (!options_.visemes.empty())
    return CoarticulatedMouthShape(options_.visemes, index / options_.frame_rate);
  MouthShape mouth;
  mouth.jaw = MouthOpening(index);
  return mouth;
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
  pose.rotation = Eigen::Vector3d(0.5 * r * wave(0.31, phase_[1]),   // pitch (nod)
                                  r * wave(0.23, phase_[0]),         // yaw (turn)
                                  0.3 * r * wave(0.17, phase_[2]));  // roll
  pose.translation_mm = Eigen::Vector3d(m * wave(0.13, phase_[3]), 0.5 * m * wave(0.21, phase_[0]),
                                        0.5 * m * wave(0.11, phase_[2]));
  return pose;
}

Ellipsoid ProceduralHead::FrameEllipsoid(uint32_t index) const {
  return base_ellipsoid_.Transformed(HeadPose(index).ToIsometry());
}

double ProceduralHead::SurfaceRadius(const Eigen::Vector3d& d, double opening) const {
  MouthShape mouth;
  mouth.jaw = opening;
  return SurfaceRadius(d, mouth);
}

double ProceduralHead::SurfaceRadius(const Eigen::Vector3d& d, const MouthShape& m) const {
  const FacePoint p = Locate(d, m);
  if (!p.measurable) return -1.0;
  // The base skull, evaluated along the actual direction (it does not move with the jaw).
  const double base = 1.0 / std::sqrt(std::pow(d.x() / kSkullX, 2) + std::pow(d.y() / kSkullY, 2) +
                                      std::pow(d.z() / kSkullZ, 2));
  const double lon = p.lon, lat = p.lat, lip_lon = p.lip_lon;
  // Pressed lips are thinner; a tucked lower lip is drawn up and back.
  const double lip_gain = 6.5 * (1.0 - 0.35 * m.closure);
  const double lower_lip_lat = -0.475 + 0.03 * m.lip_tuck;
  double features = 0;
  features += 17.0 * Bump(lon, lat, 0.0, -0.10, 0.09, 0.22);                   // nasal ridge
  features += 9.0 * Bump(lon, lat, 0.0, -0.24, 0.085, 0.075);                  // nose tip
  features += 4.0 * MirroredBump(lon, lat, 0.12, -0.29, 0.06, 0.05);           // alae
  features -= 11.0 * MirroredBump(lon, lat, 0.33, 0.10, 0.16, 0.10);           // eye sockets
  features += 7.0 * MirroredBump(lon, lat, 0.33, 0.09, 0.085, 0.055);          // eyeballs
  features += 5.0 * MirroredBump(lon, lat, 0.30, 0.27, 0.25, 0.06);            // brow ridges
  features += 6.0 * MirroredBump(lon, lat, 0.55, -0.22, 0.20, 0.20);           // cheeks
  features += lip_gain * Bump(lip_lon, lat, 0.0, -0.405, 0.21, 0.035);         // upper lip
  features += lip_gain * Bump(lip_lon, lat, 0.0, lower_lip_lat, 0.19, 0.045);  // lower lip
  features += 8.0 * Bump(lon, lat, 0.0, -0.76, 0.20, 0.12);                    // chin
  features += 9.0 * MirroredBump(lon, lat, 1.38, 0.0, 0.05, 0.18);             // ears
  features -= 22.0 * SmoothStep(-0.95, -1.25, lat) * std::exp(-std::pow(lon / 0.8, 2));  // neck
  // Viseme articulation beyond the jaw (zero for the default head).
  if (m.protrusion > 0) features += 5.0 * m.protrusion * Bump(lip_lon, lat, 0.0, -0.44, 0.24, 0.07);
  if (m.spreading > 0)  // stretched lips lie flatter against the teeth
    features -= 1.5 * m.spreading * Bump(lip_lon, lat, 0.0, -0.44, 0.22, 0.05);
  if (m.closure > 0)  // pressed lips roll in and bulge the skin around them
    features +=
        1.2 * m.closure *
        (Bump(lip_lon, lat, 0.0, -0.53, 0.22, 0.04) - Bump(lip_lon, lat, 0.0, -0.44, 0.18, 0.025));
  if (m.lip_tuck > 0)
    features -= 3.0 * m.lip_tuck * Bump(lip_lon, lat, 0.0, lower_lip_lat, 0.19, 0.04);
  // Fine skin relief (pores, wrinkles), a few tenths of a millimetre.
  features += 0.25 * ValueNoise(lon * 90, lat * 90, options_.seed) +
              0.15 * ValueNoise(lon * 220, lat * 220, options_.seed + 1);
  if (p.cavity > 0 && (m.teeth > 0 || m.tongue > 0)) {
    // Teeth and tongue sit a few mm behind the lips instead of the dark interior.
    const double depth = OnTooth(p, m) ? 7.0 : OnTongue(p, m) ? 10.0 : 24.0;
    return base + features - depth * p.cavity;
  }
  return base + features - 24.0 * p.cavity;
}

void ProceduralHead::SurfaceColour(const Eigen::Vector3d& d, double opening, uint8_t rgb[3]) const {
  MouthShape mouth;
  mouth.jaw = opening;
  SurfaceColour(d, mouth, rgb);
}

void ProceduralHead::SurfaceColour(const Eigen::Vector3d& d, const MouthShape& m,
                                   uint8_t rgb[3]) const {
  const FacePoint p = Locate(d, m);
  const double lip_lon = p.lip_lon;
  const double lower_lip_lat = -0.475 + 0.03 * m.lip_tuck;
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
  mix(0.5 * MirroredBump(lon, lat, 0.5, -0.25, 0.15, 0.12), 226, 130, 120);  // rosy cheeks
  mix(1.6 * (1.0 - 0.4 * m.closure) *
          (Bump(lip_lon, lat, 0.0, -0.405, 0.19, 0.03) +
           Bump(lip_lon, lat, 0.0, lower_lip_lat, 0.17, 0.04)),
      176, 76, 78);                                                         // lips
  mix(1.8 * MirroredBump(lon, lat, 0.30, 0.285, 0.17, 0.028), 70, 48, 36);  // eyebrows
  mix(SmoothStep(0.62, 0.78, lat + 0.08 * std::abs(lon)), 64, 44, 30);      // hair
  const double eye = MirroredBump(lon, lat, 0.33, 0.09, 0.075, 0.032);
  if (eye > 0.45) {
    mix(1.0, 238, 236, 232);
    const double iris = MirroredBump(lon, lat, 0.33, 0.09, 0.028, 0.026);
    if (iris > 0.4) mix(1.0, 82, 60, 40);
    if (iris > 0.8) mix(1.0, 15, 12, 12);
  }
  if (p.cavity > 0) {
    const bool tooth = OnTooth(p, m);
    if (OnTongue(p, m))
      mix(std::min(1.0, p.cavity * 3), 196, 92, 104);
    else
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
  return FrameWithMouth(index, Mouth(index), ground_truth);
}

EllipsoidFrame ProceduralHead::FrameWithMouth(uint32_t index, const MouthShape& mouth,
                                              DisplacementMap* ground_truth) const {
  const MapGeometry& geometry = options_.map;
  // The map ellipsoid follows the head exactly, so rays expressed in the head frame are
  // the frame-0 rays: D(i, j) is the head's radius along them.
  DisplacementMap map(geometry.width, geometry.height);
  for (int j = 0; j < geometry.height; ++j) {
    const double phi = geometry.Phi(j);
    for (int i = 0; i < geometry.width; ++i) {
      const double radius = SurfaceRadius(base_ellipsoid_.Ray(geometry.Theta(i), phi), mouth);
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
      SurfaceColour(base_ellipsoid_.Ray(texture_geometry.Theta(x), phi), mouth, texture.At(x, y));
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

std::vector<uint8_t> ProceduralHead::MouthRegion(const MapGeometry& geometry, int width,
                                                 int height) {
  MapGeometry grid = geometry;
  grid.width = width;
  grid.height = height;
  const Ellipsoid ellipsoid =
      Ellipsoid::AxisAligned(Eigen::Vector3d::Zero(), 100.0, geometry.alpha);
  std::vector<uint8_t> region(static_cast<size_t>(width) * height, 0);
  for (int j = 0; j < height; ++j) {
    for (int i = 0; i < width; ++i) {
      const Eigen::Vector3d d = ellipsoid.Ray(grid.Theta(i), grid.Phi(j));
      const double lon = std::atan2(d.x(), d.z());
      const double lat = std::asin(std::clamp(d.y(), -1.0, 1.0));
      region[static_cast<size_t>(j) * width + i] =
          std::abs(lon) < 0.45 && lat > -0.68 && lat < -0.28;
    }
  }
  return region;
}

}  // namespace facecast
