// The scenes the simulated rig films (thesis ch. 3 simulator): the procedural head in motion,
// the flat and spherical test objects of Table 3.4, or a mesh file swaying rigidly. The same
// mesh is what the rig renders and the ground truth every evaluation measures against.
#pragma once

#include <cstdint>
#include <memory>
#include <string>

#include "facecast/capture/procedural_head.h"
#include "facecast/model/mesh.h"
#include "facecast/model/status.h"

namespace facecast {

/// A scene by name, frame by frame, in the world frame (mm). Copies share the loaded mesh.
class RigScene {
 public:
  /// Triangle grid of the procedural head's mesh (MakeHeadMesh): 400 x 400 rays.
  static constexpr int kHeadMeshResolution = 400;

  /// `source`: "head" (the procedural head of `head`, MakeHeadMesh), "plane" (300 mm square
  /// facing +z), "sphere" (radius 100 mm), or a .ply/.obj file, loaded once, centred at the
  /// origin, painted by PaintSkin when it has no colours, and swaying rigidly per Frame().
  /// Fails with the loader's error for a file that does not load.
  [[nodiscard]] static Result<RigScene> Create(const std::string& source,
                                               const ProceduralHeadOptions& head);

  /// The scene at frame `index` (25 frames/s). A mesh file sways by yaw 0.08 sin(2 pi 0.4 t)
  /// and pitch 0.04 sin(2 pi 0.3 t) rad about the origin, t = index / 25 s.
  [[nodiscard]] Result<TriangleMesh> Frame(uint32_t index) const;

  /// True for "head": its exact pose and ellipsoid are known (ProceduralHead::HeadPose,
  /// FrameEllipsoid) and stand in for ch. 5 registration.
  bool is_procedural_head() const { return kind_ == Kind::kHead; }
  const ProceduralHead& head() const { return *head_; }
  const std::string& source() const { return source_; }

 private:
  enum class Kind { kHead, kPlane, kSphere, kMesh };
  RigScene() = default;
  Kind kind_ = Kind::kHead;
  std::string source_;
  std::shared_ptr<const ProceduralHead> head_;
  std::shared_ptr<const TriangleMesh> mesh_;  // kMesh: centred and painted
};

}  // namespace facecast
