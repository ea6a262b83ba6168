#include "facecast/capture/reconstruction/rig.h"

#include <algorithm>
#include <cmath>
#include <random>
#include <string>

#include "parallel.h"
#include "raycaster.h"

namespace facecast {
namespace {

constexpr double kPi = 3.14159265358979323846;

void GaussianBlur(std::vector<float>* image, int width, int height, double sigma) {
  if (!(sigma > 0.05)) return;
  const int radius = std::max(1, static_cast<int>(std::ceil(3 * sigma)));
  std::vector<float> kernel(2 * radius + 1);
  float sum = 0;
  for (int k = -radius; k <= radius; ++k)
    sum += kernel[k + radius] = static_cast<float>(std::exp(-0.5 * k * k / (sigma * sigma)));
  for (float& k : kernel) k /= sum;
  std::vector<float> tmp(image->size());
  const std::vector<float>& in = *image;
  for (int y = 0; y < height; ++y)
    for (int x = 0; x < width; ++x) {
      float acc = 0;
      for (int k = -radius; k <= radius; ++k)
        acc += kernel[k + radius] *
               in[static_cast<size_t>(y) * width + std::clamp(x + k, 0, width - 1)];
      tmp[static_cast<size_t>(y) * width + x] = acc;
    }
  for (int y = 0; y < height; ++y)
    for (int x = 0; x < width; ++x) {
      float acc = 0;
      for (int k = -radius; k <= radius; ++k)
        acc += kernel[k + radius] *
               tmp[static_cast<size_t>(std::clamp(y + k, 0, height - 1)) * width + x];
      (*image)[static_cast<size_t>(y) * width + x] = acc;
    }
}

GrayImage Quantise(const std::vector<float>& image, int width, int height, double noise_sigma,
                   uint32_t seed) {
  GrayImage out(width, height);
  std::mt19937 rng(seed);
  std::normal_distribution<float> noise(0.0f, static_cast<float>(noise_sigma));
  for (size_t k = 0; k < image.size(); ++k) {
    const float v = image[k] + (noise_sigma > 0 ? noise(rng) : 0.0f);
    out.pixels[k] = static_cast<uint8_t>(std::clamp(std::lround(v), 0L, 255L));
  }
  return out;
}

std::vector<Eigen::Vector3f> VertexNormals(const TriangleMesh& mesh) {
  std::vector<Eigen::Vector3f> normals(mesh.vertices.size(), Eigen::Vector3f::Zero());
  for (const auto& f : mesh.faces) {
    const Eigen::Vector3f n = (mesh.vertices[f[1]] - mesh.vertices[f[0]])
                                  .cross(mesh.vertices[f[2]] - mesh.vertices[f[0]]);
    for (uint32_t v : f) normals[v] += n;
  }
  for (auto& n : normals) {
    const float len = n.norm();
    if (len > 0) n /= len;
  }
  return normals;
}

}  // namespace

Eigen::Matrix<double, 3, 4> CameraModel::Projection() const {
  Eigen::Matrix<double, 3, 4> rt;
  rt.leftCols<3>() = R;
  rt.col(3) = t;
  return K * rt;
}

bool CameraModel::Project(const Eigen::Vector3d& world, Eigen::Vector2d* pixel,
                          double* depth) const {
  const Eigen::Vector3d c = R * world + t;
  if (c.z() <= 1e-9) return false;
  const Eigen::Vector3d p = K * c;
  *pixel = p.head<2>() / p.z();
  if (depth) *depth = c.z();
  return true;
}

Eigen::Vector3d CameraModel::RayDirection(double u, double v) const {
  return (R.transpose() * (K.inverse() * Eigen::Vector3d(u, v, 1.0))).normalized();
}

CameraModel CameraModel::LookAt(const Eigen::Vector3d& centre, const Eigen::Vector3d& target,
                                const Eigen::Vector3d& up, int width, int height, double focal) {
  CameraModel camera;
  camera.width = width;
  camera.height = height;
  const Eigen::Vector3d z = (target - centre).normalized();
  const Eigen::Vector3d x = z.cross(up).normalized();
  const Eigen::Vector3d y = z.cross(x);
  camera.R.row(0) = x;
  camera.R.row(1) = y;
  camera.R.row(2) = z;
  camera.t = -camera.R * centre;
  camera.K << focal, 0, (width - 1) / 2.0, 0, focal, (height - 1) / 2.0, 0, 0, 1;
  return camera;
}

Status SlideOptions::Validate() const {
  if (width < 1 || height < 1 || width > 8192 || height > 8192)
    return InvalidArgument("slide size outside 1..8192");
  if (dot_size < 1 || dot_size > 64) return InvalidArgument("slide dot size outside 1..64");
  if (grey_levels < 2 || grey_levels > 256)
    return InvalidArgument("slide grey levels outside 2..256");
  if (seed < 1 || seed > 2147483646u) return InvalidArgument("slide seed outside 1..2^31-2");
  return Status::Ok();
}

uint32_t MinimalStandardNext(uint32_t state) {
  return static_cast<uint32_t>((static_cast<uint64_t>(state) * 16807u) % 2147483647u);
}

std::vector<float> MakeRandomDotSlide(const SlideOptions& options) {
  std::vector<float> slide(static_cast<size_t>(options.width) * options.height, 0.0f);
  const int dots_x = (options.width + options.dot_size - 1) / options.dot_size;
  const int dots_y = (options.height + options.dot_size - 1) / options.dot_size;
  uint32_t state = options.seed;
  for (int dy = 0; dy < dots_y; ++dy)
    for (int dx = 0; dx < dots_x; ++dx) {
      state = MinimalStandardNext(state);
      // Uniform over 1..2^31-2 -> level 0..L-1 -> intensity level / (L - 1).
      const int level =
          static_cast<int>((static_cast<uint64_t>(state - 1) * options.grey_levels) / 2147483646u);
      const float value = static_cast<float>(level) / (options.grey_levels - 1);
      for (int y = dy * options.dot_size; y < std::min(options.height, (dy + 1) * options.dot_size);
           ++y)
        for (int x = dx * options.dot_size;
             x < std::min(options.width, (dx + 1) * options.dot_size); ++x)
          slide[static_cast<size_t>(y) * options.width + x] = value;
    }
  return slide;
}

namespace {

// Draws a line segment of `width` slide px (distance from the centre line <= width / 2).
void DrawSegment(std::vector<float>* slide, int w, int h, double x0, double y0, double x1,
                 double y1, double width) {
  const double half = 0.5 * width;
  const int xa = std::max(0, static_cast<int>(std::floor(std::min(x0, x1) - half - 1)));
  const int xb = std::min(w - 1, static_cast<int>(std::ceil(std::max(x0, x1) + half + 1)));
  const int ya = std::max(0, static_cast<int>(std::floor(std::min(y0, y1) - half - 1)));
  const int yb = std::min(h - 1, static_cast<int>(std::ceil(std::max(y0, y1) + half + 1)));
  const double dx = x1 - x0, dy = y1 - y0, len2 = dx * dx + dy * dy;
  for (int y = ya; y <= yb; ++y)
    for (int x = xa; x <= xb; ++x) {
      double t = len2 > 0 ? ((x - x0) * dx + (y - y0) * dy) / len2 : 0;
      t = std::clamp(t, 0.0, 1.0);
      const double ex = x0 + t * dx - x, ey = y0 + t * dy - y;
      if (ex * ex + ey * ey <= half * half) (*slide)[static_cast<size_t>(y) * w + x] = 1.0f;
    }
}

}  // namespace

std::vector<float> MakeSlide(const SlideOptions& options) {
  if (options.pattern == SlidePattern::kRandomDots) return MakeRandomDotSlide(options);
  const int w = options.width, h = options.height;
  std::vector<float> slide(static_cast<size_t>(w) * h, 0.0f);
  const double width = options.dot_size;
  if (options.pattern == SlidePattern::kLines) {
    // From every corner, lines every 2 deg from 0 to 90 deg into the slide.
    const double corners[4][3] = {
        {0, 0, 0}, {w - 1.0, 0, 90}, {w - 1.0, h - 1.0, 180}, {0, h - 1.0, 270}};
    const double reach = std::hypot(w, h);
    for (const auto& c : corners)
      for (int a = 0; a <= 90; a += 2) {
        const double angle = (c[2] + a) * kPi / 180;
        DrawSegment(&slide, w, h, c[0], c[1], c[0] + reach * std::cos(angle),
                    c[1] + reach * std::sin(angle), width);
      }
    return slide;
  }
  // Spaghetti: random walks with a smoothly turning heading, from the same generator.
  uint32_t state = options.seed;
  auto uniform = [&state] {
    state = MinimalStandardNext(state);
    return (state - 1) / 2147483646.0;
  };
  const int curves = std::max(1, w * h / 1500);
  for (int k = 0; k < curves; ++k) {
    double x = uniform() * w, y = uniform() * h, heading = uniform() * 2 * kPi, turn = 0;
    for (int step = 0; step < 60; ++step) {
      turn = 0.8 * turn + 0.25 * (uniform() - 0.5);
      heading += turn;
      const double nx = x + 3 * std::cos(heading), ny = y + 3 * std::sin(heading);
      DrawSegment(&slide, w, h, x, y, nx, ny, width);
      x = nx;
      y = ny;
    }
  }
  return slide;
}

Status RigOptions::Validate() const {
  if (units < 1 || units > 8) return InvalidArgument("rig units outside 1..8");
  if (!(distance_mm > 100 && distance_mm < 10000))
    return InvalidArgument("rig distance outside 100..10000 mm");
  if (!(baseline_mm > 1 && baseline_mm < 2000))
    return InvalidArgument("rig baseline outside 1..2000 mm");
  if (width < 16 || height < 16 || width > 8192 || height > 8192)
    return InvalidArgument("rig image size outside 16..8192");
  if (!(scale >= 0.05 && scale <= 4)) return InvalidArgument("rig scale outside 0.05..4");
  if (!(focal_mm > 0) || !(sensor_width_mm > 0))
    return InvalidArgument("rig lens must be positive");
  if (supersample < 1 || supersample > 8) return InvalidArgument("rig supersample outside 1..8");
  if (threads < 1 || threads > 256) return InvalidArgument("rig threads outside 1..256");
  if (!(noise_sigma >= 0) || !(blur_sigma_px >= 0))
    return InvalidArgument("rig noise and blur must be >= 0");
  return slide.Validate();
}

RigSimulator::RigSimulator(const RigOptions& options) : options_(options) {}
RigSimulator::~RigSimulator() = default;

Result<std::unique_ptr<RigSimulator>> RigSimulator::Create(const RigOptions& options) {
  FACECAST_RETURN_IF_ERROR(options.Validate());
  std::unique_ptr<RigSimulator> rig(new RigSimulator(options));
  const int w = options.ScaledWidth(), h = options.ScaledHeight();
  const double f = options.FocalPx();
  const Eigen::Vector3d origin = Eigen::Vector3d::Zero(), up = Eigen::Vector3d::UnitY();
  for (int k = 0; k < options.units; ++k) {
    const double angle = (k - (options.units - 1) / 2.0) * options.unit_angle_deg * kPi / 180;
    const Eigen::Vector3d centre =
        options.distance_mm * Eigen::Vector3d(std::sin(angle), 0, std::cos(angle));
    const Eigen::Vector3d forward = -centre.normalized();
    const Eigen::Vector3d right = forward.cross(up).normalized();
    RigUnit unit;
    const Eigen::Vector3d left_c = centre - 0.5 * options.baseline_mm * right;
    const Eigen::Vector3d right_c = centre + 0.5 * options.baseline_mm * right;
    unit.left = CameraModel::LookAt(
        left_c, options.converge ? origin : Eigen::Vector3d(left_c + forward), up, w, h, f);
    unit.right = CameraModel::LookAt(
        right_c, options.converge ? origin : Eigen::Vector3d(right_c + forward), up, w, h, f);
    unit.colour = CameraModel::LookAt(centre + options.colour_offset_mm * up, origin, up, w, h, f);
    const double fp = options.slide.width * options.distance_mm / options.projector_width_mm;
    unit.projector = CameraModel::LookAt(centre + options.projector_offset_mm * up, origin, up,
                                         options.slide.width, options.slide.height, fp);
    rig->units_.push_back(unit);
  }
  rig->slide_ = MakeSlide(options.slide);
  return rig;
}

Result<FloatImage> RigSimulator::RenderDepth(const TriangleMesh& mesh,
                                             const CameraModel& camera) const {
  Result<std::unique_ptr<RayCaster>> caster = RayCaster::Create(mesh);
  if (!caster.ok()) return caster.status();
  FloatImage depth(camera.width, camera.height);
  const Eigen::Vector3f origin = camera.Centre().cast<float>();
  const Eigen::Vector3d axis = camera.R.row(2).transpose();
  parallel::ParallelFor(camera.height, options_.threads, [&](int y) {
    for (int x = 0; x < camera.width; ++x) {
      const Eigen::Vector3d d = camera.RayDirection(x, y);
      RayHit hit;
      if ((*caster)->Intersect(origin, d.cast<float>(), 1.0f, 1e5f, &hit))
        depth.At(x, y) = static_cast<float>(hit.t * d.dot(axis));
    }
  });
  return depth;
}

Result<RigFrame> RigSimulator::Render(const TriangleMesh& mesh, int only_unit) const {
  if (only_unit >= static_cast<int>(units_.size()))
    return InvalidArgument("render: unit " + std::to_string(only_unit) + " of a " +
                           std::to_string(units_.size()) + "-unit rig");
  Result<std::unique_ptr<RayCaster>> caster_result = RayCaster::Create(mesh);
  if (!caster_result.ok()) return caster_result.status();
  const RayCaster& caster = **caster_result;
  const std::vector<Eigen::Vector3f> normals = VertexNormals(mesh);
  const int ss = options_.supersample;
  const float ambient = static_cast<float>(options_.ir_ambient);
  const float d0 = static_cast<float>(options_.distance_mm);
  RigFrame frame;
  frame.units.resize(units_.size());

  // Shades one IR sample: returns irradiance times albedo (1 = white dot at 700 mm, normal).
  auto shade_ir = [&](const Eigen::Vector3f& x, const Eigen::Vector3f& n) {
    float e = ambient;
    for (const RigUnit& unit : units_) {
      Eigen::Vector2d s;
      double depth;
      if (!unit.projector.Project(x.cast<double>(), &s, &depth)) continue;
      const int sx = static_cast<int>(std::floor(s.x() + 0.5)),
                sy = static_cast<int>(std::floor(s.y() + 0.5));
      if (sx < 0 || sy < 0 || sx >= options_.slide.width || sy >= options_.slide.height) continue;
      const float value = slide_[static_cast<size_t>(sy) * options_.slide.width + sx];
      if (value <= 0) continue;
      const Eigen::Vector3f to_light = unit.projector.Centre().cast<float>() - x;
      const float dist = to_light.norm();
      const Eigen::Vector3f l = to_light / dist;
      const float cosine = n.dot(l);
      if (cosine <= 0) continue;
      if (caster.Occluded(x, l, 0.05f, dist - 0.05f)) continue;  // projector shadow
      e += value * cosine * (d0 / dist) * (d0 / dist);
    }
    return static_cast<float>(options_.ir_albedo) * e;
  };

  auto surface = [&](const RayHit& hit, const Eigen::Vector3f& dir, Eigen::Vector3f* n) {
    const auto& f = mesh.faces[hit.face];
    const float w0 = 1 - hit.u - hit.v;
    *n = (w0 * normals[f[0]] + hit.u * normals[f[1]] + hit.v * normals[f[2]]);
    if (n->squaredNorm() < 1e-12f)
      *n = (mesh.vertices[f[1]] - mesh.vertices[f[0]])
               .cross(mesh.vertices[f[2]] - mesh.vertices[f[0]]);
    n->normalize();
    if (n->dot(dir) > 0) *n = -*n;
  };

  uint32_t camera_index = 0;
  for (size_t u = 0; u < units_.size(); ++u) {
    if (only_unit >= 0 && static_cast<int>(u) != only_unit) {
      camera_index += 2;
      continue;
    }
    for (int side = 0; side < 2; ++side, ++camera_index) {
      const CameraModel& camera = side == 0 ? units_[u].left : units_[u].right;
      std::vector<float> radiance(static_cast<size_t>(camera.width) * camera.height, 0.0f);
      FloatImage depth(camera.width, camera.height);
      const Eigen::Vector3f origin = camera.Centre().cast<float>();
      const Eigen::Vector3d axis = camera.R.row(2).transpose();
      const Eigen::Matrix3d back = camera.R.transpose() * camera.K.inverse();
      parallel::ParallelFor(camera.height, options_.threads, [&](int y) {
        for (int x = 0; x < camera.width; ++x) {
          float acc = 0;
          for (int sy = 0; sy < ss; ++sy)
            for (int sx = 0; sx < ss; ++sx) {
              const double px = x + (sx + 0.5) / ss - 0.5, py = y + (sy + 0.5) / ss - 0.5;
              const Eigen::Vector3f d =
                  (back * Eigen::Vector3d(px, py, 1)).normalized().cast<float>();
              RayHit hit;
              if (!caster.Intersect(origin, d, 1.0f, 1e5f, &hit)) continue;
              const Eigen::Vector3f p = origin + hit.t * d;
              Eigen::Vector3f n;
              surface(hit, d, &n);
              acc += shade_ir(p, n);
            }
          radiance[static_cast<size_t>(y) * camera.width + x] =
              static_cast<float>(options_.exposure) * acc / static_cast<float>(ss * ss);
          const Eigen::Vector3f d = (back * Eigen::Vector3d(x, y, 1)).normalized().cast<float>();
          RayHit hit;
          if (caster.Intersect(origin, d, 1.0f, 1e5f, &hit))
            depth.At(x, y) = static_cast<float>(hit.t * d.cast<double>().dot(axis));
        }
      });
      GaussianBlur(&radiance, camera.width, camera.height, options_.blur_sigma_px * options_.scale);
      GrayImage image = Quantise(radiance, camera.width, camera.height, options_.noise_sigma,
                                 options_.noise_seed * 977u + camera_index);
      if (side == 0) {
        frame.units[u].left = std::move(image);
        frame.units[u].left_depth = std::move(depth);
      } else {
        frame.units[u].right = std::move(image);
        frame.units[u].right_depth = std::move(depth);
      }
    }
    // Colour camera: vertex colours under uniform white light, per-unit gain.
    const CameraModel& camera = units_[u].colour;
    ImageRgb8 colour(camera.width, camera.height);
    const double gain = u < options_.colour_gains.size() ? options_.colour_gains[u] : 1.0;
    const Eigen::Vector3f origin = camera.Centre().cast<float>();
    parallel::ParallelFor(camera.height, options_.threads, [&](int y) {
      for (int x = 0; x < camera.width; ++x) {
        const Eigen::Vector3f d = camera.RayDirection(x, y).cast<float>();
        RayHit hit;
        if (!caster.Intersect(origin, d, 1.0f, 1e5f, &hit)) continue;
        const auto& f = mesh.faces[hit.face];
        const float w[3] = {1 - hit.u - hit.v, hit.u, hit.v};
        uint8_t* out = colour.At(x, y);
        for (int c = 0; c < 3; ++c) {
          float value = 200;
          if (!mesh.colours.empty())
            value = w[0] * mesh.colours[f[0]][c] + w[1] * mesh.colours[f[1]][c] +
                    w[2] * mesh.colours[f[2]][c];
          out[c] = static_cast<uint8_t>(std::clamp(std::lround(value * gain), 0L, 255L));
        }
      }
    });
    frame.units[u].colour = std::move(colour);
  }
  return frame;
}

GrayImage RigSimulator::RenderChessboard(const CameraModel& camera, int cols, int rows,
                                         double square, const Eigen::Isometry3d& pose) const {
  std::vector<float> image(static_cast<size_t>(camera.width) * camera.height, 0.0f);
  const Eigen::Isometry3d to_board = pose.inverse();
  const Eigen::Vector3d origin = to_board * camera.Centre();
  const Eigen::Matrix3d back = to_board.linear() * camera.R.transpose() * camera.K.inverse();
  const int n = 4;
  parallel::ParallelFor(camera.height, options_.threads, [&](int y) {
    for (int x = 0; x < camera.width; ++x) {
      float acc = 0;
      for (int sy = 0; sy < n; ++sy)
        for (int sx = 0; sx < n; ++sx) {
          const Eigen::Vector3d d =
              back * Eigen::Vector3d(x + (sx + 0.5) / n - 0.5, y + (sy + 0.5) / n - 0.5, 1);
          float value = 40;  // background
          if (std::abs(d.z()) > 1e-12) {
            const double t = -origin.z() / d.z();
            if (t > 0) {
              const double bx = (origin.x() + t * d.x()) / square,
                           by = (origin.y() + t * d.y()) / square;
              if (bx >= -2 && bx < cols + 1 && by >= -2 && by < rows + 1) {
                value = 220;  // white margin
                if (bx >= -1 && bx < cols && by >= -1 && by < rows &&
                    ((static_cast<int>(std::floor(bx)) + static_cast<int>(std::floor(by))) & 1) ==
                        0)
                  value = 25;
              }
            }
          }
          acc += value;
        }
      image[static_cast<size_t>(y) * camera.width + x] = acc / (n * n);
    }
  });
  GaussianBlur(&image, camera.width, camera.height, options_.blur_sigma_px * options_.scale);
  return Quantise(
      image, camera.width, camera.height, options_.noise_sigma,
      options_.noise_seed + static_cast<uint32_t>(std::abs(pose.translation().x()) * 1000));
}

std::vector<Eigen::Isometry3d> CalibrationBoardPoses(const RigUnit& unit, int count, int cols,
                                                     int rows, double square, double tilt_deg,
                                                     uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> uniform(-1.0, 1.0);
  const Eigen::Vector3d centre = 0.5 * (unit.left.Centre() + unit.right.Centre());
  const Eigen::Vector3d forward = -centre.normalized();
  const Eigen::Vector3d right = forward.cross(Eigen::Vector3d::UnitY()).normalized();
  const Eigen::Vector3d down = forward.cross(right);
  Eigen::Matrix3d base;
  base.col(0) = right;
  base.col(1) = down;
  base.col(2) = forward;
  std::vector<Eigen::Isometry3d> poses;
  for (int k = 0; k < count; ++k) {
    const double tilt = tilt_deg * kPi / 180;
    const Eigen::Matrix3d r =
        base * (Eigen::AngleAxisd(uniform(rng) * tilt, Eigen::Vector3d::UnitX()) *
                Eigen::AngleAxisd(uniform(rng) * tilt, Eigen::Vector3d::UnitY()) *
                Eigen::AngleAxisd(uniform(rng) * 0.15, Eigen::Vector3d::UnitZ()))
                   .toRotationMatrix();
    const Eigen::Vector3d target =
        Eigen::Vector3d(uniform(rng) * 40, uniform(rng) * 30, 0) + forward * (uniform(rng) * 80);
    Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
    pose.linear() = r;
    pose.translation() =
        target - r * Eigen::Vector3d((cols - 1) * square / 2, (rows - 1) * square / 2, 0);
    poses.push_back(pose);
  }
  return poses;
}

}  // namespace facecast
