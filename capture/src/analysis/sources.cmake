# Spatio-temporal analysis (thesis ch. 5): rigid registration of displacement maps, adaptive
# spatio-temporal filtering, non-rigid alignment, and the mappings/baselines their
# evaluations need. Included by capture/CMakeLists.txt.
target_sources(facecast_capture PRIVATE
  ${CMAKE_CURRENT_LIST_DIR}/registration.cc
  ${CMAKE_CURRENT_LIST_DIR}/mesh_mapping.cc)
