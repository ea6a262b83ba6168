#include "facecast/model/mesh.h"

#include "facecast/model/file_io.h"

#include <algorithm>
#include <bit>
#include <cctype>
#include <charconv>
#include <cmath>
#include <cstring>
#include <fstream>
#include <sstream>
#include <string_view>

namespace facecast {
namespace {

constexpr size_t kMaxElements = 50'000'000;
constexpr size_t kMaxPolygon = 1000;                 // corners of one face
constexpr std::streamoff kMaxFileBytes = 1LL << 30;  // mesh files read whole

// Reads a whole mesh file, refusing files over kMaxFileBytes before allocating.
Result<std::string> ReadMeshFile(const std::string& path) {
  return ReadFileBytes(path, static_cast<size_t>(kMaxFileBytes));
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

Status TriangleMesh::Validate() const {
  if (vertices.empty() || faces.empty()) return InvalidData("mesh has no vertices or no faces");
  for (const auto& f : faces)
    for (uint32_t index : f)
      if (index >= vertices.size()) return InvalidData("mesh face index out of range");
  for (const auto& v : vertices)
    if (!v.allFinite()) return InvalidData("mesh vertex is not finite");
  if (!colours.empty() && colours.size() != vertices.size())
    return InvalidData("mesh colours do not match its vertices");
  if (!confidence.empty() && confidence.size() != vertices.size())
    return InvalidData("mesh confidence does not match its vertices");
  if (!uv_faces.empty() && uv_faces.size() != faces.size())
    return InvalidData("mesh has texture corners for some faces only");
  for (const auto& f : uv_faces)
    for (uint32_t index : f)
      if (index >= uvs.size()) return InvalidData("mesh texture coordinate index out of range");
  return Status::Ok();
}

void TriangleMesh::Transform(const Eigen::Matrix3d& rotation, const Eigen::Vector3d& translation) {
  const Eigen::Matrix3f r = rotation.cast<float>();
  const Eigen::Vector3f t = translation.cast<float>();
  for (auto& v : vertices) v = r * v + t;
}

Result<TriangleMesh> LoadPly(const std::string& path) {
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
  std::vector<uint32_t> polygon;
  for (const PlyElement& e : elements) {
    const bool vertices = e.name == "vertex", faces = e.name == "face";
    int coordinates = 0, channels = 0;
    for (const PlyProperty& p : e.properties) {
      if (p.list) continue;
      coordinates += p.name == "x" || p.name == "y" || p.name == "z";
      channels += p.name == "red" || p.name == "green" || p.name == "blue";
    }
    if (vertices && coordinates != 3) return InvalidData(path + ": PLY vertex lacks x y z");
    const bool coloured = vertices && channels == 3;
    if (vertices) mesh.vertices.reserve(e.count);
    if (coloured) mesh.colours.reserve(e.count);
    for (size_t n = 0; n < e.count; ++n) {
      Eigen::Vector3d v = Eigen::Vector3d::Zero();
      std::array<uint8_t, 3> colour{};
      for (const PlyProperty& p : e.properties) {
        if (p.list) {
          double count;
          if (!reader.Read(p.count_type, &count) || count < 0 || count > 1000)
            return InvalidData(path + ": truncated or bad list in " + e.name);
          polygon.resize(static_cast<size_t>(count));
          for (uint32_t& index : polygon) {
            double value;
            if (!reader.Read(p.type, &value)) return InvalidData(path + ": truncated " + e.name);
            if (!(value >= 0 && value < 4294967296.0))
              return InvalidData(path + ": face index out of range");
            index = static_cast<uint32_t>(value);
          }
          if (faces && (p.name == "vertex_indices" || p.name == "vertex_index")) {
            if (mesh.faces.size() + polygon.size() > kMaxElements)
              return InvalidData(path + ": too many faces");
            for (size_t k = 2; k < polygon.size(); ++k)
              mesh.faces.push_back({polygon[0], polygon[k - 1], polygon[k]});
          }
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
          else if (p.name == "red" || p.name == "green" || p.name == "blue")
            colour[p.name == "red"     ? 0
                   : p.name == "green" ? 1
                                       : 2] = static_cast<uint8_t>(std::clamp(value, 0.0, 255.0));
        }
      }
      if (vertices) {
        if (!v.allFinite()) return InvalidData(path + ": non-finite vertex");
        mesh.vertices.push_back(v.cast<float>());
        if (coloured) mesh.colours.push_back(colour);
      }
    }
  }
  FACECAST_RETURN_IF_ERROR(mesh.Validate().WithContext(path));
  return mesh;
}

Result<TriangleMesh> LoadObj(const std::string& path) {
  Result<std::string> file = ReadMeshFile(path);
  if (!file.ok()) return file.status();
  const std::string& data = *file;
  TriangleMesh mesh;
  int with_uv = -1;  // unknown until the first face; then 0 or 1 for every face
  size_t line_number = 0;
  std::vector<uint32_t> polygon, polygon_uv;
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
      mesh.vertices.push_back(v.cast<float>());  // an optional w or colour after x y z is ignored
    } else if (word == "vt") {
      Eigen::Vector2d uv;
      if (!line.Number(&uv.x())) return InvalidData(where + "bad texture coordinate");
      if (line.AtEnd())
        uv.y() = 0;  // "vt u" is allowed: v defaults to 0
      else if (!line.Number(&uv.y()))
        return InvalidData(where + "bad texture coordinate");
      if (mesh.uvs.size() >= kMaxElements)
        return InvalidData(where + "too many texture coordinates");
      mesh.uvs.push_back(uv.cast<float>());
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
        polygon.push_back(static_cast<uint32_t>(index));
        if (has_uv) {
          const int uv = ObjIndex(vt, mesh.uvs.size());
          if (uv < 0)
            return InvalidData(where + "texture index " + std::to_string(vt) + " out of range");
          polygon_uv.push_back(static_cast<uint32_t>(uv));
        }
      }
      if (polygon.size() < 3) return InvalidData(where + "face with fewer than 3 corners");
      if (!polygon_uv.empty() && polygon_uv.size() != polygon.size())
        return InvalidData(where + "face mixes corners with and without texture coordinates");
      const int face_uv = polygon_uv.empty() ? 0 : 1;
      if (with_uv >= 0 && face_uv != with_uv)
        return InvalidData(where + "some faces have texture coordinates and some do not");
      with_uv = face_uv;
      if (mesh.faces.size() + polygon.size() - 2 > kMaxElements)
        return InvalidData(where + "too many faces");
      for (size_t k = 2; k < polygon.size(); ++k) {
        mesh.faces.push_back({polygon[0], polygon[k - 1], polygon[k]});
        if (face_uv) mesh.uv_faces.push_back({polygon_uv[0], polygon_uv[k - 1], polygon_uv[k]});
      }
    }
  }
  FACECAST_RETURN_IF_ERROR(mesh.Validate().WithContext(path));
  return mesh;
}

Result<TriangleMesh> LoadMesh(const std::string& path) {
  std::string extension = path.size() >= 4 ? path.substr(path.size() - 4) : std::string();
  std::transform(extension.begin(), extension.end(), extension.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  if (extension == ".ply") return LoadPly(path);
  if (extension == ".obj") return LoadObj(path);
  return Unsupported(path + ": not a .ply or .obj mesh");
}

}  // namespace facecast
