# Spatio-temporal analysis (thesis ch. 5): rigid registration of displacement maps, adaptive
# spatio-temporal filtering, non-rigid alignment, and the mappings/baselines their
# evaluations need. Included by capture/CMakeLists.txt.
target_sources(facecast_capture PRIVATE
  ${CMAKE_CURRENT_LIST_DIR}/flow.cc
  ${CMAKE_CURRENT_LIST_DIR}/alignment.cc
  ${CMAKE_CURRENT_LIST_DIR}/filtering.cc
  ${CMAKE_CURRENT_LIST_DIR}/denoise.cc
  ${CMAKE_CURRENT_LIST_DIR}/registration.cc
  ${CMAKE_CURRENT_LIST_DIR}/fan_search.cc
  ${CMAKE_CURRENT_LIST_DIR}/online_registration.cc
  ${CMAKE_CURRENT_LIST_DIR}/kdtree_icp.cc
  ${CMAKE_CURRENT_LIST_DIR}/mesh_mapping.cc
  ${CMAKE_CURRENT_LIST_DIR}/face_animation.cc)
# The k-d tree baseline uses OpenCV's FLANN module (Debian libopencv-flann-dev, pulled in by
# libopencv-calib3d-dev); facecast::opencv does not list it.
find_library(FACECAST_OPENCV_flann_LIBRARY opencv_flann REQUIRED)
target_link_libraries(facecast_capture PRIVATE ${FACECAST_OPENCV_flann_LIBRARY})
