# facecast::model — the data model every module shares, at the bottom of the build: Status and
# Result, geometry (ellipsoid, pose), the maps and the EllipsoidFrame with the 24-bit
# displacement packing (thesis §4.2), the one TriangleMesh and its PLY/OBJ readers, image files
# (PNG, PFM) and the protobuf form of the geometric types. It lives beside capture/ because the
# product's top-level layout is fixed; it depends on nothing of facecast but proto/.
add_library(facecast_model STATIC
  src/geometry.cc
  src/maps.cc
  src/mesh.cc
  src/file_io.cc
  src/metrics.cc
  src/image_io.cc
  src/proto_geometry.cc)
add_library(facecast::model ALIAS facecast_model)
target_include_directories(facecast_model PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(facecast_model
  PUBLIC facecast::proto Eigen3::Eigen
  PRIVATE facecast::opencv)
facecast_target_defaults(facecast_model)
