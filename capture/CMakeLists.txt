# The data model (facecast::model) sits under everything; see data_model/CMakeLists.txt.
add_subdirectory(data_model)

# facecast::capture — the procedural head, the stereo reconstruction core (thesis ch. 3-4),
# the spatio-temporal analysis (ch. 5), speech and visual speech synthesis (ch. 6).
add_library(facecast_capture STATIC
  src/procedural_head.cc)
add_library(facecast::capture ALIAS facecast_capture)
target_include_directories(facecast_capture PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(facecast_capture
  PUBLIC facecast::model facecast::proto Eigen3::Eigen
  PRIVATE facecast::opencv)
facecast_target_defaults(facecast_capture)

# The stereo reconstruction core (thesis ch. 3-4: rig simulator, calibration, NCC stereo,
# triangulation, ellipsoidal mapping, fusion) and the spatio-temporal analysis (ch. 5:
# registration, filtering, alignment) each list their sources in their own folder.
foreach(part reconstruction analysis speech synthesis)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/src/${part}/sources.cmake)
    include(${CMAKE_CURRENT_SOURCE_DIR}/src/${part}/sources.cmake)
  endif()
endforeach()
