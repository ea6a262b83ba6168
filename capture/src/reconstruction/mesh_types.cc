#include "facecast/capture/mesh_types.h"

#include <cmath>
#include <cstring>
#include <fstream>
#include <sstream>

namespace facecast {
namespace {

constexpr double kPi = 3.14159265358979323846;

enum class PlyType { kInt8, kUint8, kInt16, kUint16, kInt32, kUint32, kFloat32, kFloat64, kBad };

PlyType ParsePlyType(const std::string& name) {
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

size_t PlySize(PlyType type) {
  switch (type) {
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
      break;
  }
  return 0;
}

double ReadBinary(const char* p, PlyType type) {
  switch (type) {
    case PlyType::kInt8:
      return static_cast<int8_t>(*p);
    case PlyType::kUint8:
      return static_cast<uint8_t>(*p);
    case PlyType::kInt16: {
      int16_t v;
      std::memcpy(&v, p, 2);
      return v;
    }
    case PlyType::kUint16: {
      uint16_t v;
      std::memcpy(&v, p, 2);
      return v;
    }
    case PlyType::kInt32: {
      int32_t v;
      std::memcpy(&v, p, 4);
      return v;
    }
    case PlyType::kUint32: {
      uint32_t v;
      std::memcpy(&v, p, 4);
      return v;
    }
    case PlyType::kFloat32: {
      float v;
      std::memcpy(&v, p, 4);
      return v;
    }
    case PlyType::kFloat64: {
      double v;
      std::memcpy(&v, p, 8);
      return v;
    }
    case PlyType::kBad:
      break;
  }
  return 0;
}

struct PlyProperty {
  std::string name;
  PlyType type = PlyType::kBad;
  bool is_list = false;
  PlyType count_type = PlyType::kBad;
};

struct PlyElement {
  std::string name;
  size_t count = 0;
  std::vector<PlyProperty> properties;
};

// Reads values from an ASCII or binary body.
class PlyReader {
 public:
  PlyReader(const std::string& body, size_t offset, bool ascii)
      : body_(body), pos_(offset), ascii_(ascii) {
    if (ascii_) stream_.str(body_.substr(offset));
  }
  bool Read(PlyType type, double* value) {
    if (ascii_) return static_cast<bool>(stream_ >> *value);
    const size_t size = PlySize(type);
    if (pos_ + size > body_.size()) return false;
    *value = ReadBinary(body_.data() + pos_, type);
    pos_ += size;
    return true;
  }

 private:
  const std::string& body_;
  size_t pos_;
  bool ascii_;
  std::istringstream stream_;
};

}  // namespace

Status TriangleMesh::Validate() const {
  if (vertices.empty() || faces.empty()) return InvalidData("mesh has no vertices or no faces");
  for (const auto& f : faces)
    for (uint32_t index : f)
      if (index >= vertices.size()) return InvalidData("mesh face index out of range");
  for (const auto& v : vertices)
    if (!v.allFinite()) return InvalidData("mesh vertex is not finite");
  if (!colours.empty() && colours.size() != vertices.size())
    return InvalidData("mesh colours do not match its vertices");
  return Status::Ok();
}

void TriangleMesh::Transform(const Eigen::Matrix3d& rotation, const Eigen::Vector3d& translation) {
  const Eigen::Matrix3f r = rotation.cast<float>();
  const Eigen::Vector3f t = translation.cast<float>();
  for (auto& v : vertices) v = r * v + t;
}

Result<TriangleMesh> LoadPly(const std::string& path) {
  std::ifstream file(path, std::ios::binary);
  if (!file) return IoError("cannot open " + path);
  std::string bytes((std::istreambuf_iterator<char>(file)), std::istreambuf_iterator<char>());
  if (bytes.compare(0, 3, "ply") != 0) return InvalidData(path + ": not a PLY file");
  const size_t header_end = bytes.find("end_header");
  if (header_end == std::string::npos) return InvalidData(path + ": PLY header has no end");
  size_t body = bytes.find('\n', header_end);
  if (body == std::string::npos) return InvalidData(path + ": PLY header has no end");
  ++body;
  std::istringstream header(bytes.substr(0, header_end));
  std::string line;
  bool ascii = false, binary_le = false;
  std::vector<PlyElement> elements;
  while (std::getline(header, line)) {
    std::istringstream words(line);
    std::string keyword;
    words >> keyword;
    if (keyword == "format") {
      std::string format;
      words >> format;
      ascii = format == "ascii";
      binary_le = format == "binary_little_endian";
    } else if (keyword == "element") {
      PlyElement element;
      words >> element.name >> element.count;
      if (!words) return InvalidData(path + ": bad PLY element line");
      elements.push_back(element);
    } else if (keyword == "property") {
      if (elements.empty()) return InvalidData(path + ": PLY property before element");
      PlyProperty property;
      std::string type;
      words >> type;
      if (type == "list") {
        std::string count_type, item_type;
        words >> count_type >> item_type >> property.name;
        property.is_list = true;
        property.count_type = ParsePlyType(count_type);
        property.type = ParsePlyType(item_type);
      } else {
        property.type = ParsePlyType(type);
        words >> property.name;
      }
      if (property.type == PlyType::kBad ||
          (property.is_list && property.count_type == PlyType::kBad))
        return InvalidData(path + ": unknown PLY property type");
      elements.back().properties.push_back(property);
    }
  }
  if (!ascii && !binary_le) return Unsupported(path + ": only ascii and binary_little_endian PLY");
  TriangleMesh mesh;
  PlyReader reader(bytes, body, ascii);
  for (const PlyElement& element : elements) {
    if (element.count > (1u << 26)) return InvalidData(path + ": PLY element count too large");
    const bool is_vertex = element.name == "vertex", is_face = element.name == "face";
    int ix = -1, iy = -1, iz = -1, ir = -1, ig = -1, ib = -1;
    for (size_t k = 0; k < element.properties.size(); ++k) {
      const std::string& n = element.properties[k].name;
      const int kk = static_cast<int>(k);
      if (n == "x") ix = kk;
      if (n == "y") iy = kk;
      if (n == "z") iz = kk;
      if (n == "red") ir = kk;
      if (n == "green") ig = kk;
      if (n == "blue") ib = kk;
    }
    if (is_vertex && (ix < 0 || iy < 0 || iz < 0))
      return InvalidData(path + ": PLY vertex lacks x y z");
    const bool has_colour = is_vertex && ir >= 0 && ig >= 0 && ib >= 0;
    std::vector<double> values(element.properties.size());
    for (size_t e = 0; e < element.count; ++e) {
      std::vector<uint32_t> polygon;
      for (size_t k = 0; k < element.properties.size(); ++k) {
        const PlyProperty& property = element.properties[k];
        if (property.is_list) {
          double count = 0;
          if (!reader.Read(property.count_type, &count) || count < 0 || count > 1000)
            return InvalidData(path + ": truncated or bad PLY list");
          for (int c = 0; c < static_cast<int>(count); ++c) {
            double v = 0;
            if (!reader.Read(property.type, &v)) return InvalidData(path + ": truncated PLY");
            if (is_face) {
              if (v < 0) return InvalidData(path + ": negative PLY face index");
              polygon.push_back(static_cast<uint32_t>(v));
            }
          }
        } else if (!reader.Read(property.type, &values[k])) {
          return InvalidData(path + ": truncated PLY");
        }
      }
      if (is_vertex) {
        mesh.vertices.emplace_back(static_cast<float>(values[ix]), static_cast<float>(values[iy]),
                                   static_cast<float>(values[iz]));
        if (has_colour)
          mesh.colours.push_back({static_cast<uint8_t>(values[ir]),
                                  static_cast<uint8_t>(values[ig]),
                                  static_cast<uint8_t>(values[ib])});
      } else if (is_face) {
        for (size_t c = 2; c < polygon.size(); ++c)
          mesh.faces.push_back({polygon[0], polygon[c - 1], polygon[c]});
      }
    }
  }
  FACECAST_RETURN_IF_ERROR(mesh.Validate().WithContext(path));
  return mesh;
}

TriangleMesh MakePlane(const Eigen::Vector3d& centre, const Eigen::Vector3d& normal, double size,
                       int cells) {
  TriangleMesh mesh;
  const Eigen::Vector3d n = normal.normalized();
  Eigen::Vector3d a = n.cross(Eigen::Vector3d::UnitY());
  if (a.norm() < 1e-6) a = n.cross(Eigen::Vector3d::UnitX());
  a.normalize();
  const Eigen::Vector3d b = n.cross(a);
  for (int j = 0; j <= cells; ++j)
    for (int i = 0; i <= cells; ++i) {
      const double s = (static_cast<double>(i) / cells - 0.5) * size;
      const double t = (static_cast<double>(j) / cells - 0.5) * size;
      mesh.vertices.push_back((centre + s * a + t * b).cast<float>());
      const bool dark = ((i * 8 / cells) + (j * 8 / cells)) % 2;
      mesh.colours.push_back(dark ? std::array<uint8_t, 3>{90, 110, 160}
                                  : std::array<uint8_t, 3>{220, 200, 170});
    }
  const uint32_t row = static_cast<uint32_t>(cells + 1);
  for (int j = 0; j < cells; ++j)
    for (int i = 0; i < cells; ++i) {
      const uint32_t v = static_cast<uint32_t>(j) * row + static_cast<uint32_t>(i);
      mesh.faces.push_back({v, v + 1, v + row + 1});
      mesh.faces.push_back({v, v + row + 1, v + row});
    }
  return mesh;
}

TriangleMesh MakeSphere(const Eigen::Vector3d& centre, double radius, int rings) {
  TriangleMesh mesh;
  const int sectors = 2 * rings;
  for (int j = 0; j <= rings; ++j) {
    const double lat = kPi * j / rings - kPi / 2;
    for (int i = 0; i < sectors; ++i) {
      const double lon = 2 * kPi * i / sectors;
      const Eigen::Vector3d d(std::cos(lat) * std::sin(lon), std::sin(lat),
                              std::cos(lat) * std::cos(lon));
      mesh.vertices.push_back((centre + radius * d).cast<float>());
      const uint8_t shade =
          static_cast<uint8_t>(150 + 80 * (0.5 + 0.5 * std::sin(6 * lon) * std::cos(5 * lat)));
      mesh.colours.push_back(
          {shade, static_cast<uint8_t>(shade * 0.8), static_cast<uint8_t>(shade * 0.6)});
    }
  }
  for (int j = 0; j < rings; ++j)
    for (int i = 0; i < sectors; ++i) {
      const uint32_t a = static_cast<uint32_t>(j * sectors + i);
      const uint32_t b = static_cast<uint32_t>(j * sectors + (i + 1) % sectors);
      const uint32_t c = a + static_cast<uint32_t>(sectors), d = b + static_cast<uint32_t>(sectors);
      if (j > 0) mesh.faces.push_back({a, b, d});
      if (j < rings - 1) mesh.faces.push_back({a, d, c});
    }
  return mesh;
}

TriangleMesh MakeHeadMesh(const ProceduralHead& head, uint32_t index, int resolution) {
  TriangleMesh mesh;
  const Ellipsoid base =
      Ellipsoid::AxisAligned(Eigen::Vector3d::Zero(), 100.0, head.options().map.alpha);
  const double opening = head.MouthOpening(index);
  const Eigen::Isometry3d pose = head.HeadPose(index).ToIsometry();
  const int columns = resolution, rows = resolution;
  std::vector<int64_t> ids(static_cast<size_t>(columns) * (rows + 1), -1);
  for (int j = 0; j <= rows; ++j) {
    const double phi = kPi / 2 - kPi * j / rows;
    for (int i = 0; i < columns; ++i) {
      const double theta = -kPi + 2 * kPi * i / columns;
      const Eigen::Vector3d d = base.Ray(theta, phi);
      const double r = head.SurfaceRadius(d, opening);
      if (!(r > 0)) continue;
      ids[static_cast<size_t>(j) * columns + i] = static_cast<int64_t>(mesh.vertices.size());
      mesh.vertices.push_back((pose * (r * d)).cast<float>());
      uint8_t rgb[3];
      head.SurfaceColour(d, opening, rgb);
      mesh.colours.push_back({rgb[0], rgb[1], rgb[2]});
    }
  }
  auto id = [&](int i, int j) { return ids[static_cast<size_t>(j) * columns + (i % columns)]; };
  for (int j = 0; j < rows; ++j)
    for (int i = 0; i < columns; ++i) {
      const int64_t a = id(i, j), b = id(i + 1, j), c = id(i, j + 1), d = id(i + 1, j + 1);
      // Outward-facing order seen from outside (theta grows towards +x, rows go down).
      if (a >= 0 && c >= 0 && d >= 0)
        mesh.faces.push_back(
            {static_cast<uint32_t>(a), static_cast<uint32_t>(c), static_cast<uint32_t>(d)});
      if (a >= 0 && d >= 0 && b >= 0)
        mesh.faces.push_back(
            {static_cast<uint32_t>(a), static_cast<uint32_t>(d), static_cast<uint32_t>(b)});
    }
  return mesh;
}

void PaintSkin(TriangleMesh* mesh) {
  mesh->colours.resize(mesh->vertices.size());
  for (size_t k = 0; k < mesh->vertices.size(); ++k) {
    const Eigen::Vector3f& p = mesh->vertices[k];
    const double v = 0.5 + 0.25 * std::sin(p.x() * 0.21) * std::cos(p.y() * 0.17) +
                     0.25 * std::sin(p.z() * 0.05 + p.y() * 0.03);
    mesh->colours[k] = {static_cast<uint8_t>(170 + 60 * v), static_cast<uint8_t>(120 + 50 * v),
                        static_cast<uint8_t>(95 + 40 * v)};
  }
}

void CentreMesh(TriangleMesh* mesh, const Eigen::Vector3d& target) {
  if (mesh->vertices.empty()) return;
  Eigen::Vector3f lo = mesh->vertices[0], hi = lo;
  for (const auto& v : mesh->vertices) {
    lo = lo.cwiseMin(v);
    hi = hi.cwiseMax(v);
  }
  const Eigen::Vector3f shift = target.cast<float>() - 0.5f * (lo + hi);
  for (auto& v : mesh->vertices) v += shift;
}

}  // namespace facecast
