// Preview renderer: a single-threaded software rasteriser with a z-buffer, perspective-correct
// bilinear texturing and two-sided Lambert shading from a light near the camera. It needs no
// GPU or OpenGL and gives byte-identical images for equal input.
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <vector>

#include "facecast/codec/mesh.h"

namespace facecast {
namespace {

constexpr int kMaxRenderSide = 16384;  // larger requests get an empty image
constexpr double kVerticalFovDeg = 25.0;
constexpr double kNearMm = 1.0;        // triangles with a vertex nearer are dropped
constexpr double kMaxPitchDeg = 89.0;  // keeps the camera's up vector defined
constexpr double kDefaultDistanceMm = 700.0;
constexpr uint8_t kBackground = 64;
constexpr double kAmbient = 0.2;
constexpr std::array<double, 3> kUntexturedAlbedo = {200.0, 200.0, 200.0};

constexpr double kPi = 3.14159265358979323846;

using Vec3 = std::array<double, 3>;

Vec3 Sub(const Vec3& a, const Vec3& b) { return {a[0] - b[0], a[1] - b[1], a[2] - b[2]}; }
double Dot(const Vec3& a, const Vec3& b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
Vec3 Cross(const Vec3& a, const Vec3& b) {
  return {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
}
Vec3 Normalised(const Vec3& a) {
  const double n = std::sqrt(Dot(a, a));
  if (!(n > 0)) return {0, 0, 0};
  return {a[0] / n, a[1] / n, a[2] / n};
}
Vec3 ToVec3(const std::array<float, 3>& p) { return {p[0], p[1], p[2]}; }

// A vertex after projection: pixel coordinates (pixel centres at +0.5), 1/depth and the
// texture coordinates divided by depth for perspective-correct interpolation.
struct ProjectedVertex {
  double x = 0, y = 0;
  double inv_z = 0;
  double u_over_z = 0, v_over_z = 0;
  bool valid = false;
};

// Bilinear lookup with clamp-to-edge; (u, v) in [0, 1], v = 0 at the top row.
void SampleBilinear(const TextureMap& texture, double u, double v, double out[3]) {
  if (!std::isfinite(u)) u = 0;
  if (!std::isfinite(v)) v = 0;
  const int w = texture.width;
  const int h = texture.height;
  const double x = std::clamp(u * w - 0.5, 0.0, static_cast<double>(w - 1));
  const double y = std::clamp(v * h - 0.5, 0.0, static_cast<double>(h - 1));
  const int x0 = static_cast<int>(x);
  const int y0 = static_cast<int>(y);
  const int x1 = std::min(x0 + 1, w - 1);
  const int y1 = std::min(y0 + 1, h - 1);
  const double fx = x - x0;
  const double fy = y - y0;
  const uint8_t* p00 = texture.At(x0, y0);
  const uint8_t* p10 = texture.At(x1, y0);
  const uint8_t* p01 = texture.At(x0, y1);
  const uint8_t* p11 = texture.At(x1, y1);
  for (int c = 0; c < 3; ++c) {
    const double top = p00[c] + (p10[c] - p00[c]) * fx;
    const double bottom = p01[c] + (p11[c] - p01[c]) * fx;
    out[c] = top + (bottom - top) * fy;
  }
}

uint8_t ToByte(double value) { return static_cast<uint8_t>(std::clamp(value + 0.5, 0.0, 255.0)); }

}  // namespace

ImageRgb8 RenderMesh(const Mesh& mesh, const RenderView& view, int width, int height) {
  if (width <= 0 || height <= 0 || width > kMaxRenderSide || height > kMaxRenderSide)
    return ImageRgb8();
  ImageRgb8 image(width, height);
  std::fill(image.pixels.begin(), image.pixels.end(), kBackground);

  // The target: centre of the bounding box of the finite positions.
  Vec3 lo = {HUGE_VAL, HUGE_VAL, HUGE_VAL};
  Vec3 hi = {-HUGE_VAL, -HUGE_VAL, -HUGE_VAL};
  bool any = false;
  for (const auto& p : mesh.positions) {
    if (!std::isfinite(p[0]) || !std::isfinite(p[1]) || !std::isfinite(p[2])) continue;
    any = true;
    for (int c = 0; c < 3; ++c) {
      lo[c] = std::min(lo[c], static_cast<double>(p[c]));
      hi[c] = std::max(hi[c], static_cast<double>(p[c]));
    }
  }
  if (!any || mesh.faces.empty()) return image;
  const Vec3 target = {(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, (lo[2] + hi[2]) / 2};

  // The camera: on the sphere of radius distance around the target, looking at it.
  const double yaw = (std::isfinite(view.yaw_deg) ? view.yaw_deg : 0.0) * kPi / 180.0;
  const double pitch = std::clamp(std::isfinite(view.pitch_deg) ? view.pitch_deg : 0.0,
                                  -kMaxPitchDeg, kMaxPitchDeg) *
                       kPi / 180.0;
  const double distance = (std::isfinite(view.distance_mm) && view.distance_mm > 0)
                              ? view.distance_mm
                              : kDefaultDistanceMm;
  const Vec3 to_camera = {std::sin(yaw) * std::cos(pitch), std::sin(pitch),
                          std::cos(yaw) * std::cos(pitch)};
  const Vec3 eye = {target[0] + distance * to_camera[0], target[1] + distance * to_camera[1],
                    target[2] + distance * to_camera[2]};
  const Vec3 forward = {-to_camera[0], -to_camera[1], -to_camera[2]};
  const Vec3 right = Normalised(Cross(forward, {0, 1, 0}));
  const Vec3 up = Cross(right, forward);
  // A headlight slightly above the camera, so that shapes facing the viewer still show relief.
  const Vec3 light = Normalised(
      {to_camera[0] + 0.3 * up[0], to_camera[1] + 0.3 * up[1], to_camera[2] + 0.3 * up[2]});

  const double focal = (height / 2.0) / std::tan(kVerticalFovDeg / 2.0 * kPi / 180.0);
  const double cx = width / 2.0;
  const double cy = height / 2.0;

  const bool textured = !mesh.texture.empty() && mesh.uvs.size() == mesh.positions.size() &&
                        mesh.texture.pixels.size() ==
                            static_cast<size_t>(mesh.texture.width) * mesh.texture.height * 3;

  std::vector<ProjectedVertex> projected(mesh.positions.size());
  for (size_t k = 0; k < mesh.positions.size(); ++k) {
    const auto& p = mesh.positions[k];
    if (!std::isfinite(p[0]) || !std::isfinite(p[1]) || !std::isfinite(p[2])) continue;
    const Vec3 rel = Sub(ToVec3(p), eye);
    const double zc = Dot(rel, forward);
    if (!(zc >= kNearMm)) continue;
    ProjectedVertex& v = projected[k];
    v.inv_z = 1.0 / zc;
    v.x = cx + focal * Dot(rel, right) * v.inv_z;
    v.y = cy - focal * Dot(rel, up) * v.inv_z;
    if (textured) {
      v.u_over_z = mesh.uvs[k][0] * v.inv_z;
      v.v_over_z = mesh.uvs[k][1] * v.inv_z;
    }
    v.valid = true;
  }

  // Closer points have larger 1/z; 0 is "nothing drawn yet".
  std::vector<double> depth(static_cast<size_t>(width) * height, 0.0);
  const size_t num_vertices = mesh.positions.size();
  for (const auto& face : mesh.faces) {
    if (face[0] >= num_vertices || face[1] >= num_vertices || face[2] >= num_vertices) continue;
    const ProjectedVertex& a = projected[face[0]];
    const ProjectedVertex& b = projected[face[1]];
    const ProjectedVertex& c = projected[face[2]];
    if (!a.valid || !b.valid || !c.valid) continue;

    // Pixel rows and columns whose centres can lie inside the triangle.
    const double min_x = std::min({a.x, b.x, c.x});
    const double max_x = std::max({a.x, b.x, c.x});
    const double min_y = std::min({a.y, b.y, c.y});
    const double max_y = std::max({a.y, b.y, c.y});
    if (max_x < 0 || max_y < 0 || min_x > width || min_y > height) continue;
    // Clamped in double first: a huge triangle must not overflow the conversion to int.
    const int x_begin = static_cast<int>(std::max(0.0, std::ceil(min_x - 0.5)));
    const int x_end = static_cast<int>(std::min(width - 1.0, std::floor(max_x - 0.5)));
    const int y_begin = static_cast<int>(std::max(0.0, std::ceil(min_y - 0.5)));
    const int y_end = static_cast<int>(std::min(height - 1.0, std::floor(max_y - 0.5)));
    if (x_begin > x_end || y_begin > y_end) continue;

    const double area = (b.x - a.x) * (c.y - a.y) - (b.y - a.y) * (c.x - a.x);
    if (!(std::abs(area) > 1e-12)) continue;
    const double inv_area = 1.0 / area;  // its sign makes both windings inside-positive

    double shade = -1;  // computed when the triangle first wins a pixel
    for (int y = y_begin; y <= y_end; ++y) {
      const double py = y + 0.5;
      for (int x = x_begin; x <= x_end; ++x) {
        const double px = x + 0.5;
        const double w0 = ((c.x - b.x) * (py - b.y) - (c.y - b.y) * (px - b.x)) * inv_area;
        const double w1 = ((a.x - c.x) * (py - c.y) - (a.y - c.y) * (px - c.x)) * inv_area;
        const double w2 = 1.0 - w0 - w1;
        if (w0 < 0 || w1 < 0 || w2 < 0) continue;
        const double inv_z = w0 * a.inv_z + w1 * b.inv_z + w2 * c.inv_z;
        double& stored = depth[static_cast<size_t>(y) * width + x];
        if (!(inv_z > stored)) continue;
        stored = inv_z;

        if (shade < 0) {
          const Vec3 pa = ToVec3(mesh.positions[face[0]]);
          const Vec3 normal = Normalised(Cross(Sub(ToVec3(mesh.positions[face[1]]), pa),
                                               Sub(ToVec3(mesh.positions[face[2]]), pa)));
          shade = kAmbient + (1.0 - kAmbient) * std::abs(Dot(normal, light));
        }
        double albedo[3] = {kUntexturedAlbedo[0], kUntexturedAlbedo[1], kUntexturedAlbedo[2]};
        if (textured) {
          const double u = (w0 * a.u_over_z + w1 * b.u_over_z + w2 * c.u_over_z) / inv_z;
          const double v = (w0 * a.v_over_z + w1 * b.v_over_z + w2 * c.v_over_z) / inv_z;
          SampleBilinear(mesh.texture, u, v, albedo);
        }
        uint8_t* out = image.At(x, y);
        out[0] = ToByte(albedo[0] * shade);
        out[1] = ToByte(albedo[1] * shade);
        out[2] = ToByte(albedo[2] * shade);
      }
    }
  }
  return image;
}

}  // namespace facecast
