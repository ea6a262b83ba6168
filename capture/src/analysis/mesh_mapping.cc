#include "facecast/capture/mesh_mapping.h"

#include <algorithm>
#include <bit>
#include <charconv>
#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>
#include <sstream>

#include "map_rays.h"

namespace facecast {
namespace {

using analysis::AxisLengths;
using analysis::Frame;
using analysis::PixelLocator;
using analysis::RayTable;

constexpr size_t kMaxElements = 50'000'000;
constexpr size_t kMaxPolygon = 1000;                 // corners of one face
constexpr std::streamoff kMaxFileBytes = 1LL << 30;  // mesh files read whole

// Reads a whole mesh file, refusing files over kMaxFileBytes before allocating.
Result<std::string> ReadMeshFile(const std::string& path) {
  std::ifstream file(path, std::ios::binary | std::ios::ate);
  if (!file) return IoError("cannot open " + path);
  const std::streamoff size = file.tellg();
  if (size < 0) return IoError("cannot read " + path);
  if (size > kMaxFileBytes) return InvalidData(path + ": larger than 1 GiB");
  std::string data(static_cast<size_t>(size), '\0');
  file.seekg(0);
  if (size > 0 && !file.read(data.data(), size)) return IoError("cannot read " + path);
  return data;
}

// The checks every reader ends with: something to map, and every index in range.
Status CheckMesh(const TriangleMesh& mesh, const std::string& path) {
  if (mesh.vertices.empty() || mesh.triangles.empty())
    return InvalidData(path + ": no vertices or no faces");
  for (const auto& t : mesh.triangles)
    for (int index : t)
      if (index < 0 || static_cast<size_t>(index) >= mesh.vertices.size())
        return InvalidData(path + ": face index out of range");
  if (!mesh.uv_triangles.empty() && mesh.uv_triangles.size() != mesh.triangles.size())
    return InvalidData(path + ": texture corners for some faces only");
  for (const auto& t : mesh.uv_triangles)
    for (int index : t)
      if (index < 0 || static_cast<size_t>(index) >= mesh.uvs.size())
        return InvalidData(path + ": texture coordinate index out of range");
  return Status::Ok();
}

enum class PlyType { kInt8, kUint8, kInt16, kUint16, kInt32, kUint32, kFloat32, kFloat64, kBad };

PlyType ParseType(const std::string& name) {
  if (name == "char" || name == "int8") return PlyType::kInt8;
  if (name == "uchar" || name == "uint8") return PlyType::kUint8;
  if (name == "short" || name == "int16") return PlyType::kInt16;
  if (name == "ushort" || name == "uint16") return PlyType::kUint16;
  if (name == "int" || name == "int32") return PlyType::kInt32;
  if (name == "uint" || name == "uint32") return PlyType::kUint32;
  if (name == "float" || name == "float32") return PlyType::kFloat32;
  if (name == "double" || name == "float64") return PlyType::kFloat64;
  return PlyType::kBad;
}

size_t TypeSize(PlyType t) {
  switch (t) {
    case PlyType::kInt8:
    case PlyType::kUint8:
      return 1;
    case PlyType::kInt16:
    case PlyType::kUint16:
      return 2;
    case PlyType::kInt32:
    case PlyType::kUint32:
    case PlyType::kFloat32:
      return 4;
    case PlyType::kFloat64:
      return 8;
    case PlyType::kBad:
      return 0;
  }
  return 0;
}

struct PlyProperty {
  std::string name;
  PlyType type = PlyType::kBad;
  bool list = false;
  PlyType count_type = PlyType::kBad;
};
struct PlyElement {
  std::string name;
  size_t count = 0;
  std::vector<PlyProperty> properties;
};

// Sequential reader of the PLY body in one of the three encodings.
class PlyBody {
 public:
  PlyBody(const std::string& data, size_t offset, int format)
      : data_(data), pos_(offset), format_(format) {}
  bool Read(PlyType type, double* value) {
    if (format_ == 0) {  // ascii
      while (pos_ < data_.size() && std::isspace(static_cast<unsigned char>(data_[pos_]))) ++pos_;
      if (pos_ >= data_.size()) return false;
      const char* begin = data_.c_str() + pos_;
      char* end = nullptr;
      *value = std::strtod(begin, &end);
      if (end == begin) return false;
      pos_ += static_cast<size_t>(end - begin);
      return true;
    }
    const size_t n = TypeSize(type);
    if (n == 0 || pos_ + n > data_.size()) return false;
    unsigned char bytes[8];
    std::memcpy(bytes, data_.data() + pos_, n);
    pos_ += n;
    const bool swap = (format_ == 2) == (std::endian::native == std::endian::little);
    if (swap) std::reverse(bytes, bytes + n);
    switch (type) {
      case PlyType::kInt8: {
        int8_t v;
        std::memcpy(&v, bytes, 1);
        *value = v;
        break;
      }
      case PlyType::kUint8:
        *value = bytes[0];
        break;
      case PlyType::kInt16: {
        int16_t v;
        std::memcpy(&v, bytes, 2);
        *value = v;
        break;
      }
      case PlyType::kUint16: {
        uint16_t v;
        std::memcpy(&v, bytes, 2);
        *value = v;
        break;
      }
      case PlyType::kInt32: {
        int32_t v;
        std::memcpy(&v, bytes, 4);
        *value = v;
        break;
      }
      case PlyType::kUint32: {
        uint32_t v;
        std::memcpy(&v, bytes, 4);
        *value = v;
        break;
      }
      case PlyType::kFloat32: {
        float v;
        std::memcpy(&v, bytes, 4);
        *value = v;
        break;
      }
      case PlyType::kFloat64: {
        double v;
        std::memcpy(&v, bytes, 8);
        *value = v;
        break;
      }
      case PlyType::kBad:
        return false;
    }
    return true;
  }

 private:
  const std::string& data_;
  size_t pos_;
  int format_;  // 0 ascii, 1 binary little endian, 2 binary big endian
};

// Moeller-Trumbore ray (origin 0, direction d) against triangle abc; distance or -1.
double RayTriangle(const Eigen::Vector3d& d, const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                   const Eigen::Vector3d& c, double* bary_b = nullptr, double* bary_c = nullptr) {
  const Eigen::Vector3d e1 = b - a, e2 = c - a;
  const Eigen::Vector3d pv = d.cross(e2);
  const double det = e1.dot(pv);
  if (std::abs(det) < 1e-14) return -1;
  const double inv = 1.0 / det;
  const Eigen::Vector3d tv = -a;
  const double u = tv.dot(pv) * inv;
  if (u < -1e-12 || u > 1 + 1e-12) return -1;
  const Eigen::Vector3d qv = tv.cross(e1);
  const double v = d.dot(qv) * inv;
  if (v < -1e-12 || u + v > 1 + 1e-12) return -1;
  const double t = e2.dot(qv) * inv;
  if (bary_b) *bary_b = u;
  if (bary_c) *bary_c = v;
  return t > 0 ? t : -1;
}

}  // namespace

Result<TriangleMesh> ReadPly(const std::string& path) {
  Result<std::string> file = ReadMeshFile(path);
  if (!file.ok()) return file.status();
  const std::string& data = *file;
  const size_t header_end = data.find("end_header");
  if (data.compare(0, 3, "ply") != 0 || header_end == std::string::npos)
    return InvalidData(path + ": not a PLY file");
  size_t body = data.find('\n', header_end);
  if (body == std::string::npos) return InvalidData(path + ": truncated header");
  ++body;
  std::istringstream header(data.substr(0, header_end));
  std::string line;
  int format = -1;
  std::vector<PlyElement> elements;
  while (std::getline(header, line)) {
    std::istringstream words(line);
    std::string word;
    words >> word;
    if (word == "format") {
      std::string f;
      words >> f;
      format = f == "ascii"                  ? 0
               : f == "binary_little_endian" ? 1
               : f == "binary_big_endian"    ? 2
                                             : -1;
      if (format < 0) return Unsupported(path + ": PLY format " + f);
    } else if (word == "element") {
      PlyElement e;
      words >> e.name >> e.count;
      if (!words || e.count > kMaxElements) return InvalidData(path + ": bad element line");
      elements.push_back(e);
    } else if (word == "property") {
      if (elements.empty()) return InvalidData(path + ": property before element");
      PlyProperty p;
      std::string type;
      words >> type;
      if (type == "list") {
        std::string count_type, item_type;
        words >> count_type >> item_type >> p.name;
        p.list = true;
        p.count_type = ParseType(count_type);
        p.type = ParseType(item_type);
        if (p.count_type == PlyType::kBad) return InvalidData(path + ": bad list type");
      } else {
        p.type = ParseType(type);
        words >> p.name;
      }
      if (p.type == PlyType::kBad) return InvalidData(path + ": bad property type " + type);
      elements.back().properties.push_back(p);
    }
  }
  if (format < 0) return InvalidData(path + ": no format line");
  TriangleMesh mesh;
  PlyBody reader(data, body, format);
  for (const PlyElement& e : elements) {
    const bool vertices = e.name == "vertex", faces = e.name == "face";
    if (vertices) mesh.vertices.reserve(e.count);
    for (size_t n = 0; n < e.count; ++n) {
      Eigen::Vector3d v = Eigen::Vector3d::Zero();
      for (const PlyProperty& p : e.properties) {
        if (p.list) {
          double count;
          if (!reader.Read(p.count_type, &count) || count < 0 || count > 1000)
            return InvalidData(path + ": truncated or bad list in " + e.name);
          std::vector<int> polygon(static_cast<size_t>(count));
          for (int& index : polygon) {
            double value;
            if (!reader.Read(p.type, &value)) return InvalidData(path + ": truncated " + e.name);
            index = static_cast<int>(value);
          }
          if (faces && (p.name == "vertex_indices" || p.name == "vertex_index"))
            for (size_t k = 2; k < polygon.size(); ++k)
              mesh.triangles.push_back({polygon[0], polygon[k - 1], polygon[k]});
          continue;
        }
        double value;
        if (!reader.Read(p.type, &value)) return InvalidData(path + ": truncated " + e.name);
        if (vertices) {
          if (p.name == "x")
            v.x() = value;
          else if (p.name == "y")
            v.y() = value;
          else if (p.name == "z")
            v.z() = value;
        }
      }
      if (vertices) {
        if (!v.allFinite()) return InvalidData(path + ": non-finite vertex");
        mesh.vertices.push_back(v);
      }
    }
  }
  FACECAST_RETURN_IF_ERROR(CheckMesh(mesh, path));
  return mesh;
}

namespace {

// Cursor over one OBJ line: numbers separated by blanks, nothing skipped past the line.
struct ObjLine {
  const char* p;
  const char* end;
  void SkipBlanks() {
    while (p < end && (*p == ' ' || *p == '\t' || *p == '\r')) ++p;
  }
  bool AtEnd() {
    SkipBlanks();
    return p >= end || *p == '#';
  }
  bool Number(double* value) {
    SkipBlanks();
    const auto [next, ec] = std::from_chars(p, end, *value);
    if (ec != std::errc() || !std::isfinite(*value)) return false;
    p = next;
    return true;
  }
  bool Integer(long long* value) {
    const auto [next, ec] = std::from_chars(p, end, *value);
    if (ec != std::errc()) return false;
    p = next;
    return true;
  }
};

// An OBJ index (1-based, or negative = from the end of the `count` seen so far) made 0-based;
// -1 when it is 0 or outside.
int ObjIndex(long long index, size_t count) {
  const long long n = static_cast<long long>(count);
  const long long zero_based = index > 0 ? index - 1 : n + index;
  return index == 0 || zero_based < 0 || zero_based >= n ? -1 : static_cast<int>(zero_based);
}

}  // namespace

Result<TriangleMesh> ReadObj(const std::string& path) {
  Result<std::string> file = ReadMeshFile(path);
  if (!file.ok()) return file.status();
  const std::string& data = *file;
  TriangleMesh mesh;
  int with_uv = -1;  // unknown until the first face; then 0 or 1 for every face
  size_t line_number = 0;
  std::vector<int> polygon, polygon_uv;
  for (size_t begin = 0; begin < data.size();) {
    size_t stop = data.find('\n', begin);
    if (stop == std::string::npos) stop = data.size();
    ++line_number;
    ObjLine line{data.data() + begin, data.data() + stop};
    begin = stop + 1;
    const std::string where = path + ":" + std::to_string(line_number) + ": ";
    line.SkipBlanks();
    const char* keyword = line.p;
    while (line.p < line.end && *line.p != ' ' && *line.p != '\t' && *line.p != '\r') ++line.p;
    const std::string_view word(keyword, static_cast<size_t>(line.p - keyword));
    if (word == "v") {
      Eigen::Vector3d v;
      if (!line.Number(&v.x()) || !line.Number(&v.y()) || !line.Number(&v.z()))
        return InvalidData(where + "bad vertex");
      if (mesh.vertices.size() >= kMaxElements) return InvalidData(where + "too many vertices");
      mesh.vertices.push_back(v);  // an optional w or colour after x y z is ignored
    } else if (word == "vt") {
      Eigen::Vector2d uv;
      if (!line.Number(&uv.x())) return InvalidData(where + "bad texture coordinate");
      if (line.AtEnd())
        uv.y() = 0;  // "vt u" is allowed: v defaults to 0
      else if (!line.Number(&uv.y()))
        return InvalidData(where + "bad texture coordinate");
      if (mesh.uvs.size() >= kMaxElements)
        return InvalidData(where + "too many texture coordinates");
      mesh.uvs.push_back(uv);
    } else if (word == "f") {
      polygon.clear();
      polygon_uv.clear();
      while (!line.AtEnd()) {
        long long v = 0, vt = 0;
        if (!line.Integer(&v)) return InvalidData(where + "bad face corner");
        bool has_uv = false;
        if (line.p < line.end && *line.p == '/') {
          ++line.p;
          if (line.p >= line.end || *line.p != '/') {  // "v/vt" or "v/vt/vn"; "v//vn" skips
            if (!line.Integer(&vt)) return InvalidData(where + "bad texture index");
            has_uv = true;
          }
          if (line.p < line.end && *line.p == '/') {
            ++line.p;
            long long vn = 0;  // normals are not used
            if (!line.Integer(&vn)) return InvalidData(where + "bad normal index");
          }
        }
        if (line.p < line.end && *line.p != ' ' && *line.p != '\t' && *line.p != '\r')
          return InvalidData(where + "bad face corner");
        if (polygon.size() >= kMaxPolygon)
          return InvalidData(where + "face with over 1000 corners");
        const int index = ObjIndex(v, mesh.vertices.size());
        if (index < 0)
          return InvalidData(where + "vertex index " + std::to_string(v) + " out of range");
        polygon.push_back(index);
        if (has_uv) {
          const int uv = ObjIndex(vt, mesh.uvs.size());
          if (uv < 0)
            return InvalidData(where + "texture index " + std::to_string(vt) + " out of range");
          polygon_uv.push_back(uv);
        }
      }
      if (polygon.size() < 3) return InvalidData(where + "face with fewer than 3 corners");
      if (!polygon_uv.empty() && polygon_uv.size() != polygon.size())
        return InvalidData(where + "face mixes corners with and without texture coordinates");
      const int face_uv = polygon_uv.empty() ? 0 : 1;
      if (with_uv >= 0 && face_uv != with_uv)
        return InvalidData(where + "some faces have texture coordinates and some do not");
      with_uv = face_uv;
      if (mesh.triangles.size() + polygon.size() - 2 > kMaxElements)
        return InvalidData(where + "too many faces");
      for (size_t k = 2; k < polygon.size(); ++k) {
        mesh.triangles.push_back({polygon[0], polygon[k - 1], polygon[k]});
        if (face_uv) mesh.uv_triangles.push_back({polygon_uv[0], polygon_uv[k - 1], polygon_uv[k]});
      }
    }
  }
  FACECAST_RETURN_IF_ERROR(CheckMesh(mesh, path));
  return mesh;
}

Ellipsoid FaceEllipsoid(const TriangleMesh& mesh, double alpha) {
  Eigen::Vector3d lo = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
  Eigen::Vector3d hi = -lo;
  for (const Eigen::Vector3d& v : mesh.vertices) {
    lo = lo.cwiseMin(v);
    hi = hi.cwiseMax(v);
  }
  return Ellipsoid::AxisAligned(0.5 * (lo + hi), 0.5 * (hi.x() - lo.x()), alpha);
}

Result<DisplacementMap> MapMesh(const TriangleMesh& mesh, const Eigen::Isometry3d& placement,
                                const Ellipsoid& ellipsoid, const MapGeometry& geometry) {
  return MapMesh(mesh, placement, ellipsoid, geometry, nullptr);
}

Result<DisplacementMap> MapMesh(const TriangleMesh& mesh, const Eigen::Isometry3d& placement,
                                const Ellipsoid& ellipsoid, const MapGeometry& geometry,
                                std::vector<MeshHit>* hits) {
  FACECAST_RETURN_IF_ERROR(geometry.Validate());
  FACECAST_RETURN_IF_ERROR(ellipsoid.Validate());
  if (mesh.vertices.empty() || mesh.triangles.empty()) return InvalidArgument("empty mesh");
  const int w = geometry.width, h = geometry.height;
  RayTable rays;
  rays.Build(geometry, AxisLengths(ellipsoid));
  const PixelLocator locate(geometry, rays.lengths);
  const Eigen::Matrix3d to_local = Frame(ellipsoid).transpose();
  std::vector<Eigen::Vector3d> local(mesh.vertices.size());
  std::vector<Eigen::Vector2d> pixel(mesh.vertices.size());
  std::vector<uint8_t> located(mesh.vertices.size());
  for (size_t k = 0; k < local.size(); ++k) {
    local[k] = to_local * (placement * mesh.vertices[k] - ellipsoid.centre);
    located[k] = locate.Locate(local[k], &pixel[k].x(), &pixel[k].y());
  }
  DisplacementMap map(w, h);
  if (hits) hits->assign(map.mask.size(), MeshHit{});
  for (size_t n = 0; n < mesh.triangles.size(); ++n) {
    const auto& t = mesh.triangles[n];
    if (t[0] < 0 || t[1] < 0 || t[2] < 0 ||
        static_cast<size_t>(std::max({t[0], t[1], t[2]})) >= local.size())
      return InvalidArgument("mesh face index out of range");
    if (!located[t[0]] || !located[t[1]] || !located[t[2]]) continue;
    const Eigen::Vector2d lo = pixel[t[0]].cwiseMin(pixel[t[1]]).cwiseMin(pixel[t[2]]);
    const Eigen::Vector2d hi = pixel[t[0]].cwiseMax(pixel[t[1]]).cwiseMax(pixel[t[2]]);
    if (hi.x() - lo.x() > w / 2.0 || hi.y() - lo.y() > h / 2.0) continue;  // wraps or huge
    const int i0 = std::max(0, static_cast<int>(std::ceil(lo.x())) - 1);
    const int i1 = std::min(w - 1, static_cast<int>(std::floor(hi.x())) + 1);
    const int j0 = std::max(0, static_cast<int>(std::ceil(lo.y())) - 1);
    const int j1 = std::min(h - 1, static_cast<int>(std::floor(hi.y())) + 1);
    for (int j = j0; j <= j1; ++j)
      for (int i = i0; i <= i1; ++i) {
        const size_t k = static_cast<size_t>(j) * w + i;
        double b1 = 0, b2 = 0;
        const double s =
            RayTriangle(rays.local[k], local[t[0]], local[t[1]], local[t[2]], &b1, &b2);
        if (s > 0 && (!map.mask[k] || s > map.distance_mm[k])) {
          map.distance_mm[k] = s;
          map.mask[k] = 1;
          if (hits)
            (*hits)[k] = {static_cast<int>(n), static_cast<float>(b1), static_cast<float>(b2)};
        }
      }
  }
  return map;
}

Result<TextureMap> MapMeshTexture(const TriangleMesh& mesh, const ImageRgb8& texture,
                                  const Eigen::Isometry3d& placement, const Ellipsoid& ellipsoid,
                                  const MapGeometry& geometry, int width, int height,
                                  std::vector<uint8_t>* covered) {
  if (!mesh.textured()) return InvalidArgument("the mesh has no texture coordinates");
  if (texture.empty() || texture.width <= 0 || texture.height <= 0 ||
      texture.pixels.size() != static_cast<size_t>(texture.width) * texture.height * 3)
    return InvalidArgument("empty or malformed texture image");
  if (width < 1 || height < 1 || width > MapGeometry::kMaxDimension ||
      height > MapGeometry::kMaxDimension)
    return InvalidArgument("texture map size outside 1 .. 4096");
  if (mesh.uv_triangles.size() != mesh.triangles.size())
    return InvalidArgument("texture corners for some faces only");
  // The texture's rays: the map's (theta, phi) domain at the texture's own size (format §4).
  MapGeometry g = geometry;
  g.width = width;
  g.height = height;
  std::vector<MeshHit> hits;
  Result<DisplacementMap> map = MapMesh(mesh, placement, ellipsoid, g, &hits);
  if (!map.ok()) return map.status();
  TextureMap out(width, height);
  if (covered) covered->assign(hits.size(), 0);
  // Bilinear read at continuous pixel coordinates, clamped to the edges.
  auto sample = [&](double x, double y, int channel) {
    x = std::clamp(x, 0.0, texture.width - 1.0);
    y = std::clamp(y, 0.0, texture.height - 1.0);
    const int x0 = static_cast<int>(x), y0 = static_cast<int>(y);
    const int x1 = std::min(x0 + 1, texture.width - 1), y1 = std::min(y0 + 1, texture.height - 1);
    const double fx = x - x0, fy = y - y0;
    const double top = (1 - fx) * texture.At(x0, y0)[channel] + fx * texture.At(x1, y0)[channel];
    const double bottom = (1 - fx) * texture.At(x0, y1)[channel] + fx * texture.At(x1, y1)[channel];
    return (1 - fy) * top + fy * bottom;
  };
  double sum[3] = {0, 0, 0};
  size_t hit_count = 0;
  for (size_t k = 0; k < hits.size(); ++k) {
    const MeshHit& hit = hits[k];
    if (hit.triangle < 0) continue;
    const auto& corners = mesh.uv_triangles[static_cast<size_t>(hit.triangle)];
    for (int index : corners)
      if (index < 0 || static_cast<size_t>(index) >= mesh.uvs.size())
        return InvalidArgument("texture coordinate index out of range");
    const Eigen::Vector2d uv = (1.0 - hit.b1 - hit.b2) * mesh.uvs[corners[0]] +
                               hit.b1 * mesh.uvs[corners[1]] + hit.b2 * mesh.uvs[corners[2]];
    // OBJ uv (v up, origin bottom-left) to continuous pixel coordinates (row 0 at the top).
    const double x = uv.x() * texture.width - 0.5;
    const double y = (1.0 - uv.y()) * texture.height - 0.5;
    uint8_t* p = &out.pixels[k * 3];
    for (int c = 0; c < 3; ++c) {
      p[c] = static_cast<uint8_t>(std::clamp(std::lround(sample(x, y, c)), 0L, 255L));
      sum[c] += p[c];
    }
    ++hit_count;
    if (covered) (*covered)[k] = 1;
  }
  if (hit_count > 0) {
    uint8_t fill[3];
    for (int c = 0; c < 3; ++c) fill[c] = static_cast<uint8_t>(std::lround(sum[c] / hit_count));
    for (size_t k = 0; k < hits.size(); ++k)
      if (hits[k].triangle < 0) std::memcpy(&out.pixels[k * 3], fill, 3);
  }
  return out;
}

Result<DisplacementMap> MapProceduralHead(const ProceduralHead& head, double opening,
                                          const Eigen::Isometry3d& placement,
                                          const Ellipsoid& ellipsoid, const MapGeometry& geometry) {
  FACECAST_RETURN_IF_ERROR(geometry.Validate());
  FACECAST_RETURN_IF_ERROR(ellipsoid.Validate());
  if (!(opening >= 0 && opening <= 1)) return InvalidArgument("mouth opening outside [0, 1]");
  const int w = geometry.width, h = geometry.height;
  RayTable rays;
  rays.Build(geometry, AxisLengths(ellipsoid));
  const Eigen::Isometry3d to_head = placement.inverse();
  const Eigen::Vector3d origin = to_head * ellipsoid.centre;
  const Eigen::Matrix3d to_head_dir = to_head.linear() * Frame(ellipsoid);
  DisplacementMap map(w, h);
  for (size_t k = 0; k < map.distance_mm.size(); ++k) {
    const Eigen::Vector3d u = to_head_dir * rays.local[k];
    // Signed gap |y| - R(y / |y|) at y = origin + s u (negative inside); false where the
    // head has no measurable surface in that direction.
    auto gap = [&](double s, double* g) {
      const Eigen::Vector3d y = origin + s * u;
      const double n = y.norm();
      if (n < 1e-9) {
        *g = -1;
        return true;
      }
      const double radius = head.SurfaceRadius(y / n, opening);
      if (radius <= 0) return false;
      *g = n - radius;
      return true;
    };
    // Start on the sphere of the radius seen along u from the head centre.
    const double r0 = head.SurfaceRadius(u, opening);
    const double b = origin.dot(u);
    const double disc = b * b - origin.squaredNorm() + std::pow(r0 > 0 ? r0 : 100.0, 2);
    if (disc < 0) continue;
    double s1 = -b + std::sqrt(disc), g1;
    if (!(s1 > 0) || !gap(s1, &g1)) continue;
    // Walk outwards from inside (inwards from outside) until the sign changes.
    double inside = s1, outside = s1;
    bool bracketed = false;
    double step = g1 < 0 ? 2.0 : -2.0, sa = s1, ga = g1;
    for (int n = 0; n < 60 && !bracketed; ++n) {
      const double sb = sa + step;
      double gb;
      if (!(sb > 0) || !gap(sb, &gb)) break;
      if ((gb < 0) != (ga < 0)) {
        inside = ga < 0 ? sa : sb;
        outside = ga < 0 ? sb : sa;
        bracketed = true;
      }
      sa = sb;
      ga = gb;
      step = std::clamp(step * 1.5, -10.0, 10.0);
    }
    if (!bracketed) continue;
    double g_in, g_out;
    if (!gap(inside, &g_in) || !gap(outside, &g_out)) continue;
    bool ok = false;
    double s = outside;
    for (int iteration = 0; iteration < 60; ++iteration) {
      s = inside - g_in * (outside - inside) / (g_out - g_in);
      if (!(s > std::min(inside, outside) && s < std::max(inside, outside)) || iteration % 4 == 3)
        s = 0.5 * (inside + outside);
      double g;
      if (!gap(s, &g)) break;
      if (std::abs(g) < 1e-7 || std::abs(outside - inside) < 1e-7) {
        ok = true;
        break;
      }
      if (g < 0) {
        inside = s;
        g_in = g;
      } else {
        outside = s;
        g_out = g;
      }
    }
    if (!ok) continue;
    // Keep the outermost crossing: no surface again within 30 mm beyond.
    bool outer = true;
    for (double beyond : {1.5, 4.0, 10.0, 20.0, 30.0}) {
      double g;
      if (gap(s + beyond, &g) && g < 0) outer = false;
    }
    if (!outer) continue;
    map.distance_mm[k] = s;
    map.mask[k] = 1;
  }
  return map;
}

}  // namespace facecast
