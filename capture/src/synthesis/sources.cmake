# Visual speech synthesis (thesis §6.2-6.3): the viseme library and its file format, flow-
# aligned viseme blending, and the viseme-mode stream for endpoints. Included by
# capture/CMakeLists.txt.
find_package(ZLIB REQUIRED)
target_sources(facecast_capture PRIVATE
  ${CMAKE_CURRENT_LIST_DIR}/viseme_library.cc
  ${CMAKE_CURRENT_LIST_DIR}/speech_synthesis.cc)
target_link_libraries(facecast_capture PRIVATE ZLIB::ZLIB)
