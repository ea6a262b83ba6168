# The stereo reconstruction core (thesis ch. 3-4): rig simulator, calibration, NCC stereo,
# triangulation, ellipsoidal mapping, fusion, hole filling and texture blending.
set(_facecast_rec ${CMAKE_CURRENT_LIST_DIR})
target_sources(facecast_capture PRIVATE
  ${_facecast_rec}/capture_session.cc
  ${_facecast_rec}/mesh_types.cc
  ${_facecast_rec}/raycaster.cc
  ${_facecast_rec}/rig.cc
  ${_facecast_rec}/rig_scene.cc)
foreach(_facecast_rec_file stereo.cc calibration.cc reconstruction.cc evaluation.cc)
  if(EXISTS ${_facecast_rec}/${_facecast_rec_file})
    target_sources(facecast_capture PRIVATE ${_facecast_rec}/${_facecast_rec_file})
  endif()
endforeach()

# Ray casting through Embree 3 (Debian: libembree-dev); without it a built-in BVH is used.
find_package(embree 3 QUIET)
if(embree_FOUND)
  target_link_libraries(facecast_capture PRIVATE embree)
  target_compile_definitions(facecast_capture PRIVATE FACECAST_HAVE_EMBREE=1)
  message(STATUS "facecast capture: ray casting with Embree ${embree_VERSION}")
else()
  message(STATUS "facecast capture: Embree 3 not found, using the built-in BVH")
endif()
find_package(Threads REQUIRED)
target_link_libraries(facecast_capture PRIVATE Threads::Threads)
