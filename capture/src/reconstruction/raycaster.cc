#include "raycaster.h"

#include <algorithm>
#include <array>
#include <limits>
#include <vector>

#ifdef FACECAST_HAVE_EMBREE
#include <embree3/rtcore.h>
#endif

namespace facecast {
namespace {

#ifdef FACECAST_HAVE_EMBREE
class EmbreeCaster final : public RayCaster {
 public:
  ~EmbreeCaster() override {
    if (scene_) rtcReleaseScene(scene_);
    if (device_) rtcReleaseDevice(device_);
  }
  Status Build(const TriangleMesh& mesh) {
    device_ = rtcNewDevice("threads=1");
    if (!device_) return Internal("embree: rtcNewDevice failed");
    scene_ = rtcNewScene(device_);
    RTCGeometry geometry = rtcNewGeometry(device_, RTC_GEOMETRY_TYPE_TRIANGLE);
    auto* vertices = static_cast<float*>(
        rtcSetNewGeometryBuffer(geometry, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3,
                                3 * sizeof(float), mesh.vertices.size()));
    auto* indices = static_cast<unsigned*>(
        rtcSetNewGeometryBuffer(geometry, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3,
                                3 * sizeof(unsigned), mesh.faces.size()));
    if (!vertices || !indices) {
      rtcReleaseGeometry(geometry);
      return ResourceExhausted("embree: cannot allocate mesh buffers");
    }
    for (size_t k = 0; k < mesh.vertices.size(); ++k)
      for (int c = 0; c < 3; ++c) vertices[3 * k + c] = mesh.vertices[k][c];
    for (size_t k = 0; k < mesh.faces.size(); ++k)
      for (int c = 0; c < 3; ++c) indices[3 * k + c] = mesh.faces[k][c];
    rtcCommitGeometry(geometry);
    rtcAttachGeometry(scene_, geometry);
    rtcReleaseGeometry(geometry);
    rtcCommitScene(scene_);
    if (rtcGetDeviceError(device_) != RTC_ERROR_NONE) return Internal("embree: scene build failed");
    return Status::Ok();
  }
  bool Intersect(const Eigen::Vector3f& o, const Eigen::Vector3f& d, float t_near, float t_far,
                 RayHit* hit) const override {
    RTCIntersectContext context;
    rtcInitIntersectContext(&context);
    RTCRayHit rh;
    rh.ray.org_x = o.x();
    rh.ray.org_y = o.y();
    rh.ray.org_z = o.z();
    rh.ray.dir_x = d.x();
    rh.ray.dir_y = d.y();
    rh.ray.dir_z = d.z();
    rh.ray.tnear = t_near;
    rh.ray.tfar = t_far;
    rh.ray.mask = 0xFFFFFFFFu;
    rh.ray.flags = 0;
    rh.ray.time = 0;
    rh.ray.id = 0;
    rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
    rh.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
    rtcIntersect1(scene_, &context, &rh);
    if (rh.hit.geomID == RTC_INVALID_GEOMETRY_ID) return false;
    hit->t = rh.ray.tfar;
    hit->face = rh.hit.primID;
    hit->u = rh.hit.u;
    hit->v = rh.hit.v;
    return true;
  }
  bool Occluded(const Eigen::Vector3f& o, const Eigen::Vector3f& d, float t_near,
                float t_far) const override {
    RTCIntersectContext context;
    rtcInitIntersectContext(&context);
    RTCRay ray;
    ray.org_x = o.x();
    ray.org_y = o.y();
    ray.org_z = o.z();
    ray.dir_x = d.x();
    ray.dir_y = d.y();
    ray.dir_z = d.z();
    ray.tnear = t_near;
    ray.tfar = t_far;
    ray.mask = 0xFFFFFFFFu;
    ray.flags = 0;
    ray.time = 0;
    ray.id = 0;
    rtcOccluded1(scene_, &context, &ray);
    return ray.tfar < 0;
  }
  const char* Name() const override { return "embree 3"; }

 private:
  RTCDevice device_ = nullptr;
  RTCScene scene_ = nullptr;
};
#endif

// Fallback: binary BVH over triangle centroids, median split on the widest axis.
class BvhCaster final : public RayCaster {
 public:
  Status Build(const TriangleMesh& mesh) {
    vertices_ = mesh.vertices;
    faces_ = mesh.faces;
    order_.resize(faces_.size());
    for (size_t k = 0; k < order_.size(); ++k) order_[k] = static_cast<uint32_t>(k);
    centroids_.resize(faces_.size());
    for (size_t k = 0; k < faces_.size(); ++k)
      centroids_[k] =
          (vertices_[faces_[k][0]] + vertices_[faces_[k][1]] + vertices_[faces_[k][2]]) / 3.0f;
    nodes_.reserve(2 * faces_.size() / 4 + 8);
    BuildNode(0, static_cast<uint32_t>(faces_.size()));
    return Status::Ok();
  }
  bool Intersect(const Eigen::Vector3f& o, const Eigen::Vector3f& d, float t_near, float t_far,
                 RayHit* hit) const override {
    return Traverse(o, d, t_near, t_far, hit, false);
  }
  bool Occluded(const Eigen::Vector3f& o, const Eigen::Vector3f& d, float t_near,
                float t_far) const override {
    RayHit hit;
    return Traverse(o, d, t_near, t_far, &hit, true);
  }
  const char* Name() const override { return "bvh"; }

 private:
  struct Node {
    Eigen::Vector3f lo, hi;
    uint32_t first = 0, count = 0;  // leaf when count > 0
    uint32_t left = 0, right = 0;
  };

  uint32_t BuildNode(uint32_t first, uint32_t count) {
    const uint32_t index = static_cast<uint32_t>(nodes_.size());
    nodes_.push_back(Node());
    Eigen::Vector3f lo = Eigen::Vector3f::Constant(std::numeric_limits<float>::max()), hi = -lo;
    Eigen::Vector3f clo = lo, chi = hi;
    for (uint32_t k = first; k < first + count; ++k) {
      for (int c = 0; c < 3; ++c) {
        lo = lo.cwiseMin(vertices_[faces_[order_[k]][c]]);
        hi = hi.cwiseMax(vertices_[faces_[order_[k]][c]]);
      }
      clo = clo.cwiseMin(centroids_[order_[k]]);
      chi = chi.cwiseMax(centroids_[order_[k]]);
    }
    nodes_[index].lo = lo;
    nodes_[index].hi = hi;
    if (count <= 4) {
      nodes_[index].first = first;
      nodes_[index].count = count;
      return index;
    }
    int axis = 0;
    const Eigen::Vector3f extent = chi - clo;
    if (extent.y() > extent[axis]) axis = 1;
    if (extent.z() > extent[axis]) axis = 2;
    const uint32_t half = count / 2;
    std::nth_element(
        order_.begin() + first, order_.begin() + first + half, order_.begin() + first + count,
        [&](uint32_t a, uint32_t b) { return centroids_[a][axis] < centroids_[b][axis]; });
    const uint32_t left = BuildNode(first, half);
    const uint32_t right = BuildNode(first + half, count - half);
    nodes_[index].left = left;
    nodes_[index].right = right;
    return index;
  }

  static bool Box(const Node& n, const Eigen::Vector3f& o, const Eigen::Vector3f& inv, float t0,
                  float t1) {
    for (int c = 0; c < 3; ++c) {
      float a = (n.lo[c] - o[c]) * inv[c], b = (n.hi[c] - o[c]) * inv[c];
      if (a > b) std::swap(a, b);
      t0 = std::max(t0, a);
      t1 = std::min(t1, b);
      if (t0 > t1) return false;
    }
    return true;
  }

  bool Traverse(const Eigen::Vector3f& o, const Eigen::Vector3f& d, float t_near, float t_far,
                RayHit* hit, bool any) const {
    if (nodes_.empty()) return false;
    const Eigen::Vector3f inv(1.0f / d.x(), 1.0f / d.y(), 1.0f / d.z());
    uint32_t stack[128];
    int top = 0;
    stack[top++] = 0;
    bool found = false;
    float best = t_far;
    while (top > 0) {
      const Node& n = nodes_[stack[--top]];
      if (!Box(n, o, inv, t_near, best)) continue;
      if (n.count == 0) {
        if (top + 2 > 128) continue;
        stack[top++] = n.left;
        stack[top++] = n.right;
        continue;
      }
      for (uint32_t k = n.first; k < n.first + n.count; ++k) {
        const uint32_t f = order_[k];
        const Eigen::Vector3f& p0 = vertices_[faces_[f][0]];
        const Eigen::Vector3f e1 = vertices_[faces_[f][1]] - p0, e2 = vertices_[faces_[f][2]] - p0;
        const Eigen::Vector3f p = d.cross(e2);
        const float det = e1.dot(p);
        if (std::abs(det) < 1e-12f) continue;
        const float inv_det = 1.0f / det;
        const Eigen::Vector3f s = o - p0;
        const float u = s.dot(p) * inv_det;
        if (u < 0 || u > 1) continue;
        const Eigen::Vector3f q = s.cross(e1);
        const float v = d.dot(q) * inv_det;
        if (v < 0 || u + v > 1) continue;
        const float t = e2.dot(q) * inv_det;
        if (t <= t_near || t >= best) continue;
        best = t;
        hit->t = t;
        hit->face = f;
        hit->u = u;
        hit->v = v;
        found = true;
        if (any) return true;
      }
    }
    return found;
  }

  std::vector<Eigen::Vector3f> vertices_, centroids_;
  std::vector<std::array<uint32_t, 3>> faces_;
  std::vector<uint32_t> order_;
  std::vector<Node> nodes_;
};

}  // namespace

Result<std::unique_ptr<RayCaster>> RayCaster::Create(const TriangleMesh& mesh) {
  FACECAST_RETURN_IF_ERROR(mesh.Validate());
#ifdef FACECAST_HAVE_EMBREE
  auto caster = std::make_unique<EmbreeCaster>();
#else
  auto caster = std::make_unique<BvhCaster>();
#endif
  FACECAST_RETURN_IF_ERROR(caster->Build(mesh));
  return std::unique_ptr<RayCaster>(std::move(caster));
}

}  // namespace facecast
