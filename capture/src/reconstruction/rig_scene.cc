#include "facecast/capture/reconstruction/rig_scene.h"

#include <cmath>

#include <Eigen/Geometry>

#include "facecast/capture/reconstruction/mesh_types.h"

namespace facecast {
namespace {
constexpr double kPi = 3.14159265358979323846;
}  // namespace

Result<RigScene> RigScene::Create(const std::string& source, const ProceduralHeadOptions& head) {
  RigScene scene;
  scene.source_ = source;
  scene.head_ = std::make_shared<const ProceduralHead>(head);
  if (source == "head") {
    scene.kind_ = Kind::kHead;
  } else if (source == "plane") {
    scene.kind_ = Kind::kPlane;
  } else if (source == "sphere") {
    scene.kind_ = Kind::kSphere;
  } else {
    Result<TriangleMesh> mesh = LoadMesh(source);
    if (!mesh.ok()) return mesh.status();
    if (mesh->vertices.empty() || mesh->faces.empty())
      return InvalidData(source + ": the mesh has no triangles");
    CentreMesh(&*mesh, Eigen::Vector3d(0, 0, 0));
    if (mesh->colours.empty()) PaintSkin(&*mesh);
    scene.kind_ = Kind::kMesh;
    scene.mesh_ = std::make_shared<const TriangleMesh>(std::move(*mesh));
  }
  return scene;
}

Result<TriangleMesh> RigScene::Frame(uint32_t index) const {
  switch (kind_) {
    case Kind::kHead:
      return MakeHeadMesh(*head_, index, kHeadMeshResolution);
    case Kind::kPlane:
      return MakePlane(Eigen::Vector3d::Zero(), Eigen::Vector3d::UnitZ(), 300, 60);
    case Kind::kSphere:
      return MakeSphere(Eigen::Vector3d::Zero(), 100, 300);
    case Kind::kMesh:
      break;
  }
  TriangleMesh mesh = *mesh_;
  const double t = index / 25.0;
  const Eigen::Matrix3d r =
      (Eigen::AngleAxisd(0.08 * std::sin(2 * kPi * 0.4 * t), Eigen::Vector3d::UnitY()) *
       Eigen::AngleAxisd(0.04 * std::sin(2 * kPi * 0.3 * t), Eigen::Vector3d::UnitX()))
          .toRotationMatrix();
  mesh.Transform(r, Eigen::Vector3d(0, 0, 0));
  return mesh;
}

}  // namespace facecast
