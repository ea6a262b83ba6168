// Ray casting against a triangle mesh: Embree 3 when available (FACECAST_HAVE_EMBREE), else
// a small median-split BVH. Private to facecast::capture.
#pragma once

#include <memory>

#include <Eigen/Core>

#include "facecast/capture/reconstruction/mesh_types.h"
#include "facecast/model/status.h"

namespace facecast {

struct RayHit {
  float t = 0;         ///< distance along the (unit) direction, mm
  uint32_t face = 0;   ///< triangle index
  float u = 0, v = 0;  ///< barycentrics of vertices 1 and 2
};

class RayCaster {
 public:
  /// Builds the acceleration structure (the mesh is copied).
  static Result<std::unique_ptr<RayCaster>> Create(const TriangleMesh& mesh);
  virtual ~RayCaster() = default;
  /// Closest hit with t in (t_near, t_far); thread-safe.
  virtual bool Intersect(const Eigen::Vector3f& origin, const Eigen::Vector3f& direction,
                         float t_near, float t_far, RayHit* hit) const = 0;
  /// True when anything lies on the segment (t_near, t_far); thread-safe.
  virtual bool Occluded(const Eigen::Vector3f& origin, const Eigen::Vector3f& direction,
                        float t_near, float t_far) const = 0;
  /// Which implementation ("embree 3" or "bvh").
  virtual const char* Name() const = 0;
};

}  // namespace facecast
